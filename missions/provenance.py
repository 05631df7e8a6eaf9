"""What a run was made of: the resolved mission spec, the companion's config after every override,
the sha256 of every checkpoint the companion loads (the shipped defaults included), the package
version and the git commit of the checkout (read from ``.git`` without a subprocess; absent when
the code is not a git checkout)."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from missions.spec import MissionSpec, spec_to_dict

__all__ = ["checkpoint_entry", "git_commit", "run_provenance", "shipped_checkpoint", "weights_sha256"]

_REPO_ROOT = Path(__file__).resolve().parents[1]


def shipped_checkpoint(kind: str, name: str) -> Path | None:
    """The weights a registry id loads when no checkpoint is given: a file, or an export's folder
    (None: it has none)."""
    if kind == "tracker":
        from pvtpp.trackers import shipped_weights as tracker_weights

        return tracker_weights(name)
    from pvtpp.predictors import shipped_weights as predictor_weights

    return predictor_weights(name)


def weights_sha256(path: Path) -> str | None:
    """A weights file's sha256; a folder's (an export): the sha256 of one ``<file's sha256>
    <relative path>`` line per file below it, in path order; None: neither exists."""
    if path.is_file():
        return hashlib.sha256(path.read_bytes()).hexdigest()
    if not path.is_dir():
        return None
    files = sorted(p for p in path.rglob("*") if p.is_file())
    lines = "".join(f"{weights_sha256(p)}  {p.relative_to(path).as_posix()}\n" for p in files)
    return hashlib.sha256(lines.encode()).hexdigest()


def checkpoint_entry(kind: str, name: str, checkpoint: str | None) -> dict[str, Any]:
    """``{"name", "checkpoint", "shipped", "sha256"}`` for the tracker or the predictor (a shipped
    file's or folder's path is given relative to the repository; sha256 None: no weights)."""
    path = Path(checkpoint) if checkpoint else shipped_checkpoint(kind, name)
    digest = None if path is None else weights_sha256(path)
    shown = None if path is None else str(path)
    if not checkpoint and path is not None and path.is_relative_to(_REPO_ROOT):
        shown = str(path.relative_to(_REPO_ROOT))  # the same in every checkout
    return {
        "name": name,
        "checkpoint": shown,
        "shipped": not checkpoint,
        "sha256": digest,
    }


def git_commit(root: Path = _REPO_ROOT) -> str | None:
    """The commit checked out at ``root`` (a worktree's ``.git`` file is followed), or None."""
    git = root / ".git"
    try:
        if git.is_file():
            git = (root / git.read_text().strip().removeprefix("gitdir:").strip()).resolve()
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head
        ref = head.removeprefix("ref:").strip()
        common = git
        if (git / "commondir").is_file():
            common = (git / (git / "commondir").read_text().strip()).resolve()
        for base in (git, common):
            if (base / ref).is_file():
                return (base / ref).read_text().strip()
        packed = common / "packed-refs"
        if packed.is_file():
            for line in packed.read_text().splitlines():
                sha, _, name = line.partition(" ")
                if name == ref:
                    return sha
    except OSError:
        return None
    return None


def _companion_overrides(extra_companion_args: Sequence[str]) -> list[str]:
    args = list(extra_companion_args)
    return [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--set"]


def run_provenance(
    spec: MissionSpec, out_dir: Path, extra_companion_args: Sequence[str] = ()
) -> dict[str, Any]:
    """The provenance of the run in ``out_dir`` (its ``companion.yaml`` plus the overrides)."""
    import pvtpp
    from pvtpp.config import load_config, to_dict

    overrides = _companion_overrides(extra_companion_args)
    cfg_path = out_dir / "companion.yaml"
    companion: dict[str, Any] | None = None
    tracker = {"name": spec.tracker.name, "checkpoint": spec.tracker.checkpoint}
    predictor = {"name": spec.predictor.name, "checkpoint": spec.predictor.checkpoint}
    if cfg_path.is_file():
        from companion.config import CompanionConfig

        cfg = load_config(CompanionConfig, cfg_path, overrides)
        companion = to_dict(cfg)
        t = cfg.tracking
        tracker = {"name": t.tracker, "checkpoint": t.tracker_checkpoint}
        predictor = {"name": t.predictor, "checkpoint": t.predictor_checkpoint}
    return {
        "spec": spec_to_dict(spec),
        "companion_config": companion,
        "companion_overrides": overrides,
        "checkpoints": {
            "tracker": checkpoint_entry("tracker", tracker["name"], _opt_str(tracker["checkpoint"])),
            "predictor": checkpoint_entry("predictor", predictor["name"], _opt_str(predictor["checkpoint"])),
        },
        "version": pvtpp.__version__,
        "git_commit": git_commit(),
    }


def _opt_str(value: Any) -> str | None:
    return None if value is None else str(value)
