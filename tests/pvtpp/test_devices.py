"""``tracking.device`` (``pvtpp.devices``) and the ONNX Runtime providers' options (``pvtpp.onnxrt``).

Torch-free (the onboard selection runs it on Python 3.8): the torch trackers and predictors on a
device are in ``tests/pvtpp/trackers/test_torch_device.py``.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from pvtpp import devices
from pvtpp.devices import DeviceUnavailable, resolve_device
from pvtpp.onnxrt import OnnxExportError, OnnxRuntimeConfig, session
from pvtpp.trackers.onnx_runtime import DEFAULT_TINY_EXPORT

GPU = ["TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider"]


def test_cpu_is_cpu_and_a_name_that_is_no_device_is_refused_naming_the_key():
    assert resolve_device("cpu") == "cpu"
    with pytest.raises(
        DeviceUnavailable, match=r"tracking.device: expected one of cpu, cuda, auto, got 'gpu'"
    ):
        resolve_device("gpu")


def test_auto_and_cuda_follow_what_torch_finds(monkeypatch):
    monkeypatch.setattr(
        devices, "_cuda_problem", lambda: "torch 2.x (built without CUDA) finds no CUDA device"
    )
    assert resolve_device("auto") == "cpu"
    with pytest.raises(DeviceUnavailable) as exc:
        resolve_device("cuda", "tracking.device")
    assert exc.value.key == "tracking.device"
    assert str(exc.value) == (
        "tracking.device: cuda, but torch 2.x (built without CUDA) finds no CUDA device; "
        "set tracking.device: cpu or auto"
    )
    monkeypatch.setattr(devices, "_cuda_problem", lambda: None)
    assert resolve_device("auto") == resolve_device("cuda") == "cuda"


def test_this_machine_without_cuda_refuses_cuda_and_picks_the_cpu_for_auto():
    if devices._cuda_problem() is None:
        pytest.skip("this machine has a CUDA device")
    assert resolve_device("auto") == "cpu"
    with pytest.raises(DeviceUnavailable, match="cuda, but torch .*(finds no CUDA device|not installed)"):
        resolve_device("cuda")


def test_the_gpu_providers_get_their_options():
    rt = OnnxRuntimeConfig(
        providers=GPU,
        cuda_device_id=1,
        tensorrt_fp16=True,
        tensorrt_workspace_mib=512,
        tensorrt_engine_cache_dir="/var/cache/pvtpp/trt",
    )
    assert rt.provider_options("CPUExecutionProvider") == {}
    assert rt.provider_options("CUDAExecutionProvider") == {"device_id": 1}
    assert rt.provider_options("TensorrtExecutionProvider") == {
        "device_id": 1,
        "trt_fp16_enable": True,
        "trt_max_workspace_size": 512 * 1024 * 1024,
        "trt_engine_cache_enable": True,
        "trt_engine_cache_path": "/var/cache/pvtpp/trt",
    }
    assert "trt_engine_cache_enable" not in OnnxRuntimeConfig().provider_options("TensorrtExecutionProvider")


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"tensorrt_workspace_mib": 0}, "tensorrt_workspace_mib"),
        ({"cuda_device_id": -1}, "cuda_device_id"),
        ({"cuda_device_id": True}, "cuda_device_id: expected an integer"),
        ({"tensorrt_engine_cache_dir": ""}, "tensorrt_engine_cache_dir"),
    ],
)
def test_bad_provider_options_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        OnnxRuntimeConfig(**kw)


def test_missing_gpu_providers_are_skipped_with_a_warning_or_refused(caplog):
    import onnxruntime as ort

    if "CUDAExecutionProvider" in ort.get_available_providers():
        pytest.skip("this onnxruntime has the CUDA provider")
    graph = DEFAULT_TINY_EXPORT / "template.onnx"
    with caplog.at_level(logging.WARNING, logger="pvtpp.onnxrt"):
        s = session(graph, OnnxRuntimeConfig(providers=GPU))
    assert s.get_providers() == ["CPUExecutionProvider"]
    assert "TensorrtExecutionProvider, CUDAExecutionProvider not available, skipped" in caplog.text
    (z,) = s.run(None, {"z": np.full((1, 3, 127, 127), 114.0, np.float32)})[:1]
    assert z.shape == (1, 256, 7, 7)
    with pytest.raises(
        OnnxExportError,
        match=r"providers: TensorrtExecutionProvider, CUDAExecutionProvider not available .*skip_missing_providers: false",
    ):
        session(graph, OnnxRuntimeConfig(providers=GPU, skip_missing_providers=False))
