"""Real-time serve with the camera: frames on the exposure grid, paced to the clock, with ground truth.

The clock the run is paced to is injected: a :class:`pvtpp.clock.VirtualClock` stands in for the wall
clock, so "never ahead of the clock" is checked exactly, however loaded the machine is.
"""

import threading
import time

from companion.wire import GroundTruth, decode_frame, keys, zenoh_config
from pvtpp.clock import VirtualClock


def _wait_for(cond, what: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s  # liveness only: a stalled run fails instead of hanging
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.002)


def test_realtime_frames_follow_the_exposure_grid():
    import zenoh

    from flight_sim.serve import ServeConfig, SimServer

    endpoint = "tcp/127.0.0.1:17520"
    clock = VirtualClock()
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            mode="realtime",
            mavlink=("udpout:127.0.0.1:14660",),
            zenoh_listen=(endpoint,),
            frame_encoding="jpeg",
        ),
        clock=clock,
    )
    session = zenoh.open(zenoh_config(connect=[endpoint]))
    headers, gts = [], []
    k = keys()
    session.declare_subscriber(k.frames, lambda s: headers.append(decode_frame(s.payload.to_bytes())[0]))
    session.declare_subscriber(k.ground_truth, lambda s: gts.append(GroundTruth.unpack(s.payload.to_bytes())))
    # the subscribers have met the publishers (zenoh's matching status), so no frame is put unseen
    _wait_for(
        lambda: srv._frames_pub.matching_status.matching and srv._gt_pub.matching_status.matching,
        "the subscribers",
    )
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    try:
        for tick in range(1, 21):  # 2 s of clock time, 100 ms at a time
            clock.advance_ns(100_000_000)
            n = 3 * tick + 1  # frames 0 .. 3 * tick are due by now (30 fps)
            _wait_for(lambda n=n: len(headers) >= n and srv.stats.frames >= n, f"frame {n - 1}")
            # paced to the clock: every frame that is due, none ahead of it
            assert srv.stats.frames == n and len(headers) == n, (srv.stats.frames, len(headers), n)
            assert headers[-1].t_capture_ns <= clock.now_ns()
    finally:
        srv.stop()
        th.join(timeout=5)
        srv.close()
        session.close()
    headers = headers[:61]
    assert [h.frame_index for h in headers] == list(range(61))  # none lost or reordered
    for h in headers:
        assert h.t_capture_ns == h.frame_index * 1_000_000_000 // 30  # exposure time, not render time
        assert h.encoding.name == "JPEG"
    by_index = {g.frame_index: g for g in gts}
    assert all(h.frame_index in by_index for h in headers[:-1])
