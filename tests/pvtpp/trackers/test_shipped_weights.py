"""Which weights a tracker id loads when no checkpoint is given (export and run.json read it)."""

import hashlib

import pytest

import pvtpp.registries
from missions.provenance import checkpoint_entry, weights_sha256
from pvtpp.registries import TRACKERS
from pvtpp.registry import Registry
from pvtpp.trackers import shipped_weights
from pvtpp.trackers.onnx_runtime import DEFAULT_TINY_EXPORT
from pvtpp.trackers.siamrpn import DEFAULT_TINY_WEIGHTS
from pvtpp.trackers.siamrpn_tiny_v2 import TINY_V2_WEIGHTS


def test_ids_aliases_and_bare_names_resolve_to_their_own_weights():
    assert shipped_weights("siamrpn-tiny-v1") == DEFAULT_TINY_WEIGHTS
    assert shipped_weights("default") == DEFAULT_TINY_WEIGHTS  # the companion's default tracker
    assert shipped_weights("siamrpn-tiny-v2") == TINY_V2_WEIGHTS
    assert shipped_weights("siamrpn-tiny") == TINY_V2_WEIGHTS  # a bare name is its newest version
    assert shipped_weights("siamrpn-tiny-lt-v1") == DEFAULT_TINY_WEIGHTS  # v1's network, long-term search
    assert (
        shipped_weights("siamrpn-tiny-adaptive-v1") == DEFAULT_TINY_WEIGHTS
    )  # v1's network, updated exemplar
    assert DEFAULT_TINY_WEIGHTS.is_file() and TINY_V2_WEIGHTS.is_file()
    assert DEFAULT_TINY_WEIGHTS != TINY_V2_WEIGHTS


def test_the_onnx_tracker_ships_its_export_folder():
    assert shipped_weights("siamrpn-tiny-onnx-v1") == DEFAULT_TINY_EXPORT
    assert (DEFAULT_TINY_EXPORT / "manifest.json").is_file()


def test_every_declared_weights_path_exists():
    declared = {e.id: e.shipped_weights() for e in TRACKERS.entries() if e.weights}
    assert set(declared) == {
        "siamrpn-tiny-v1", "default", "siamrpn-tiny-lt-v1", "siamrpn-tiny-adaptive-v1", "siamrpn-tiny-v2",
        "siamrpn-tiny-adaptive-v2",
        "siamrpn-tiny-onnx-v1", "siamrpn-tiny-onnx-adaptive-v1",
    }  # fmt: skip
    assert all(p.exists() for p in declared.values()), declared


def test_trackers_without_shipped_weights_and_unknown_ids_have_none():
    assert shipped_weights("opencv-mil-v1") is None
    assert shipped_weights("siamrpn-r50-v1") is None  # pysot's checkpoint: the user gives it
    assert shipped_weights("no-such-tracker") is None


def test_a_new_tracker_is_named_in_provenance_by_its_registration_alone(monkeypatch):
    registry = Registry("tracker")
    registry.register(
        "test-tiny-v1", "pvtpp.trackers.siamrpn:SiamRPNTracker.tiny", "", f"{__name__}:TINY_V2_WEIGHTS"
    )
    monkeypatch.setattr(pvtpp.registries, "TRACKERS", registry)
    entry = checkpoint_entry("tracker", "test-tiny", None)
    assert entry["checkpoint"] == "pvtpp/trackers/weights/siamrpn_tiny_v2.pt" and entry["shipped"] is True
    assert entry["sha256"] == hashlib.sha256(TINY_V2_WEIGHTS.read_bytes()).hexdigest()
    with pytest.raises(ValueError, match="weights 'nowhere' must look like 'module:attr'"):
        registry.register("test-odd-v1", "pvtpp.trackers.siamrpn:SiamRPNTracker.tiny", "", "nowhere")


def test_provenance_names_the_export_folder_and_hashes_its_files(tmp_path):
    entry = checkpoint_entry("tracker", "siamrpn-tiny-onnx-v1", None)
    assert entry["checkpoint"] == "pvtpp/trackers/weights/siamrpn_tiny_onnx" and entry["shipped"] is True
    lines = "".join(
        f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}\n"
        for p in sorted(DEFAULT_TINY_EXPORT.iterdir())
    )
    assert entry["sha256"] == hashlib.sha256(lines.encode()).hexdigest()
    copy = tmp_path / "export"
    (copy / "sub").mkdir(parents=True)
    (copy / "a.onnx").write_bytes(b"a")
    (copy / "sub" / "b.onnx").write_bytes(b"b")
    first = weights_sha256(copy)
    (copy / "sub" / "b.onnx").write_bytes(b"B")  # any file's bytes change the folder's digest
    assert first is not None and weights_sha256(copy) not in (None, first)
    assert weights_sha256(tmp_path / "missing") is None
