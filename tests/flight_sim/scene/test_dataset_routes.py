"""``flight-sim dataset --routes random-turns``: manoeuvres, look-alikes and the missions' chase geometry."""

import csv
import json
import math

import numpy as np
import pytest

from flight_sim.scene.dataset import export_dataset
from flight_sim.scene.dataset_routes import manoeuvre_sequence
from flight_sim.scene.library import ALTITUDE_M, BEHIND_M, PERSON_ALTITUDE_M, PERSON_BEHIND_M
from flight_sim.scene.scenarios import get_scenario
from flight_sim.scene.targets import Trajectory
from pvtpp.data.base import read_annotation

BASE = get_scenario("follow-car-v1")


def _turned_deg(sc, seconds: float) -> float:
    """How far the target's heading has turned (at most) over the first ``seconds``."""
    traj = Trajectory(sc.target.path)
    h = np.unwrap(np.radians([traj.state(t).heading_deg for t in np.arange(0.0, seconds, 0.1)]))
    return math.degrees(float(np.max(np.abs(h - h[0]))))


def test_every_sequence_gets_a_manoeuvre_in_the_missions_geometry():
    turned, shapes, kinds = [], set(), []
    for i in range(24):
        rng = np.random.default_rng([1_000_000, i, 0xDA7A])
        sc, chase = manoeuvre_sequence(BASE, ("car", "person"), rng, i, 150, 12345)
        kinds.append(sc.target.kind)
        shapes.add(sc.target.path.type)
        behind, alt = (
            (BEHIND_M, ALTITUDE_M) if sc.target.kind == "car" else (PERSON_BEHIND_M, PERSON_ALTITUDE_M)
        )
        assert 0.85 * behind <= chase.behind_m <= 1.15 * behind
        assert 0.85 * alt <= chase.altitude_m <= 1.15 * alt
        assert sc.camera.hfov_deg == (BASE.camera.hfov_deg if sc.target.kind == "car" else 50.0)
        assert sc.duration_s >= 5.0 and sc.target.path.duration_s >= sc.duration_s
        if sc.target.kind == "person":
            assert sc.target.height_m == pytest.approx(1.75) and not sc.occluders
        for d in sc.distractors:  # look-alikes: the target's kind, nearly its colour
            assert d.kind == sc.target.kind
            assert max(abs(a - b) for a, b in zip(d.color_bgr, sc.target.color_bgr)) <= 15
        if sc.target.path.type in ("waypoints", "uturn"):
            turned.append(_turned_deg(sc, 150 / BASE.camera.fps))
    assert kinds == ["car", "person"] * 12
    assert {"waypoints", "uturn", "scurve", "random"} <= shapes
    # the turns happen inside the sequence (a target that starts slowly may be mid-corner at its
    # end): the aspect rotates in the image
    assert min(turned) >= 25.0 and np.mean(np.array(turned) >= 60.0) >= 0.75, np.round(turned)


def test_an_unknown_target_kind_is_refused():
    with pytest.raises(ValueError, match="unknown kind"):
        manoeuvre_sequence(BASE, ("bus",), np.random.default_rng(0), 0, 10, 1)


def test_random_turns_export_records_kinds_and_look_alike_boxes(tmp_path):
    def export(out):
        return export_dataset(
            BASE, 2, out, seed=1_000_000, n_frames=6, show_progress=False, routes="random-turns",
            targets=("car", "person"),
        )  # fmt: skip

    infos = export(tmp_path / "a")
    assert [i.target_kind for i in infos] == ["car", "person"]
    meta = json.loads((tmp_path / "a" / "dataset.json").read_text())
    assert meta["routes"] == "random-turns"
    assert [s["target_kind"] for s in meta["sequences"]] == ["car", "person"]
    for info in infos:
        with open(tmp_path / "a" / info.name / "lookalikes.csv") as f:
            rows = list(csv.DictReader(f))
        for r in rows:
            assert 1 <= int(r["frame"]) <= 6
            x, y, w, h = (float(r[k]) for k in ("x", "y", "w", "h"))
            assert x >= 0 and y >= 0 and w >= 4 and h >= 4 and x + w <= 640.01 and y + h <= 480.01
    # reproducible from the export seed
    export(tmp_path / "b")
    for info in infos:
        np.testing.assert_array_equal(
            read_annotation(tmp_path / "a" / info.name / "groundtruth_rect.txt"),
            read_annotation(tmp_path / "b" / info.name / "groundtruth_rect.txt"),
        )


def test_look_alikes_in_view_are_written(tmp_path):
    sc = get_scenario("follow-car-trees-v0")
    export_dataset(sc, 1, tmp_path, seed=5, n_frames=4, show_progress=False)
    with open(tmp_path / f"{sc.id}_000" / "lookalikes.csv") as f:
        rows = list(csv.DictReader(f))
    # the look-alike parked 42 m ahead is in the image from the start; the oncoming one (110 m) is not
    assert [(int(r["frame"]), r["index"]) for r in rows] == [(k, "0") for k in (1, 2, 3, 4)]
    gt = read_annotation(tmp_path / f"{sc.id}_000" / "groundtruth_rect.txt")
    assert all(float(r["y"]) + float(r["h"]) < gt[0, 1] for r in rows)  # ahead: higher in the image
