"""Loading predictor checkpoints: the project's own and the official PVT++ releases.

Project checkpoints (written by ``pvtpp train``) are dicts with ``format`` = ``pvtpp.predictor``,
the network ``kind`` (motion / visual / joint) and its constructor arguments, the schedule, the
training config, and the network tensors under ``predictor.`` in ``state_dict``. Learnable-KF
checkpoints have ``format`` = ``pvtpp.kalman`` and the noise diagonals.

Official checkpoints are ``{'epoch', 'state_dict', 'optimizer'}`` (or a bare state_dict) with the
predictor tensors under ``predictor.`` (possibly ``module.predictor.``) next to the tracker's
``backbone.*`` / ``neck.*`` / ``rpn_head.*``. The layout (motion ``LB_v5``, visual ``LBv_v5``, joint
``MV_v16``) is detected from the keys and the network sizes from the tensor shapes. Files are read
with ``torch.load(weights_only=True)``: a pickle that would run code is refused.

A motion (P_M) checkpoint also ships as ``.npz`` beside its ``.pt`` (:func:`write_numpy_weights`:
the folded float32 weights of :class:`pvtpp.models.fused.FusedMotionNet`, the schedule and the
motion-factor flag, and the ``.pt``'s sha256). :func:`read_predictor_checkpoint` reads an ``.npz``
given by name, and, where torch is not importable, the ``.npz`` beside a ``.pt`` (refusing one
written from another ``.pt``): ``pvtpp-m`` then runs on :class:`NumpyMotionNet` (NumPy only), with
the same forecasts as the fused path of the torch module, bit for bit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.config import from_dict
from pvtpp.models.fused import FusedMotionNet

__all__ = [
    "CheckpointError",
    "LoadedNetwork",
    "NumpyMotionNet",
    "build_network",
    "detect_layout",
    "expected_keys",
    "extract_predictor_state",
    "load_predictor",
    "read_kalman_checkpoint",
    "read_numpy_weights",
    "read_predictor_checkpoint",
    "torch_available",
    "write_numpy_weights",
]

log = logging.getLogger(__name__)

PROJECT_FORMAT = "pvtpp.predictor"
KALMAN_FORMAT = "pvtpp.kalman"
NUMPY_FORMAT = "pvtpp.predictor.numpy"
NUMPY_VERSION = 1


def torch_available() -> bool:
    """Whether torch imports here (the onboard install has none)."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def _kinds() -> dict[str, Any]:
    """The registered learned kinds (:func:`pvtpp.registries.register_learned_kind`)."""
    from pvtpp.registries import LEARNED_KINDS

    return LEARNED_KINDS


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not match a predictor layout."""


@dataclass
class LoadedNetwork:
    kind: str
    network: Any
    net_kwargs: dict
    motion_factor: bool = True
    schedule: Any = None
    config: dict | None = None
    source: str = "project"  # or "official"
    #: how the predictor takes motions from tracker outputs (``pvtpp.predictors.learned``):
    #: ``official``, or ``project`` for a project checkpoint that does not record it (the shipped weights)
    motion_convention: str = "official"


def build_network(kind: str, **kwargs: Any) -> Any:
    from pvtpp.registries import learned_kind

    return learned_kind(kind).network_class()(**kwargs)


def expected_keys(kind: str, **kwargs: Any) -> list[str]:
    return list(build_network(kind, **kwargs).state_dict().keys())


def _torch_load(path: Path) -> Any:
    import pickle

    import torch

    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"{path}: refused to load: the file is not a plain tensor checkpoint ({exc})"
        ) from exc
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({exc})") from exc


def extract_predictor_state(obj: Any, where: str = "checkpoint") -> dict[str, Any]:
    """The predictor tensors of an official or project checkpoint, with prefixes stripped."""
    import torch

    state = obj.get("state_dict", obj) if isinstance(obj, dict) else None
    if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
        raise CheckpointError(f"{where}: no state_dict mapping found")
    out: dict[str, Any] = {}
    have_prefix = any(re.match(r"^(module\.)?predictor\.", k) for k in state)
    for key, value in state.items():
        k = key[len("module.") :] if key.startswith("module.") else key
        if have_prefix:
            if not k.startswith("predictor."):
                continue  # tracker tensors (backbone, neck, rpn_head) of a full model
            k = k[len("predictor.") :]
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"{where}: state_dict entry {key!r} is not a tensor")
        out[k] = value
    if not out:
        raise CheckpointError(f"{where}: the state_dict holds no predictor tensors")
    return out


def detect_layout(state: dict[str, Any]) -> str | None:
    """The kind whose signature key ``state`` holds (the kinds registered last are tried first)."""
    for spec in reversed(_kinds().values()):
        if spec.signature_key in state:
            return spec.kind
    return None


def _key_report(kind: str, state: dict[str, Any], kwargs: dict | None = None) -> str:
    want = set(expected_keys(kind, **(kwargs or {})))
    have = set(state)
    missing = sorted(want - have)
    unexpected = sorted(have - want)
    return f"as {kind}: missing keys {missing}; unexpected keys {unexpected}"


def network_from_state(
    state: dict[str, Any], where: str, kind: str | None = None, kwargs: dict | None = None
):
    """Build the network matching ``state`` and load it strictly; errors list the key differences."""
    from pvtpp.registries import learned_kind

    detected = detect_layout(state)
    if kind is None:
        kind = detected
    if kind is None:
        reports = "; ".join(_key_report(k, state) for k in _kinds())
        raise CheckpointError(f"{where}: matches no predictor layout ({', '.join(_kinds())}): {reports}")
    if detected is not None and detected != kind:
        raise CheckpointError(f"{where}: holds a {detected} predictor, expected {kind}")
    if kwargs is None:
        try:
            kwargs = learned_kind(kind).network_class().sizes_from_state(state)
        except KeyError as exc:
            raise CheckpointError(
                f"{where}: {_key_report(kind, state)} (cannot size the network: {exc})"
            ) from None
    net = build_network(kind, **kwargs)
    want = set(net.state_dict())
    absent_counters = [k for k in want - set(state) if k.endswith(".num_batches_tracked")]
    if absent_counters:
        # BatchNorm step counters (unused in eval) are absent from some older releases; PySOT's
        # loader ignores them too
        import torch

        state = {**state, **{k: torch.tensor(0, dtype=torch.int64) for k in absent_counters}}
    if want != set(state):
        raise CheckpointError(f"{where}: {_key_report(kind, state, kwargs)}")
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{where}: tensor shapes do not match the {kind} network: {exc}") from exc
    return kind, net, kwargs


def read_predictor_checkpoint(path: str | Path, expect_kind: str | None = None) -> LoadedNetwork:
    """Read a project or official predictor checkpoint into a network (eval mode); an ``.npz``
    (or, without torch, the ``.npz`` beside the ``.pt``) into a :class:`NumpyMotionNet`."""
    path = Path(path)
    if path.suffix == ".npz":
        return read_numpy_weights(path, expect_kind)
    if not torch_available():
        npz = path.with_suffix(".npz")
        if not npz.is_file():
            raise CheckpointError(
                f"{path}: torch is not installed and there is no {npz.name} beside it "
                "(write one where torch is: pvtpp.predictors.loading.write_numpy_weights)"
            )
        loaded = read_numpy_weights(npz, expect_kind, source=path if path.is_file() else None)
        log.info("%s: torch is not installed, running %s with NumPy", path, npz.name)
        return loaded
    obj = _torch_load(path)
    where = str(path)
    if isinstance(obj, dict) and obj.get("format") == KALMAN_FORMAT:
        raise CheckpointError(f"{where}: a Kalman-filter checkpoint, not a network (use kf-learned)")
    if isinstance(obj, dict) and obj.get("format") == PROJECT_FORMAT:
        from pvtpp.predictors.learned import ScheduleConfig

        kind = obj.get("kind")
        if kind not in _kinds():
            raise CheckpointError(f"{where}: unknown network kind {kind!r}")
        kwargs = dict(obj.get("net", {}))
        state = extract_predictor_state(obj, where)
        kind, net, kwargs = network_from_state(
            state, where, kind if expect_kind is None else expect_kind, kwargs
        )
        sched = obj.get("schedule")
        schedule = from_dict(ScheduleConfig, sched, source=f"{where} schedule") if sched else None
        convention = _motion_convention(obj, where)
        return LoadedNetwork(
            kind,
            net.eval(),
            kwargs,
            bool(obj.get("motion_factor", True)),
            schedule,
            obj.get("config"),
            "project",
            convention,
        )
    state = extract_predictor_state(obj, where)
    kind, net, kwargs = network_from_state(state, where, expect_kind)
    return LoadedNetwork(kind, net.eval(), kwargs, True, None, None, "official")


class NumpyMotionNet(FusedMotionNet):
    """P_M's fused evaluation rebuilt from an ``.npz`` (no torch): what :class:`pvtpp.predictors.
    learned.MotionPredictor` runs as its network when given one (CPU, eval mode only)."""

    training = False

    @property
    def num_input(self) -> int:
        return self.k

    def to(self, device: Any) -> NumpyMotionNet:
        if str(device) != "cpu":
            raise ValueError(f"the NumPy P_M runs on the CPU only, not {device}")
        return self

    def eval(self) -> NumpyMotionNet:
        return self


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_numpy_weights(checkpoint: str | Path, out: str | Path | None = None) -> Path:
    """Write the ``.npz`` of a motion checkpoint (default: beside it, same stem); needs torch."""
    src = Path(checkpoint)
    loaded = read_predictor_checkpoint(src)
    if loaded.kind != "motion":
        raise CheckpointError(f"{src}: a {loaded.kind} predictor; only motion (P_M) has a NumPy runtime")
    fused = FusedMotionNet.from_module(loaded.network.eval())
    meta = {
        "format": NUMPY_FORMAT,
        "version": NUMPY_VERSION,
        "kind": "motion",
        "motion_factor": loaded.motion_factor,
        "motion_convention": loaded.motion_convention,
        "schedule": None if loaded.schedule is None else dataclasses.asdict(loaded.schedule),
        "source": src.name,
        "source_sha256": _sha256(src),
    }
    dst = Path(out) if out is not None else src.with_suffix(".npz")
    with dst.open("wb") as fh:  # a file object: np.savez would append .npz to a name without it
        np.savez(fh, meta=np.array(json.dumps(meta, sort_keys=True)), **fused.arrays())
    return dst


def read_numpy_weights(
    path: str | Path, expect_kind: str | None = None, source: Path | None = None
) -> LoadedNetwork:
    """An ``.npz`` from :func:`write_numpy_weights` as a :class:`NumpyMotionNet` (numpy only);
    with ``source``, it must have been written from that checkpoint."""
    from pvtpp.predictors.learned import ScheduleConfig

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such weights file")
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if not isinstance(meta, dict) or meta.get("format") != NUMPY_FORMAT:
                raise CheckpointError(f"{path}: not a NumPy predictor file (format {NUMPY_FORMAT!r})")
            if meta.get("version") != NUMPY_VERSION:
                raise CheckpointError(
                    f"{path}: version {meta.get('version')!r}, this build reads {NUMPY_VERSION}"
                )
            net = NumpyMotionNet.from_arrays(data)
    except (OSError, KeyError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable NumPy predictor file ({exc})") from exc
    if source is not None and meta.get("source_sha256") != _sha256(source):
        raise CheckpointError(f"{path}: written from another {source.name} (write it again)")
    if expect_kind is not None and expect_kind != meta.get("kind"):
        raise CheckpointError(f"{path}: holds a {meta.get('kind')} predictor, expected {expect_kind}")
    sched = meta.get("schedule")
    schedule = from_dict(ScheduleConfig, sched, source=f"{path} schedule") if sched else None
    convention = _motion_convention(meta, str(path))  # written from the checkpoint's own convention
    return LoadedNetwork(
        "motion", net, {}, bool(meta.get("motion_factor", True)), schedule, None, "numpy", convention
    )


def _motion_convention(obj: dict, where: str) -> str:
    from pvtpp.predictors.learned import MOTION_CONVENTIONS

    convention = obj.get("motion_convention", "project")
    if convention not in MOTION_CONVENTIONS:
        raise CheckpointError(
            f"{where}: motion_convention must be one of {MOTION_CONVENTIONS}, got {convention!r}"
        )
    return convention


def read_kalman_checkpoint(path: str | Path):
    from pvtpp.predictors.kalman import KalmanParams

    path = Path(path)
    obj = _torch_load(path)
    if not isinstance(obj, dict) or obj.get("format") != KALMAN_FORMAT:
        raise CheckpointError(f"{path}: not a learnable-KF checkpoint (format {KALMAN_FORMAT!r} expected)")
    try:
        return KalmanParams(
            q_diag=tuple(obj["q_diag"]), r_diag=tuple(obj["r_diag"]), p0_diag=tuple(obj["p0_diag"])
        )
    except KeyError as exc:
        raise CheckpointError(f"{path}: learnable-KF checkpoint lacks {exc}") from None
    except ValueError as exc:
        raise CheckpointError(f"{path}: {exc}") from None


def load_predictor(path_or_name: str | Path, **overrides: Any):
    """A ready :class:`~pvtpp.predictors.base.Predictor` from a registry id or a checkpoint file.

    Registry ids (``none``, ``kf``, ``pvt-dual-kf``, ``kf-learned``, ``pvtpp-m``, ``pvtpp-v``,
    ``pvtpp-mv``) are built with ``overrides`` as keyword arguments. A file is read as a project or
    official checkpoint; the network kind is detected from its keys, and the predictor exposes it
    as ``predictor.network``.
    """
    from pvtpp.registries import PREDICTORS

    text = str(path_or_name)
    p = Path(text)
    if not p.suffix and not p.exists() and text in PREDICTORS:
        return PREDICTORS.load(text)(**overrides)
    if not p.exists():
        if text in PREDICTORS:
            return PREDICTORS.load(text)(**overrides)
        raise CheckpointError(
            f"{text}: neither a checkpoint file nor a registered predictor (known: {', '.join(PREDICTORS.ids())})"
        )
    probe = _torch_load(p) if p.suffix != ".npz" and torch_available() else None
    if isinstance(probe, dict) and probe.get("format") == KALMAN_FORMAT:
        return PREDICTORS.load("kf-learned")(checkpoint=p, **overrides)
    loaded = read_predictor_checkpoint(p)
    obj_kind = loaded.kind
    cls = _kinds()[obj_kind].predictor_class()
    kwargs: dict[str, Any] = {
        "network": loaded.network,
        "motion_factor": loaded.motion_factor,
        "motion_convention": loaded.motion_convention,
    }
    if loaded.schedule is not None:
        kwargs["schedule"] = loaded.schedule
    kwargs.update(overrides)
    predictor = cls(**kwargs)
    predictor.checkpoint_path = p
    return predictor
