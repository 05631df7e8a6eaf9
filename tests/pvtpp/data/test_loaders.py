import json

import numpy as np
import pytest

from pvtpp.data.base import Dataset, DatasetError, Sequence, read_annotation
from pvtpp.data.formats import detect_format, open_dataset
from pvtpp.data.synthetic import make_synthetic
from pvtpp.registries import DATASETS


def _write(path, rows, sep=","):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(sep.join(str(v) for v in r) for r in rows) + "\n")


def test_read_annotation_comma_whitespace_and_nan(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("1,2,3,4\n5 6\t7 8\nNaN,NaN,NaN,NaN\n\n")
    gt = read_annotation(p)
    assert gt.shape == (3, 4)
    assert gt[1].tolist() == [5, 6, 7, 8]
    assert np.isnan(gt[2]).all()


@pytest.mark.parametrize(
    ("text", "needle"),
    [("1,2,3\n", "row 1: expected 4 values"), ("1,2,3,4\n1,2,x,4\n", "row 2: not a number"), ("", "empty")],
)
def test_read_annotation_errors_name_file_and_row(tmp_path, text, needle):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(DatasetError, match=needle) as exc:
        read_annotation(p)
    assert "bad.txt" in str(exc.value)


def test_uav123_official_layout_with_attributes(tmp_path):
    root = tmp_path / "UAV123"
    _write(root / "anno/UAV123/bike1.txt", [[1, 2, 3, 4], [2, 3, 4, 5]])
    _write(root / "anno/UAV123/car1.txt", [[1, 1, 10, 10]] * 3)
    _write(root / "anno/UAV123/att/bike1.txt", [[1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1]])
    assert detect_format(root) == "uav123"
    ds = open_dataset(root)
    assert ds.names() == ["bike1", "car1"]
    assert ds["bike1"].attributes == {"SV", "FM", "SOB"}
    assert ds["car1"].attributes == frozenset()
    assert ds["car1"].n_frames == 3
    assert ds.with_attribute("FM")[0].name == "bike1"


def test_elae_flat_uav20l_layout_and_images(tmp_path):
    import cv2

    root = tmp_path / "UAV20L"
    _write(root / "anno/person7.txt", [[1, 2, 3, 4]] * 2)
    for i in range(2):
        (root / "data_seq/person7").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / f"data_seq/person7/{i + 1:06d}.jpg"), np.full((8, 8, 3), 50 * i, np.uint8))
    assert detect_format(root) == "uav20l"
    ds = open_dataset(root)
    assert ds.name == "UAV20L"
    assert ds["person7"].frame(1).shape == (8, 8, 3)


def test_dtb70_and_uavdt_layouts(tmp_path):
    dtb = tmp_path / "DTB70"
    _write(dtb / "Animal1/groundtruth_rect.txt", [[1, 2, 3, 4]] * 4)
    assert detect_format(dtb) == "dtb70"
    assert open_dataset(dtb)["Animal1"].n_frames == 4
    dt = tmp_path / "UAVDT"
    _write(dt / "anno/S0101_gt.txt", [[1, 2, 3, 4]] * 2)
    _write(dt / "anno/att/S0101_att.txt", [[0, 1, 0, 1, 0, 0, 0, 0]])
    assert detect_format(dt) == "uavdt"
    ds = open_dataset(dt)
    assert ds.names() == ["S0101"]
    assert ds["S0101"].attributes == {"CR", "SO"}


def test_a_simulator_export_is_named_by_its_scenario_not_dtb70(tmp_path):
    sim = tmp_path / "simdata"
    _write(sim / "follow-car-v0_000/groundtruth_rect.txt", [[1, 2, 3, 4]] * 3)
    (sim / "dataset.json").write_text(json.dumps({"scenario": "follow-car-v0", "seed": 0}))
    assert open_dataset(sim).name == "flight-sim follow-car-v0 (DTB70 layout)"
    (sim / "dataset.json").write_text("not json")
    assert open_dataset(sim).name == "DTB70"


def test_plain_folder_with_absent_flags_and_attributes(tmp_path):
    _write(tmp_path / "v1.txt", [[1, 2, 3, 4]] * 3, sep=" ")
    (tmp_path / "v1.absent.txt").write_text("0\n1\n0\n")
    (tmp_path / "attributes.json").write_text(json.dumps({"v1": ["OCC"]}))
    assert detect_format(tmp_path) == "folder"
    ds = open_dataset(tmp_path, "folder")
    assert ds.names() == ["v1"]
    assert ds["v1"].visible.tolist() == [True, False, True]
    assert ds["v1"].attributes == {"OCC"}
    (tmp_path / "v1.absent.txt").write_text("0\n1\n")
    with pytest.raises(DatasetError, match="expected 3 flags"):
        open_dataset(tmp_path, "folder")


def test_unknown_layout_and_bad_format(tmp_path):
    with pytest.raises(DatasetError, match="unknown dataset layout"):
        detect_format(tmp_path)
    _write(tmp_path / "v.txt", [[1, 2, 3, 4]])
    with pytest.raises(DatasetError, match="unknown dataset format"):
        open_dataset(tmp_path, "lasot")


def test_sequence_and_dataset_contract():
    with pytest.raises(DatasetError, match="N x 4"):
        Sequence("x", np.zeros((3, 3)))
    with pytest.raises(DatasetError, match="visibility flags"):
        Sequence("x", np.zeros((3, 4)), visible=np.ones(2, bool))
    s = Sequence("x", np.ones((3, 4)))
    with pytest.raises(DatasetError, match="no images"):
        s.frame(0)
    with pytest.raises(DatasetError, match="two sequences"):
        Dataset("d", (s, s))


def test_synthetic_is_seeded_and_attributed():
    a = make_synthetic(n_sequences=4, n_frames=120, seed=3)
    b = DATASETS.load("synthetic")(n_sequences=4, n_frames=120, seed=3)
    c = make_synthetic(n_sequences=4, n_frames=120, seed=4)
    assert all(np.array_equal(x.gt_xywh, y.gt_xywh) for x, y in zip(a, b))
    assert not np.array_equal(a.sequences[0].gt_xywh, c.sequences[0].gt_xywh)
    assert {"CM"} <= a.sequences[2].attributes and "CM" not in a.sequences[0].attributes
    assert np.array_equal(a.sequences[1].frame(5), b.sequences[1].frame(5))
    img = a.sequences[0].frame(0)
    x, y, w, h = a.sequences[0].gt_xywh[0]
    cx, cy = int(x + w / 2), int(y + h / 2)
    # the target is drawn in its two colours; the background never uses them
    assert tuple(img[cy, cx]) in {(20, 200, 240), (200, 40, 40)}
    assert (a.sequences[0].gt_xywh[:, 2:] > 0).all()


def test_every_format_opens_through_its_registered_loader():
    from pvtpp.data.formats import FORMATS

    for fmt in FORMATS:
        assert DATASETS.resolve(fmt).target.startswith("pvtpp.data."), fmt
        assert callable(DATASETS.load(fmt)), fmt
