"""Hostile and malformed camera commands (issue 15, findings 1 and 10), real pymavlink on loopback:
every command the camera component handles, with NaN / inf / -inf / 1e30 / -1 in each parameter,
as COMMAND_LONG and as COMMAND_INT, is ACKed and never raised; COMMAND_INT drives tracking as
COMMAND_LONG does; a handler that raises is answered FAILED and the component goes on."""

from __future__ import annotations

import logging
import math

import pytest
from pymavlink import mavutil

from companion.command_params import INT32_MAX, command_params, whole_number
from companion.mavlink_ids import COMPONENT_CAMERA
from tests.companion.harness import make_rig, wait_for

m = mavutil.mavlink

NAN, INF = math.nan, math.inf
BAD_FLOATS = (NAN, INF, -INF, 1e30, -1.0)
#: COMMAND_INT's x / y are int32: "not set", the extremes, -1
BAD_INTS = (INT32_MAX, -(2**31), 2**31 - 2, -1)

#: a valid form of every command the camera component handles (params 1..7)
GOOD = {
    m.MAV_CMD_REQUEST_MESSAGE: (m.MAVLINK_MSG_ID_CAMERA_INFORMATION, 0, 0, 0, 0, 0, 0),
    m.MAV_CMD_REQUEST_CAMERA_INFORMATION: (1, 0, 0, 0, 0, 0, 0),
    m.MAV_CMD_SET_MESSAGE_INTERVAL: (m.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS, 50_000, 0, 0, 0, 0, 0),
    m.MAV_CMD_CAMERA_TRACK_RECTANGLE: (0.2, 0.2, 0.4, 0.4, 0, 0, 0),
    m.MAV_CMD_CAMERA_TRACK_POINT: (0.5, 0.5, 0.05, 0, 0, 0, 0),
    m.MAV_CMD_CAMERA_STOP_TRACKING: (0, 0, 0, 0, 0, 0, 0),
}
#: the parameters (0-based) each command reads: a non-finite or huge value there is never ACCEPTED
USED = {
    m.MAV_CMD_REQUEST_MESSAGE: {0},
    m.MAV_CMD_REQUEST_CAMERA_INFORMATION: {0},
    m.MAV_CMD_SET_MESSAGE_INTERVAL: {0, 1},
    m.MAV_CMD_CAMERA_TRACK_RECTANGLE: {0, 1, 2, 3, 4},
    m.MAV_CMD_CAMERA_TRACK_POINT: {0, 1, 2, 3},
    m.MAV_CMD_CAMERA_STOP_TRACKING: {0},
}
RESULTS = {
    m.MAV_RESULT_ACCEPTED,
    m.MAV_RESULT_TEMPORARILY_REJECTED,
    m.MAV_RESULT_DENIED,
    m.MAV_RESULT_UNSUPPORTED,
    m.MAV_RESULT_FAILED,
}


def _acks(rig, command: int) -> list:
    return [msg for _, msg in rig.gcs_of_type("COMMAND_ACK") if msg.command == command]


def _send_long(rig, command: int, params) -> None:
    rig.gcs.mav.command_long_send(1, COMPONENT_CAMERA, command, 0, *[float(v) for v in params])


def _send_int(rig, command: int, params, x: int = 0, y: int = 0, frame: int = m.MAV_FRAME_MISSION) -> None:
    p = [float(v) for v in params]
    rig.gcs.mav.command_int_send(1, COMPONENT_CAMERA, frame, command, 0, 0, *p[:4], x, y, p[6])


def _cases():
    """(form, command, param index, value, params, x, y) for every command, param and bad value."""
    for cmd, good in GOOD.items():
        for i in range(7):
            for v in BAD_FLOATS:
                params = list(good)
                params[i] = v
                yield "long", cmd, i, v, params, 0, 0
            values = BAD_INTS if i in (4, 5) else BAD_FLOATS
            for v in values:
                params = list(good)
                x, y = int(good[4]), int(good[5])
                if i == 4:
                    x = v
                elif i == 5:
                    y = v
                else:
                    params[i] = v
                yield "int", cmd, i, v, params, x, y


@pytest.fixture
def rig():
    r = make_rig(47461, 47462)
    assert wait_for(r, lambda: r.gcs_of_type("HEARTBEAT"), max_steps=50)
    r.step(n=3)  # frames flow: a valid track command is ACCEPTED
    yield r
    r.close()


def test_every_command_with_every_bad_parameter_is_acked_and_the_component_goes_on(rig):
    camera = rig.companion.camera
    assert set(camera.handled_commands) == set(GOOD), "a new camera command needs its row here"
    n_cases = 0
    for form, cmd, i, v, params, x, y in _cases():
        n_before = len(_acks(rig, cmd))
        if form == "long":
            _send_long(rig, cmd, params)
        else:
            _send_int(rig, cmd, params, x, y)
        got = wait_for(rig, lambda c=cmd, n=n_before: len(_acks(rig, c)) > n, max_steps=40)
        assert got, f"no ACK for {form} command {cmd} with param{i + 1} = {v!r}"
        ack = _acks(rig, cmd)[-1]
        assert ack.result in RESULTS
        is_unset = form == "int" and v == INT32_MAX  # reads as NaN
        hostile = is_unset or (isinstance(v, float) and (not math.isfinite(v) or abs(v) >= 1e30))
        if i in USED[cmd] and hostile:
            assert ack.result != m.MAV_RESULT_ACCEPTED, (form, cmd, i, v)
        n_cases += 1
    assert n_cases == len(GOOD) * (7 * 5 + 5 * 5 + 2 * 4)
    assert camera.n_errors == 0, "validation, not the FAILED guard, answered every case"
    rig.step(n=3)
    for cmd in GOOD:  # exactly one ACK per command sent
        n_sent = sum(1 for c in _cases() if c[1] == cmd)
        assert len(_acks(rig, cmd)) == n_sent, cmd

    # a good command afterwards is still answered, on both forms
    n_info = len(rig.gcs_of_type("CAMERA_INFORMATION"))
    _send_long(rig, m.MAV_CMD_REQUEST_MESSAGE, GOOD[m.MAV_CMD_REQUEST_MESSAGE])
    _send_int(rig, m.MAV_CMD_REQUEST_MESSAGE, GOOD[m.MAV_CMD_REQUEST_MESSAGE])
    assert wait_for(rig, lambda: len(rig.gcs_of_type("CAMERA_INFORMATION")) >= n_info + 2, max_steps=50)
    assert [a.result for a in _acks(rig, m.MAV_CMD_REQUEST_MESSAGE)[-2:]] == [m.MAV_RESULT_ACCEPTED] * 2


def test_nan_message_id_is_denied_with_a_reason_and_the_companion_keeps_flying(rig):
    now = rig.clock.now_s()
    assert rig.companion.request_track(rig.camera_src.true_box(now), now)
    rig.step(n=20)
    for cmd in (m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAV_CMD_REQUEST_MESSAGE):
        _send_long(rig, cmd, (NAN, 50_000, 0, 0, 0, 0, 0))
        got = wait_for(rig, lambda c=cmd: _acks(rig, c), max_steps=40)
        assert got and got[0].result == m.MAV_RESULT_DENIED
    texts = [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]
    assert sum("message id nan is not one" in t for t in texts) == 2, texts
    t_after = rig.clock.now_s()
    rig.step(n=50)
    assert rig.companion.supervisor.state.value == "ACTIVE"
    setpoints = [t for t, _ in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if t > t_after]
    assert len(setpoints) >= 8  # 20 Hz for 0.5 s: still streaming


def test_command_int_tracks_sets_the_status_rate_and_stops(rig):
    _send_int(rig, m.MAV_CMD_SET_MESSAGE_INTERVAL, GOOD[m.MAV_CMD_SET_MESSAGE_INTERVAL])
    t = rig.clock.now_s()
    b = rig.camera_src.true_box(t).to_corners()
    rect = ((b[0] - 4) / 320, (b[1] - 4) / 240, (b[2] + 4) / 320, (b[3] + 4) / 240, 0, 0, 0)
    _send_int(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, rect, x=0)  # param5: camera id 0
    got = wait_for(rig, lambda: _acks(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE), max_steps=40)
    assert got and got[0].result == m.MAV_RESULT_ACCEPTED
    assert _acks(rig, m.MAV_CMD_SET_MESSAGE_INTERVAL)[0].result == m.MAV_RESULT_ACCEPTED
    rig.step(n=50)
    assert rig.companion.supervisor.state.value == "ACTIVE"
    assert len(rig.gcs_of_type("CAMERA_TRACKING_IMAGE_STATUS")) >= 8  # 20 Hz for 0.5 s
    # a camera id that is not ours, in COMMAND_INT's integer param5: DENIED
    _send_int(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, rect, x=3)
    assert wait_for(rig, lambda: len(_acks(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE)) >= 2, max_steps=40)
    assert _acks(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE)[1].result == m.MAV_RESULT_DENIED
    _send_int(rig, m.MAV_CMD_CAMERA_STOP_TRACKING, GOOD[m.MAV_CMD_CAMERA_STOP_TRACKING])
    got = wait_for(rig, lambda: _acks(rig, m.MAV_CMD_CAMERA_STOP_TRACKING), max_steps=40)
    assert got and got[0].result == m.MAV_RESULT_ACCEPTED
    assert rig.companion.supervisor.state.value == "IDLE"


def test_a_handler_that_raises_is_answered_failed_logged_once_and_the_loop_goes_on(rig, monkeypatch, caplog):
    def broken(cmd, now_s, report):
        raise ZeroDivisionError("a bug in a handler")

    monkeypatch.setitem(rig.companion.camera._handlers, m.MAV_CMD_REQUEST_CAMERA_INFORMATION, broken)
    caplog.set_level(logging.ERROR, logger="companion.camera_component")
    for _ in range(3):
        _send_long(rig, m.MAV_CMD_REQUEST_CAMERA_INFORMATION, (1, 0, 0, 0, 0, 0, 0))
    _send_int(rig, m.MAV_CMD_REQUEST_CAMERA_INFORMATION, (1, 0, 0, 0, 0, 0, 0))
    _send_long(rig, m.MAV_CMD_REQUEST_MESSAGE, GOOD[m.MAV_CMD_REQUEST_MESSAGE])
    assert wait_for(rig, lambda: _acks(rig, m.MAV_CMD_REQUEST_MESSAGE), max_steps=40)
    failed = _acks(rig, m.MAV_CMD_REQUEST_CAMERA_INFORMATION)
    assert [a.result for a in failed] == [m.MAV_RESULT_FAILED] * 4
    assert rig.companion.camera.n_errors == 4
    raised = [r for r in caplog.records if "raised, answered FAILED" in r.getMessage()]
    assert len(raised) == 1 and raised[0].exc_info is not None
    assert _acks(rig, m.MAV_CMD_REQUEST_MESSAGE)[0].result == m.MAV_RESULT_ACCEPTED
    assert rig.gcs_of_type("CAMERA_INFORMATION")


def test_command_int_through_the_autopilot_link_is_answered():
    r = make_rig(47463, 47464, camera_on_vehicle_link=True)
    try:
        gcs = m.MAVLink(r.autopilot.conn, srcSystem=255, srcComponent=190)
        r.step(n=3)
        gcs.command_int_send(
            1, 100, m.MAV_FRAME_MISSION, m.MAV_CMD_REQUEST_MESSAGE, 0, 0, 259, 0, 0, 0, 0, 0, 0
        )
        gcs.command_int_send(
            1, 100, m.MAV_FRAME_MISSION, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0, NAN, 0, 0, 0, 0, 0, 0
        )

        def acks():
            return {msg.command: msg.result for _, msg in r.autopilot.of_type("COMMAND_ACK")}

        assert wait_for(r, lambda: len(acks()) >= 2, max_steps=50)
        assert acks()[m.MAV_CMD_REQUEST_MESSAGE] == m.MAV_RESULT_ACCEPTED
        assert acks()[m.MAV_CMD_SET_MESSAGE_INTERVAL] == m.MAV_RESULT_DENIED
        assert r.autopilot.of_type("CAMERA_INFORMATION")
    finally:
        r.close()


def _command_int(frame: int, x: int, y: int):
    msg = m.MAVLink_command_int_message(1, 100, frame, 2005, 0, 0, 0.1, 0.2, 0.3, 0.4, x, y, 7.5)
    return command_params(msg)


def test_command_int_params_5_and_6_are_scaled_by_the_frame():
    assert _command_int(m.MAV_FRAME_MISSION, 3, -2).params[4:] == (3.0, -2.0, 7.5)
    glob = _command_int(m.MAV_FRAME_GLOBAL_INT, 473_977_418, 85_455_939).params
    assert glob[4] == pytest.approx(47.3977418) and glob[5] == pytest.approx(8.5455939)
    assert _command_int(m.MAV_FRAME_LOCAL_NED, 12_345, -5).params[4:6] == (1.2345, -0.0005)
    unset = _command_int(m.MAV_FRAME_MISSION, INT32_MAX, INT32_MAX).params
    assert math.isnan(unset[4]) and math.isnan(unset[5])
    assert _command_int(m.MAV_FRAME_MISSION, 0, 0).form == "COMMAND_INT"
    with pytest.raises(ValueError, match="not a command"):
        command_params(m.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))


def test_whole_number_refuses_what_is_not_a_finite_whole_number_in_range():
    assert whole_number(259.0, 0, 2**24 - 1) == 259
    for bad in (NAN, INF, -INF, 1e30, -1.0, 2.5):
        assert whole_number(bad, 0, 2**24 - 1) is None, bad
