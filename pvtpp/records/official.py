"""Interop with the official e-LAE / PVT++ toolkit: its per-video pickles (``<tracker>/<video>.pkl``).

Pickles are read with a restricted unpickler that admits only plain containers, numbers, strings
and numpy arrays/scalars; anything else is refused with :class:`RawFormatError`.
"""

from __future__ import annotations

import io
import logging
import os
import pickle
from pathlib import Path
from typing import IO, Any

import numpy as np

from pvtpp.records.raw import RawFormatError, RawSequence

__all__ = ["read_official_pickle", "restricted_load", "write_official_pickle"]

log = logging.getLogger(__name__)

_ALLOWED_GLOBALS = {
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
}


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, f: IO[bytes], where: str) -> None:
        super().__init__(f)
        self._where = where

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise RawFormatError(
            f"{self._where}: refused to load {module}.{name}: raw-result pickles may hold only plain"
            " containers, numbers, strings and numpy arrays"
        )

    def persistent_load(self, pid: Any) -> Any:
        raise RawFormatError(f"{self._where}: refused persistent reference {pid!r} in pickle")


def restricted_load(data: bytes, where: str = "<bytes>") -> Any:
    """Unpickle ``data`` admitting only plain containers, numbers, strings and numpy arrays."""
    try:
        obj = _RestrictedUnpickler(io.BytesIO(data), where).load()
    except RawFormatError:
        raise
    except (
        EOFError,
        pickle.UnpicklingError,
        ValueError,
        TypeError,
        IndexError,
        KeyError,
        AttributeError,
    ) as exc:
        raise RawFormatError(f"{where}: not a readable pickle (truncated or corrupt): {exc!r}") from exc
    _check_plain(obj, where)
    return obj


def _check_plain(obj: Any, where: str, depth: int = 0) -> None:
    if depth > 20:
        raise RawFormatError(f"{where}: pickle nests too deeply")
    if obj is None or isinstance(obj, (bool, int, float, str, bytes, np.generic)):
        return
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            for v in obj.ravel():
                _check_plain(v, where, depth + 1)
        return
    if isinstance(obj, (list, tuple, set, frozenset)):
        for v in obj:
            _check_plain(v, where, depth + 1)
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_plain(k, where, depth + 1)
            _check_plain(v, where, depth + 1)
        return
    raise RawFormatError(f"{where}: unexpected {type(obj).__name__} in pickle")


_VANILLA = ("results_raw", "timestamps", "input_fidx", "runtime")
_PREDICTIVE = ("results_raw_t", "timestamps_t", "input_fidx_t", "runtime_all", "results_raw_p")


def _array(obj: Any, where: str, key: str, cols: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RawFormatError(f"{where}: '{key}' is not numeric ({exc})") from exc
    if cols is None and arr.ndim != 1:
        raise RawFormatError(f"{where}: '{key}' must be a flat list, got shape {arr.shape}")
    if cols is not None and (arr.ndim != 2 or arr.shape[1] != cols):
        raise RawFormatError(f"{where}: '{key}' must be rows of {cols} values, got shape {arr.shape}")
    return arr


def read_official_pickle(
    path: str | Path, video: str | None = None, tracker: str | None = None, fps: float = 30.0
) -> RawSequence:
    """Read an official per-video pickle (vanilla or predictive layout) with the restricted unpickler.

    ``video`` and ``tracker`` default to the file stem and the parent folder's name.
    """
    path = Path(path)
    video = video or path.stem
    tracker = tracker or path.parent.name
    where = f"{path}: video {video!r}"
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RawFormatError(f"{path}: cannot read: {exc.strerror}") from exc
    obj = restricted_load(data, str(path))
    if not isinstance(obj, dict):
        raise RawFormatError(f"{where}: expected a dict, got {type(obj).__name__}")
    if all(k in obj for k in _PREDICTIVE):
        keys = _PREDICTIVE
    elif all(k in obj for k in _VANILLA):
        keys = _VANILLA
    else:
        raise RawFormatError(
            f"{where}: neither the vanilla ({', '.join(_VANILLA)}) nor the predictive"
            f" ({', '.join(_PREDICTIVE)}) layout; keys are {sorted(map(str, obj))}"
        )
    boxes = _array(obj[keys[0]], where, keys[0], 4) if len(obj[keys[0]]) else np.zeros((0, 4))
    stamps = _array(obj[keys[1]], where, keys[1])
    fidx = _array(obj[keys[2]], where, keys[2])
    runtime = _array(obj[keys[3]], where, keys[3])
    m = len(stamps)
    for key, arr in ((keys[0], boxes), (keys[2], fidx)):
        if len(arr) != m:
            raise RawFormatError(f"{where}: '{key}' has {len(arr)} rows but '{keys[1]}' has {m}")
    if len(runtime) != m:
        if keys is _VANILLA:
            raise RawFormatError(f"{where}: 'runtime' has {len(runtime)} rows but 'timestamps' has {m}")
        log.debug("%s: runtime_all has %d rows for %d results; t_start_s = t_done_s", where, len(runtime), m)
        runtime = np.zeros(m)
    bad = np.flatnonzero(~np.isfinite(runtime) | (runtime < 0))
    if bad.size:
        raise RawFormatError(f"{where}: row {bad[0]}: runtime {runtime[bad[0]].item()!r} is not a duration")
    ftgt: list[int] = []
    fbox: list[list[float]] = []
    ftm: list[float] = []
    fbase: list[int] = []
    if keys is _PREDICTIVE:
        ftgt, fbox, ftm, fbase = _official_forecasts(obj["results_raw_p"], where)
    return RawSequence(
        video=video,
        tracker=tracker,
        fps=fps,
        frame_index=fidx,
        t_start_s=stamps - runtime,
        t_done_s=stamps,
        boxes_xywh=boxes,
        scores=np.ones(m),
        forecast_target=np.array(ftgt, np.int64),
        forecast_boxes_xywh=np.array(fbox).reshape(-1, 4),
        forecast_t_made_s=np.array(ftm),
        forecast_based_on=np.array(fbase, np.int64),
        source=str(path),
        meta={"layout": "official-predictive" if keys is _PREDICTIVE else "official"},
    )


def _official_forecasts(p: Any, where: str) -> tuple[list[int], list[list[float]], list[float], list[int]]:
    if not isinstance(p, dict):
        raise RawFormatError(f"{where}: 'results_raw_p' must be a dict")
    if "forecasts_all" in p:  # written by this project: every forecast, not only the σ=0 survivor
        rows = (
            _array(p["forecasts_all"], where, "results_raw_p.forecasts_all", 7)
            if len(p["forecasts_all"])
            else np.zeros((0, 7))
        )
        return (
            [int(v) for v in rows[:, 0]],
            rows[:, 3:7].tolist(),
            rows[:, 1].tolist(),
            [int(v) for v in rows[:, 2]],
        )
    boxes, times = p.get("boxes_eva"), p.get("time")
    if not isinstance(boxes, dict) or not isinstance(times, dict):
        raise RawFormatError(f"{where}: 'results_raw_p' needs dicts 'boxes_eva' and 'time'")
    tgt, bx, tm = [], [], []
    for key in sorted(boxes, key=lambda k: int(float(k))):
        if key not in times:
            raise RawFormatError(f"{where}: forecast for frame {key!r} has no entry in results_raw_p['time']")
        b = np.asarray(boxes[key], dtype=np.float64).reshape(-1)
        if b.shape != (4,):
            raise RawFormatError(
                f"{where}: forecast for frame {key!r}: box must have 4 values, got {b.shape}"
            )
        try:
            tgt.append(int(str(key)))
        except ValueError:
            raise RawFormatError(f"{where}: forecast key {key!r} is not a frame index") from None
        bx.append(b.tolist())
        tm.append(float(times[key]))
    extra = sorted(set(times) - set(boxes))
    if extra:
        raise RawFormatError(f"{where}: results_raw_p['time'] has frames without boxes: {extra[:5]}")
    return tgt, bx, tm, [-1] * len(tgt)


def write_official_pickle(raw: RawSequence, path: str | Path, predictive: bool | None = None) -> Path:
    """Write ``raw`` in the official layout (predictive when it has forecasts, unless told).

    The predictive layout's ``results_raw_p['boxes_eva']`` / ``['time']`` hold, per target frame,
    the freshest forecast made before that frame's world time (the official ``update_pred``
    rule). Every forecast is also stored under ``results_raw_p['forecasts_all']`` as rows
    ``[target_frame, t_made_s, based_on_frame, x, y, w, h]`` (the official tools ignore the key), so
    that reading the pickle back gives the same σ sweep as the JSON-lines file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pred = raw.has_forecasts if predictive is None else predictive
    boxes = [[float(v) for v in b] for b in raw.boxes_xywh]
    stamps = [float(v) for v in raw.t_done_s]
    fidx = [int(v) for v in raw.frame_index]
    runtime = [float(v) for v in raw.runtime_s]
    if pred:
        eva: dict[str, list[float]] = {}
        when: dict[str, float] = {}
        order = np.lexsort((raw.forecast_t_made_s, raw.forecast_target))
        for j in order:
            t = int(raw.forecast_target[j])
            tm = float(raw.forecast_t_made_s[j])
            if tm < t / raw.fps:
                eva[str(t)] = [float(v) for v in raw.forecast_boxes_xywh[j]]
                when[str(t)] = tm
        rows = [
            [
                int(raw.forecast_target[j]),
                float(raw.forecast_t_made_s[j]),
                int(raw.forecast_based_on[j]),
                *(float(v) for v in raw.forecast_boxes_xywh[j]),
            ]
            for j in range(len(raw.forecast_target))
        ]
        obj: dict[str, Any] = {
            "results_raw_t": boxes,
            "timestamps_t": stamps,
            "input_fidx_t": fidx,
            "runtime_all": runtime,
            "results_raw_p": {"boxes_eva": eva, "time": when, "boxes_co": {}, "forecasts_all": rows},
        }
    else:
        obj = {"results_raw": boxes, "timestamps": stamps, "input_fidx": fidx, "runtime": runtime}
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(obj, f, protocol=4)
    os.replace(tmp, path)
    return path
