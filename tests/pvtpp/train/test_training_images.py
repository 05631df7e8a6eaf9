"""Visual training on the real training sets' layouts with their images (GOT-10k, LaSOT, ImageNet
VID), on tiny generated JPEGs in the official folder structures."""

import numpy as np
import pytest

from pvtpp.cli import main
from pvtpp.data.training_sets import (
    TrainingSetError,
    got10k_sequences,
    lasot_sequences,
    read_got10k,
    read_lasot,
    read_vid,
    vid_sequences,
)

N = 12  # frames per video


def _jpegs(folder, n, name, first=0):
    """Frame i (file number ``first + i``) is a uniform grey 20 * i (JPEG keeps a uniform image
    within a level or two)."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / name.format(first + i)), np.full((48, 64, 3), 20 * i, np.uint8))


def _rows(n, x0=4.0):
    return "\n".join(f"{x0 + i:g},6,12,10" for i in range(n)) + "\n"


def _got10k(root):
    seq = root / "train" / "GOT-10k_Train_000001"
    _jpegs(seq, N, "{:08d}.jpg", first=1)  # GOT-10k numbers its frames from 00000001.jpg
    (seq / "groundtruth.txt").write_text(_rows(N))
    (seq / "absence.label").write_text("\n".join("1" if i == 2 else "0" for i in range(N)) + "\n")
    return root


def _lasot(root):
    seq = root / "airplane" / "airplane-1"
    _jpegs(seq / "img", N, "{:08d}.jpg", first=1)
    (seq / "groundtruth.txt").write_text(_rows(N))
    (seq / "full_occlusion.txt").write_text(",".join("0" for _ in range(N)))
    (seq / "out_of_view.txt").write_text(",".join("1" if i == 0 else "0" for i in range(N)))
    return root


def _vid_xml(objects):
    body = "".join(
        f"<object><trackid>{t}</trackid><name>n02958343</name><bndbox><xmax>{x + 12:g}</xmax>"
        f"<xmin>{x:g}</xmin><ymax>16</ymax><ymin>6</ymin></bndbox><occluded>0</occluded></object>"
        for t, x in objects
    )
    return (
        f"<annotation><folder>x</folder><size><width>64</width><height>48</height></size>{body}</annotation>"
    )


def _vid(root):
    rel = "ILSVRC2015_VID_train_0000/ILSVRC2015_train_00000000"
    ann = root / "Annotations" / "VID" / "train" / rel
    ann.mkdir(parents=True)
    _jpegs(root / "Data" / "VID" / "train" / rel, N, "{:06d}.JPEG")
    for i in range(N):
        objects = [(0, 4.0 + i)] + ([(1, 30.0 - i)] if i >= 4 else [])  # track 1 enters at frame 4
        (ann / f"{i:06d}.xml").write_text(_vid_xml(objects))
    return root


def _grey(seq, j):
    return float(seq.frame(j).mean())


def test_got10k_runs_come_with_their_images(tmp_path):
    seqs = got10k_sequences(_got10k(tmp_path))
    boxes = read_got10k(tmp_path)
    assert [len(s.gt_xywh) for s in seqs] == [len(b) for b in boxes] == [2, 9]
    for s, b in zip(seqs, boxes):
        np.testing.assert_array_equal(s.gt_xywh, b)
    later = seqs[1]  # frames 3..11 (frame 2 absent): its first image is 00000004.jpg
    assert later.frame(0).shape == (48, 64, 3)
    assert abs(_grey(later, 0) - 60) < 3 and abs(_grey(later, 8) - 220) < 3
    np.testing.assert_allclose(later.gt_xywh[0], [7, 6, 12, 10])


def test_lasot_runs_come_with_their_images(tmp_path):
    (seq,) = lasot_sequences(_lasot(tmp_path))
    (boxes,) = read_lasot(tmp_path)
    np.testing.assert_array_equal(seq.gt_xywh, boxes)
    assert len(boxes) == N - 1 and abs(_grey(seq, 0) - 20) < 3  # frame 0 out of view


def test_vid_tracks_are_trajectories_with_their_images(tmp_path):
    seqs = vid_sequences(_vid(tmp_path))
    boxes = read_vid(tmp_path)
    assert [len(s.gt_xywh) for s in seqs] == [len(b) for b in boxes] == [N, N - 4]
    np.testing.assert_allclose(boxes[0][3], [7, 6, 12, 10])  # corners -> x, y, w, h
    np.testing.assert_allclose(boxes[1][0], [26, 6, 12, 10])
    assert abs(_grey(seqs[1], 0) - 80) < 3  # track 1 starts at frame 4


def test_missing_images_and_bad_xml_are_named(tmp_path):
    root = _got10k(tmp_path / "got")
    (root / "train" / "GOT-10k_Train_000001" / "00000012.jpg").unlink()
    with pytest.raises(TrainingSetError, match="GOT-10k GOT-10k_Train_000001: 11 images for 12 annotated"):
        got10k_sequences(root)
    vid = _vid(tmp_path / "vid")
    bad = next((vid / "Annotations").rglob("000003.xml"))
    bad.write_text("<annotation><object><trackid>0</trackid></object></annotation>")
    with pytest.raises(TrainingSetError, match=r"000003.xml: an <object> needs <trackid> and <bndbox>"):
        read_vid(vid)


@pytest.mark.parametrize(("source", "make"), [("got10k", _got10k), ("lasot", _lasot), ("vid", _vid)])
def test_visual_training_runs_on_each_layout(tmp_path, source, make):
    """`pvtpp train` of P_V with the default tracker's features on the layout's images (the old
    code refused any source but the synthetic one for visual training)."""
    root = make(tmp_path / "data")
    out = tmp_path / "v.pt"
    args = ["train", "--no-progress", "--out", str(out), "--set", f"data.source={source}"]
    for kv in (
        f"data.path={root}",
        "net.kind=visual",
        "net.num_output=1",
        "net.dwconv_hd=8",
        "sampling.latency_frames=1",
        "sampling.jitter_frames=0",
        "sampling.samples_per_epoch=2",
        "optim.batch_size=2",
        "optim.epochs=1",
        "optim.neck_lr=0",
        "features=tracker",
    ):
        args += ["--set", kv]
    assert main(args) == 0
    assert out.exists()
