import pytest

from pvtpp.registry import Registry, UnknownEntryError


def test_versioned_lookup_and_lazy_import():
    r = Registry("scenario")
    r.register("follow-car-v0", "math:sqrt", "old")
    r.register("follow-car-v2", "math:floor", "new")
    r.register("none", "math:pi")
    import math

    assert r.load("follow-car") is math.floor
    assert r.load("follow-car-v0") is math.sqrt
    assert r.resolve("none").version is None
    assert "follow-car" in r and "follow-bus" not in r
    assert r.ids() == ["follow-car-v0", "follow-car-v2", "none"]


def test_unknown_id_lists_known_ones():
    r = Registry("tracker")
    r.register("siamrpn-mobilev2-v1", "math:sqrt")
    with pytest.raises(UnknownEntryError) as err:
        r.resolve("siamrpn-mobilev3")
    msg = str(err.value)
    assert "unknown tracker 'siamrpn-mobilev3'" in msg and "siamrpn-mobilev2-v1" in msg


def test_bad_registration():
    r = Registry("x")
    with pytest.raises(ValueError):
        r.register("Bad Name", "math:sqrt")
    with pytest.raises(ValueError):
        r.register("ok", "math.sqrt")
    r.register("ok", "math:sqrt")
    with pytest.raises(ValueError, match="already"):
        r.register("ok", "math:floor")


def test_tracker_class_tells_classes_from_factories():
    from pvtpp.trackers import tracker_class
    from pvtpp.trackers.gt_noise import GtNoiseTracker

    assert tracker_class("gt-noise") is GtNoiseTracker
    assert tracker_class("gt-noise").needs_ground_truth
    # registered as factory functions: their capabilities are known once built
    assert tracker_class("opencv-kcf") is None
    assert tracker_class("siamrpn-tiny-v1") is None
    cls = tracker_class("default")
    assert cls is not None and cls.provides_features and not cls.needs_ground_truth
    with pytest.raises(UnknownEntryError):
        tracker_class("no-such-tracker")
