"""Training-set readers: PySOT train.json, GOT-10k and LaSOT layouts."""

import json

import numpy as np
import pytest

from pvtpp.data.training_sets import TrainingSetError, read_got10k, read_lasot, read_pysot_json


def test_pysot_json_splits_at_missing_frames(tmp_path):
    frames = {f"{i:08d}": [10 + i, 20, 40 + i, 60] for i in range(1, 6)}
    frames.update({f"{i:08d}": [10 + i, 20, 40 + i, 60] for i in range(8, 12)})
    data = {"vid/a": {"00": frames}, "vid/b": {"00": {"000000": [0, 0, 5, 5]}, "01": {}}}
    path = tmp_path / "train.json"
    path.write_text(json.dumps(data))
    runs = read_pysot_json(path)
    assert [len(r) for r in runs] == [5, 4]
    np.testing.assert_allclose(runs[0][0], [11, 20, 30, 40])  # corners -> x, y, w, h
    path.write_text(json.dumps({"v": {"00": {"x1": [0, 0, 1, 1]}}}))
    with pytest.raises(TrainingSetError, match="frame key 'x1' is not an integer"):
        read_pysot_json(path)
    path.write_text("{not json")
    with pytest.raises(TrainingSetError, match="train.json"):
        read_pysot_json(path)


def test_got10k_absence_splits(tmp_path):
    seq = tmp_path / "train" / "GOT-10k_Train_000001"
    seq.mkdir(parents=True)
    (seq / "groundtruth.txt").write_text("\n".join(f"{i},{i},10,10" for i in range(10)) + "\n")
    (seq / "absence.label").write_text("0\n0\n0\n1\n0\n0\n0\n0\n0\n0\n")
    runs = read_got10k(tmp_path)
    assert [len(r) for r in runs] == [3, 6]
    (seq / "groundtruth.txt").write_text("1,2,3,4\n1,2,3\n")
    with pytest.raises(TrainingSetError, match=r"groundtruth.txt:2: expected 4 values"):
        read_got10k(tmp_path)


def test_lasot_occlusion_and_out_of_view(tmp_path):
    seq = tmp_path / "airplane" / "airplane-1"
    seq.mkdir(parents=True)
    (seq / "groundtruth.txt").write_text("\n".join(f"{i},5,20,10" for i in range(8)))
    (seq / "full_occlusion.txt").write_text("0,0,1,0,0,0,0,0")
    (seq / "out_of_view.txt").write_text("0,0,0,0,0,0,0,1")
    runs = read_lasot(tmp_path)
    assert [len(r) for r in runs] == [2, 4]
    (seq / "out_of_view.txt").write_text("0,0")
    with pytest.raises(TrainingSetError, match="2 flags for 8 frames"):
        read_lasot(tmp_path)
