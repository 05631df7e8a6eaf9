"""Which weights a tracker id loads when no checkpoint is given (export and run.json read it)."""

from pvtpp.trackers import shipped_weights
from pvtpp.trackers.siamrpn import DEFAULT_TINY_WEIGHTS
from pvtpp.trackers.siamrpn_tiny_v2 import TINY_V2_WEIGHTS


def test_ids_aliases_and_bare_names_resolve_to_their_own_weights():
    assert shipped_weights("siamrpn-tiny-v1") == DEFAULT_TINY_WEIGHTS
    assert shipped_weights("default") == DEFAULT_TINY_WEIGHTS  # the companion's default tracker
    assert shipped_weights("siamrpn-tiny-v2") == TINY_V2_WEIGHTS
    assert shipped_weights("siamrpn-tiny") == TINY_V2_WEIGHTS  # a bare name is its newest version
    assert shipped_weights("siamrpn-tiny-lt-v1") == DEFAULT_TINY_WEIGHTS  # v1's network, long-term search
    assert DEFAULT_TINY_WEIGHTS.is_file() and TINY_V2_WEIGHTS.is_file()
    assert DEFAULT_TINY_WEIGHTS != TINY_V2_WEIGHTS


def test_trackers_without_shipped_weights_and_unknown_ids_have_none():
    assert shipped_weights("opencv-mil-v1") is None
    assert shipped_weights("siamrpn-r50-v1") is None  # pysot's checkpoint: the user gives it
    assert shipped_weights("no-such-tracker") is None
