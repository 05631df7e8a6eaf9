"""Where the torch trackers and predictors run: ``cpu``, ``cuda`` or ``auto`` (``tracking.device``).

:func:`resolve_device` turns the configured name into the torch device to use, refusing ``cuda``
where torch finds no CUDA device with a message that names the configuration key; ``auto`` is
``cuda`` where one is found, else ``cpu``. Torch is imported only for ``cuda`` and ``auto``: a
``cpu`` configuration (the default) works on an install without torch.
"""

from __future__ import annotations

__all__ = ["DEVICES", "DeviceUnavailable", "resolve_device"]

#: the values ``tracking.device`` takes
DEVICES = ("cpu", "cuda", "auto")


class DeviceUnavailable(ValueError):
    """``cuda`` asked for where torch has no CUDA device (or a name that is no device); the
    message names the key."""

    def __init__(self, key: str, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"{key}: {problem}")


def _cuda_problem() -> str | None:
    """Why torch cannot run on CUDA here (None: it can)."""
    try:
        import torch
    except ImportError:
        return (
            "torch is not installed (the onboard install runs the ONNX exports: their providers pick the GPU)"
        )
    if not torch.cuda.is_available():
        built = torch.version.cuda
        how = f"built for CUDA {built}" if built else "built without CUDA"
        return f"torch {torch.__version__} ({how}) finds no CUDA device"
    return None


def resolve_device(name: str, key: str = "tracking.device") -> str:
    """The torch device for ``name`` (one of :data:`DEVICES`): ``cpu`` or ``cuda``."""
    if name not in DEVICES:
        raise DeviceUnavailable(key, f"expected one of {', '.join(DEVICES)}, got {name!r}")
    if name == "cpu":
        return "cpu"
    problem = _cuda_problem()
    if name == "auto":
        return "cpu" if problem else "cuda"
    if problem:
        raise DeviceUnavailable(key, f"cuda, but {problem}; set {key}: cpu or auto")
    return "cuda"
