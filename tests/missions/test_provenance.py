"""A run records what it was made of: spec, companion config with overrides, checkpoint hashes."""

import hashlib
from pathlib import Path

import pytest
import yaml

from missions.launch import RunnerPorts, companion_config
from missions.provenance import git_commit, run_provenance
from missions.spec import load_spec

LIBRARY = Path(__file__).resolve().parents[2] / "missions" / "library"


def _run_dir(tmp_path: Path, spec) -> Path:
    out = tmp_path / "run"
    out.mkdir()
    (out / "companion.yaml").write_text(yaml.safe_dump(companion_config(spec, RunnerPorts(), out)))
    return out


def test_a_companion_set_checkpoint_is_told_from_the_shipped_one(tmp_path):
    spec = load_spec(LIBRARY / "follow-car.yaml", ["duration_s=8"])
    out = _run_dir(tmp_path, spec)
    shipped = run_provenance(spec, out)
    ckpt = tmp_path / "pm_small.pt"
    ckpt.write_bytes(b"not the shipped weights")
    custom = run_provenance(
        spec, out, ("--set", f"tracking.predictor_checkpoint={ckpt}", "--set", "tracking.fps=25")
    )

    assert shipped["checkpoints"]["predictor"]["shipped"] is True
    assert shipped["checkpoints"]["predictor"]["checkpoint"] == "pvtpp/predictors/weights/pvtpp_m.pt"
    assert len(shipped["checkpoints"]["predictor"]["sha256"]) == 64
    assert shipped["checkpoints"]["tracker"]["checkpoint"] == "pvtpp/trackers/weights/siamrpn_tiny.pt"
    assert custom["checkpoints"]["predictor"] == {
        "name": "pvtpp-m",
        "checkpoint": str(ckpt),
        "shipped": False,
        "sha256": hashlib.sha256(b"not the shipped weights").hexdigest(),
    }
    assert custom["companion_config"]["tracking"]["fps"] == 25.0
    assert custom["companion_overrides"] == [f"tracking.predictor_checkpoint={ckpt}", "tracking.fps=25"]
    assert custom["spec"]["duration_s"] == 8.0
    assert custom["version"]


def test_the_spec_key_predictor_checkpoint_is_recorded(tmp_path):
    ckpt = tmp_path / "pm.pt"
    ckpt.write_bytes(b"weights")
    spec = load_spec(LIBRARY / "follow-car.yaml", [f"predictor.checkpoint={ckpt}"])
    p = run_provenance(spec, _run_dir(tmp_path, spec))
    assert p["checkpoints"]["predictor"]["sha256"] == hashlib.sha256(b"weights").hexdigest()
    assert p["spec"]["predictor"]["checkpoint"] == str(ckpt)


def test_git_commit_follows_a_worktree_and_packed_refs(tmp_path):
    sha = "0123456789abcdef0123456789abcdef01234567"
    main = tmp_path / "main" / ".git"
    (main / "worktrees" / "wt").mkdir(parents=True)
    (main / "packed-refs").write_text(f"# pack-refs with: peeled\n{sha} refs/heads/feature\n")
    (main / "worktrees" / "wt" / "HEAD").write_text("ref: refs/heads/feature\n")
    (main / "worktrees" / "wt" / "commondir").write_text("../..\n")
    wt = tmp_path / "wt"
    wt.mkdir()
    (wt / ".git").write_text(f"gitdir: {main / 'worktrees' / 'wt'}\n")
    assert git_commit(wt) == sha
    assert git_commit(tmp_path / "nowhere") is None


@pytest.mark.parametrize("name", ["kf-learned", "kf-joint", "pvtpp-m", "pvtpp-v", "pvtpp-mv"])
def test_provenance_names_the_shipped_weights_of_every_learned_predictor(tmp_path, name):
    from pvtpp.predictors import shipped_weights

    spec = load_spec(LIBRARY / "follow-car.yaml", ["duration_s=8"])
    entry = run_provenance(spec, _run_dir(tmp_path, spec), ("--set", f"tracking.predictor={name}"))[
        "checkpoints"
    ]["predictor"]
    path = shipped_weights(name)
    assert entry["name"] == name and entry["shipped"] is True
    assert entry["checkpoint"] == f"pvtpp/predictors/weights/{path.name}"
    assert entry["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
