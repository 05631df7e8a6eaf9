"""``tracking.device``: refused at start-up where it cannot be had, naming the key; the CPU moves nothing."""

from __future__ import annotations

import pytest

from companion.config import CompanionConfig, TrackingConfig
from companion.factory import build_companion, place_on_device, torch_device
from pvtpp import devices
from pvtpp.clock import VirtualClock
from pvtpp.config import ConfigError, from_dict


class _Part:
    def __init__(self, on_torch: bool) -> None:
        self.runs_on_torch_device = on_torch
        self.moved_to: list[str] = []

    def use_device(self, device: str) -> None:
        self.moved_to.append(device)


def test_a_device_that_is_no_device_is_a_config_error():
    with pytest.raises(ConfigError, match="tracking.device"):
        from_dict(CompanionConfig, {"tracking": {"device": "gpu"}})
    assert from_dict(CompanionConfig, {"tracking": {"device": "auto"}}).tracking.device == "auto"


def test_cuda_without_a_cuda_device_refuses_start_up_before_anything_opens(monkeypatch):
    monkeypatch.setattr(
        devices, "_cuda_problem", lambda: "torch 2.13.0+cpu (built without CUDA) finds no CUDA device"
    )
    config = CompanionConfig(tracking=TrackingConfig(device="cuda"))
    with pytest.raises(ConfigError) as exc:
        build_companion(config, VirtualClock())
    assert str(exc.value) == (
        "companion config: key 'tracking.device': cuda, but torch 2.13.0+cpu (built without CUDA) "
        "finds no CUDA device; set tracking.device: cpu or auto"
    )
    assert torch_device(TrackingConfig(device="auto")) == "cpu"


def test_parts_go_on_the_device_or_are_refused_naming_the_key():
    cuda = TrackingConfig(tracker="siamrpn-tiny-onnx", predictor="pvtpp-mv-onnx", device="cuda")
    torch_part, onnx_part = _Part(True), _Part(False)
    place_on_device(torch_part, "tracker", cuda, "cuda")
    assert torch_part.moved_to == ["cuda"]
    with pytest.raises(
        ConfigError,
        match=r"tracking.device.*cuda, but predictor 'pvtpp-mv-onnx' does not run on torch .*predictor_config providers",
    ):
        place_on_device(onnx_part, "predictor", cuda, "cuda")
    auto = TrackingConfig(tracker="siamrpn-tiny-onnx", device="auto")
    place_on_device(onnx_part, "tracker", auto, "cuda")  # auto: the ONNX tracker stays on its providers
    place_on_device(torch_part, "tracker", TrackingConfig(), "cpu")  # the CPU: nothing moves
    assert onnx_part.moved_to == [] and torch_part.moved_to == ["cuda"]


def test_the_doctor_fails_cuda_where_there_is_none_naming_the_key(monkeypatch):
    from companion.doctor import check_weights

    monkeypatch.setattr(
        devices, "_cuda_problem", lambda: "torch 2.13.0+cpu (built without CUDA) finds no CUDA device"
    )
    config = CompanionConfig(
        tracking=TrackingConfig(tracker="siamrpn-tiny-onnx", predictor="pvtpp-m", device="cuda")
    )
    result = check_weights(config, VirtualClock(), 1.0)
    assert not result.ok and "key 'tracking.device': cuda, but torch 2.13.0+cpu" in result.verdict
    auto = CompanionConfig(
        tracking=TrackingConfig(tracker="siamrpn-tiny-onnx", predictor="pvtpp-m", device="auto")
    )
    result = check_weights(auto, VirtualClock(), 1.0)
    assert result.ok and result.verdict.endswith("loaded")  # auto: the CPU here
