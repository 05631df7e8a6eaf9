"""``data.source: flight-logs``: training trajectories, latency schedule and tracker noise from
mission run folders, the ``data.mix`` of sources, and the sampler's groups."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pvtpp.config import ConfigError, from_dict
from pvtpp.records.flightlog import FlightLogWriter, FlightRecord
from pvtpp.records.mission import CAMERA, FLIGHT_LOG, GROUND_TRUTH, FrameTruth, TruthWriter
from pvtpp.records.raw import RawFormatError
from pvtpp.train.config import TrainConfig
from pvtpp.train.flight_logs import read_flight_data, stabilised_trajectories
from pvtpp.train.run import load_groups
from pvtpp.train.sampling import SamplingConfig, TemporalSampler, TrajectoryGroup

CAM = {"fx_px": 100.0, "fy_px": 100.0, "cx_px": 320.0, "cy_px": 240.0}
VEHICLE = (0.0, 0.0, -10.0)
# (frame, target NED, box w, h, visibility): rays from the vehicle 10 m up
FRAMES = [
    (0, (10.0, 0.0, 0.0), 20.0, 40.0, "IN_VIEW"),  # az 0, el -45 deg: the reference
    (1, (0.0, 10.0, 0.0), 21.0, 41.0, "IN_VIEW"),  # az +90 deg, el -45 deg
    (2, (10.0 * math.sqrt(3.0), 0.0, 0.0), 22.0, 42.0, "IN_VIEW"),  # az 0, el -30 deg
    (3, (0.0, 0.0, 0.0), 22.0, 42.0, "OUT_OF_VIEW"),  # ends the first trajectory
    (4, (0.0, -10.0, -10.0), 23.0, 43.0, "IN_VIEW"),  # a new trajectory: its own reference
    (5, (10.0, -10.0, -10.0), 23.0, 43.0, "IN_VIEW"),  # az -45 deg, el 0
]


def _truth(frame: int, target: tuple, w: float, h: float, vis: str) -> FrameTruth:
    from pvtpp.types import Box

    box = None if vis == "OUT_OF_VIEW" else Box.from_xywh([300.0, 200.0, w, h])
    return FrameTruth(frame, frame / 30.0, box, vis, 1.0 if box else 0.0, target, VEHICLE, (640, 480))


def _record(frame: int, box: list[float] | None, gt: list[float], valid: bool = True) -> FlightRecord:
    t = frame / 30.0
    return FlightRecord(frame, t, t, t + 0.05, box, 0.9, "ACTIVE", valid=valid, gt_xywh=gt)


def make_run(folder: Path, camera: dict | None = CAM) -> Path:
    """A tiny run folder: ground truth of FRAMES, a flight log of 5 results, camera.json."""
    folder.mkdir(parents=True)
    with TruthWriter(folder / GROUND_TRUTH) as w:
        for f in FRAMES:
            w.write(_truth(*f))
    gt = [100.0, 100.0, 20.0, 40.0]
    with FlightLogWriter(folder / FLIGHT_LOG, tracker="t") as w:
        w.write(_record(0, [102.0, 96.0, 20.0, 40.0], gt))  # centre error (+0.1 w, -0.1 h)
        w.write(_record(2, [100.0, 100.0, 20.0 * math.e**0.1, 40.0], gt))  # wider by e^0.1 (centre moves)
        w.write(_record(5, None, gt))  # no box: ends the residual block
        w.write(_record(6, [100.0, 100.0, 20.0, 40.0], gt))
        w.write(_record(7, [140.0, 100.0, 20.0, 40.0], gt))  # 2 sizes off: left out
    if camera is not None:
        (folder / CAMERA).write_text(json.dumps(camera))
    return folder


def test_stabilised_trajectory_by_hand(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run")
    from pvtpp.records.mission import read_camera

    trajs = stabilised_trajectories(run / GROUND_TRUTH, read_camera(run / CAMERA))
    assert [len(t) for t in trajs] == [3, 2]
    centres = [t[:, :2] + t[:, 2:] / 2 for t in trajs]
    s_az = 100.0 * math.cos(-math.pi / 4)  # fx · cos(el_0)
    np.testing.assert_allclose(centres[0][0], [320.0, 240.0], atol=1e-9)
    np.testing.assert_allclose(centres[0][1], [320.0 + s_az * math.pi / 2, 240.0], atol=1e-9)
    # 15 degrees higher: 100 px/rad · pi/12 up
    np.testing.assert_allclose(centres[0][2], [320.0, 240.0 - 100.0 * math.pi / 12], atol=1e-9)
    # the second run's reference is its own first ray (az -90, el 0): then 45 degrees to the right
    np.testing.assert_allclose(centres[1][0], [320.0, 240.0], atol=1e-9)
    np.testing.assert_allclose(centres[1][1], [320.0 + 100.0 * math.pi / 4, 240.0], atol=1e-9)
    # sizes are the ground-truth boxes'
    np.testing.assert_allclose(trajs[0][:, 2:], [[20, 40], [21, 41], [22, 42]])


def test_a_wrapping_azimuth_starts_a_new_trajectory(tmp_path: Path) -> None:
    # the target's ray at azimuth 0, 170, 190 (= -170) and 200 degrees, level with the vehicle
    run = tmp_path / "wrap"
    run.mkdir()
    with TruthWriter(run / GROUND_TRUTH) as w:
        for i, deg in enumerate((0.0, 170.0, 190.0, 200.0)):
            a = math.radians(deg)
            w.write(_truth(i, (10 * math.cos(a), 10 * math.sin(a), -10.0), 20.0, 40.0, "IN_VIEW"))
    from pvtpp.records.mission import read_camera

    (run / CAMERA).write_text(json.dumps(CAM))
    trajs = stabilised_trajectories(run / GROUND_TRUTH, read_camera(run / CAMERA))
    assert [len(t) for t in trajs] == [2, 2]
    u = [t[:, 0] + t[:, 2] / 2 for t in trajs]
    np.testing.assert_allclose(u[0], [320.0, 320.0 + 100.0 * math.radians(170)], atol=1e-9)
    # the second starts at 190 degrees as its own reference: 10 degrees on
    np.testing.assert_allclose(u[1], [320.0, 320.0 + 100.0 * math.radians(10)], atol=1e-9)


def test_schedule_and_residuals(tmp_path: Path) -> None:
    data = read_flight_data(make_run(tmp_path / "runs" / "a"))
    assert sorted(data.strides_frames) == [1, 1, 2, 3]
    assert len(data.residuals) == 2
    np.testing.assert_allclose(data.residuals[0][0], [0.1, -0.1, 0.0, 0.0], atol=1e-12)
    dx = (20.0 * math.e**0.1 - 20.0) / 2 / 20.0
    np.testing.assert_allclose(data.residuals[0][1], [dx, 0.0, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(data.residuals[1], [[0.0, 0.0, 0.0, 0.0]])
    # a folder of run folders is searched
    make_run(tmp_path / "runs" / "b")
    assert len(read_flight_data(tmp_path / "runs").runs) == 2


def test_bad_input_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(RawFormatError, match="no run folder"):
        read_flight_data(tmp_path)
    run = make_run(tmp_path / "nocam", camera=None)
    with pytest.raises(RawFormatError, match=r"nocam/camera\.json: no camera intrinsics"):
        read_flight_data(run)
    run = make_run(tmp_path / "badcam", camera={**CAM, "fx_px": 0.0})
    with pytest.raises(RawFormatError, match=r"badcam/camera\.json: focal lengths must be finite and > 0"):
        read_flight_data(run)
    run = make_run(tmp_path / "extra", camera={**CAM, "k1": 0.1})
    with pytest.raises(RawFormatError, match=r"extra/camera\.json: expected the fields fx_px"):
        read_flight_data(run)
    run = make_run(tmp_path / "badgt")
    lines = (run / GROUND_TRUTH).read_text().splitlines()
    lines[2] = lines[2].replace('"vehicle_ned_m": [0.0, 0.0, -10.0]', '"vehicle_ned_m": null')
    (run / GROUND_TRUTH).write_text("\n".join(lines) + "\n")
    with pytest.raises(RawFormatError, match=r"ground_truth\.jsonl:3: no vehicle_ned_m"):
        read_flight_data(run)
    lines[2] = '{"frame_index": "x"}'
    (run / GROUND_TRUTH).write_text("\n".join(lines) + "\n")
    with pytest.raises(RawFormatError, match=r"ground_truth\.jsonl:3: bad ground-truth record"):
        read_flight_data(run)


def _line(n: int, step: float) -> np.ndarray:
    t = np.arange(n, dtype=np.float64)
    return np.stack([100 + step * t, 100 + 0 * t, 20 + 0 * t, 20 + 0 * t], axis=1)


def test_groups_weights_schedule_and_residual_noise() -> None:
    cfg = SamplingConfig(num_input=3, num_targets=2, input_noise=0.0, input_noise_prob=1.0)
    block = np.tile([[0.25, 0.0, 0.0, 0.0]], (6, 1))
    flights = TrajectoryGroup([_line(60, 2.0)], weight=0.25, strides_frames=(1, 7), residuals=(block,))
    synth = TrajectoryGroup([_line(60, 1.0), _line(60, 1.0)], weight=0.75)
    s = TemporalSampler.mixed([synth, flights], cfg)
    rng = np.random.default_rng(0)
    samples = [s.sample(rng) for _ in range(2000)]
    from_flights = [x for x in samples if x.sequence == 2]
    assert 0.2 < len(from_flights) / len(samples) < 0.3
    assert {x.stride for x in from_flights} == {1, 7}
    assert {x.stride for x in samples if x.sequence != 2} == {3, 4, 5}
    # flight samples get the logged error (a quarter size to the right), the others none
    for x in from_flights[:20]:
        truth = _line(60, 2.0)[list(x.input_frames)]
        np.testing.assert_allclose(x.input_boxes[:, 0] - truth[:, 0], 5.0)
    other = next(x for x in samples if x.sequence != 2)
    np.testing.assert_allclose(other.input_boxes, _line(60, 1.0)[list(other.input_frames)])


def test_one_group_samples_as_a_plain_list() -> None:
    cfg = SamplingConfig(input_noise=0.05, input_noise_prob=0.5)
    trajs = [_line(80, 1.5), _line(90, 0.5)]
    a = TemporalSampler(trajs, cfg)
    b = TemporalSampler.mixed([TrajectoryGroup(trajs)], cfg)
    ra, rb = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(50):
        x, y = a.sample(ra), b.sample(rb)
        assert x.input_frames == y.input_frames
        np.testing.assert_array_equal(x.motion, y.motion)


def test_config_mix_and_flight_logs_source(tmp_path: Path) -> None:
    make_run(tmp_path / "runs" / "a")
    make_run(tmp_path / "runs" / "b")
    d = {
        "data": {
            "source": "smooth",
            "smooth": {"num_sequences": 3, "length_frames": 40},
            "mix": [{"source": "flight-logs", "path": str(tmp_path / "runs"), "weight": 0.4}],
        },
    }
    groups = load_groups(from_dict(TrainConfig, d))
    assert [g.weight for g in groups] == pytest.approx([0.6, 0.4])
    assert len(groups[0].trajectories) == 3 and len(groups[1].trajectories) == 4
    assert sorted(groups[1].strides_frames) == [1, 1, 1, 1, 2, 2, 3, 3]
    off = {**d["data"], "flight_logs": {"latency_schedule": False, "tracker_noise": False}}
    g = load_groups(from_dict(TrainConfig, {"data": off}))[1]
    assert g.strides_frames == () and g.residuals == ()
    only = {"data": {"source": "flight-logs", "path": str(tmp_path / "runs" / "a")}}
    assert len(load_groups(from_dict(TrainConfig, only))) == 1
    with pytest.raises(ValueError, match="data.path is required"):
        load_groups(from_dict(TrainConfig, {"data": {"source": "flight-logs"}}))


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"mix": [{"source": "smooth", "weight": 1.0}]}, "weight"),
        ({"mix": [{"source": "smooth", "weight": 0.6}, {"source": "smooth", "weight": 0.5}]}, "sum to 1.1"),
        ({"mix": [{"source": "smooth", "weigth": 0.5}]}, "weigth"),
        ({"flight_logs": {"noise": True}}, "noise"),
        ({"source": "flight-log"}, "flight-logs"),
    ],
)
def test_config_errors(data: dict, match: str) -> None:
    with pytest.raises((ConfigError, ValueError), match=match):
        from_dict(TrainConfig, {"data": data})
