"""The exemplar update of the SiamRPN tracker (SearchConfig.template_update) and
``siamrpn-tiny-adaptive-v1`` / ``-v2``."""

import numpy as np
import pytest
import torch

import pvtpp
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.trackers.onnx_runtime import (
    DEFAULT_TINY_EXPORT,
    OnnxAdaptiveConfig,
    OnnxAdaptiveTracker,
    OnnxSiamRPNNet,
)
from pvtpp.trackers.search import ADAPTIVE_UPDATE, SearchConfig, TemplateUpdate
from pvtpp.trackers.siamrpn import DEFAULT_TINY_WEIGHTS, SiamRPNTracker, get_subwindow
from pvtpp.trackers.siamrpn_adaptive import AdaptiveConfig, SiamRPNAdaptiveTracker, SiamRPNAdaptiveV2Tracker


def _crop(seq, frame, size=127, side=60):
    b = seq.boxes[frame]
    centre = np.array([b.x_px + (b.w_px - 1) / 2, b.y_px + (b.h_px - 1) / 2])
    return get_subwindow(seq.frames[frame], centre, size, side, np.mean(seq.frames[0], axis=(0, 1)))


def test_blending_mixes_every_level_of_the_exemplar_by_the_rate():
    seq = generate_sequence(3, AerialConfig(n_frames=12))
    net = SiamRPNTracker.tiny().net
    z0, z1 = _crop(seq, 0), _crop(seq, 10, side=90)
    net.template(z1)
    new = [f.clone() for f in net.model.zf]
    net.template(z0)
    old = [f.clone() for f in net.model.zf]
    net.blend_template(z1, 0.25)
    assert len(net.model.zf) == len(old)
    for got, a, b in zip(net.model.zf, old, new):
        assert not torch.equal(a, b)
        torch.testing.assert_close(got, 0.75 * a + 0.25 * b, rtol=0, atol=0)
    assert torch.equal(net.features().template, net.model.zf[-1])


def test_the_onnx_network_blends_as_the_torch_one_does():
    seq = generate_sequence(3, AerialConfig(n_frames=12))
    torch_net, onnx_net = SiamRPNTracker.tiny().net, OnnxSiamRPNNet(DEFAULT_TINY_EXPORT)
    z0, z1 = _crop(seq, 0), _crop(seq, 10, side=90)
    for net in (torch_net, onnx_net):
        net.template(z0)
        net.blend_template(z1, 0.3)
    np.testing.assert_allclose(
        onnx_net.features().template, torch_net.features().template.numpy(), atol=1e-4, rtol=1e-4
    )
    with pytest.raises(RuntimeError, match="before template"):
        OnnxSiamRPNNet(DEFAULT_TINY_EXPORT).blend_template(z0, 0.3)


def _track(search: SearchConfig, n_frames: int = 25):
    seq = generate_sequence(3, AerialConfig(n_frames=n_frames))
    tracker = SiamRPNTracker.tiny(search=search)
    tracker.init(seq.frames[0], seq.boxes[0])
    first = tracker.features().template.clone()
    outs = [tracker.track(f) for f in seq.frames[1:]]
    return tracker, first, outs


def test_the_exemplar_is_updated_after_each_run_of_confident_frames_and_never_at_rate_zero():
    plain, first, plain_outs = _track(SearchConfig())
    assert plain.template_updates == 0 and torch.equal(plain.features().template, first)
    off, _, off_outs = _track(SearchConfig(template_update=TemplateUpdate(rate=0.0, frames=1)))
    assert off.template_updates == 0 and off_outs == plain_outs  # rate 0 is pysot's tracker, bit for bit
    on, first_on, on_outs = _track(
        SearchConfig(template_update=TemplateUpdate(rate=0.5, frames=4, min_score=0.0))
    )
    assert on.template_updates == 24 // 4  # every fourth of the 24 tracked frames
    assert not torch.equal(on.features().template, first_on)
    assert on_outs[:4] == plain_outs[:4]  # the first update is used from the fifth frame on
    assert on_outs[4:] != plain_outs[4:]


def test_an_unsure_frame_restarts_the_run_so_a_tracker_never_sure_enough_never_updates():
    never, first, outs = _track(
        SearchConfig(template_update=TemplateUpdate(rate=0.5, frames=2, min_score=1.0))
    )
    assert max(o.score for o in outs) < 1.0
    assert never.template_updates == 0 and torch.equal(never.features().template, first)


def test_the_adaptive_tracker_is_registered_with_the_update_on_and_takes_settings():
    tracker = pvtpp.load_tracker("siamrpn-tiny-adaptive-v1")
    assert isinstance(tracker, SiamRPNAdaptiveTracker) and tracker.search == AdaptiveConfig()
    assert (
        tracker.search.template_update
        == ADAPTIVE_UPDATE
        == TemplateUpdate(rate=0.1, frames=5, min_score=0.95)
        and not tracker.search.long_term
    )
    tuned = pvtpp.load_tracker(
        "siamrpn-tiny-adaptive-v1", config=AdaptiveConfig(template_update=TemplateUpdate(rate=0.1, frames=10))
    )
    assert tuned.search.template_update.frames == 10


def test_the_v2_adaptive_tracker_is_the_same_tracker_on_v2s_weights():
    v2, v1 = pvtpp.load_tracker("siamrpn-tiny-adaptive-v2"), pvtpp.load_tracker("siamrpn-tiny-adaptive-v1")
    plain_v2 = pvtpp.load_tracker("siamrpn-tiny-v2")
    assert isinstance(v2, SiamRPNAdaptiveV2Tracker) and v2.search == v1.search == AdaptiveConfig()
    mine, theirs, v1s = (t.model.state_dict() for t in (v2, plain_v2, v1))
    assert mine.keys() == theirs.keys() and all(torch.equal(mine[k], theirs[k]) for k in mine)
    assert not all(torch.equal(mine[k], v1s[k]) for k in mine)  # not v1's network
    explicit = pvtpp.load_tracker("siamrpn-tiny-adaptive-v2", checkpoint=DEFAULT_TINY_WEIGHTS)
    assert all(torch.equal(explicit.model.state_dict()[k], v1s[k]) for k in v1s)  # a checkpoint wins


@pytest.mark.parametrize(
    ("field", "value"),
    [("rate", 1.5), ("frames", 0), ("min_score", -0.1)],
)
def test_bad_template_update_settings_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        TemplateUpdate(**{field: value})


def test_the_onnx_adaptive_tracker_updates_and_tracks_as_the_torch_default_does():
    seq = generate_sequence(3, AerialConfig(n_frames=40))
    torch_tracker = pvtpp.load_tracker("default")
    onnx_tracker = pvtpp.load_tracker("siamrpn-tiny-onnx-adaptive-v1")
    assert isinstance(onnx_tracker, OnnxAdaptiveTracker) and onnx_tracker.model is None
    assert (
        onnx_tracker.search
        == OnnxAdaptiveConfig().search_config()
        == SearchConfig(template_update=ADAPTIVE_UPDATE)
    )
    torch_tracker.init(seq.frames[0], seq.boxes[0])
    onnx_tracker.init(seq.frames[0], seq.boxes[0])
    for frame in seq.frames[1:]:
        a, b = torch_tracker.track(frame), onnx_tracker.track(frame)
        assert abs(a.box.cx_px - b.box.cx_px) <= 0.5 and abs(a.box.cy_px - b.box.cy_px) <= 0.5
        assert abs(a.box.w_px - b.box.w_px) <= 0.5 and abs(a.box.h_px - b.box.h_px) <= 0.5
    assert onnx_tracker.template_updates == torch_tracker.template_updates > 0
    with pytest.raises(ValueError, match="frames"):
        OnnxAdaptiveConfig(template_update=TemplateUpdate(frames=0))


def test_the_companion_sets_the_update_as_a_nested_section_and_names_a_bad_key():
    from companion.config import CompanionConfig
    from companion.factory import configured_tracker
    from pvtpp.config import ConfigError, from_dict

    def build(name, update):
        tracking = {"tracker": name, "tracker_config": {"template_update": update}}
        return configured_tracker(from_dict(CompanionConfig, {"tracking": tracking}))

    for name in ("default", "siamrpn-tiny-onnx-adaptive-v1"):
        assert build(name, {"rate": 0.2})().search.template_update == TemplateUpdate(rate=0.2)
    with pytest.raises(ConfigError, match=r"tracker_config.template_update.rat': unknown key"):
        build("default", {"rat": 0.2})
    with pytest.raises(ConfigError, match=r"template_update.rate must be in \[0.0, 1.0\], got 2"):
        build("default", {"rate": 2})
