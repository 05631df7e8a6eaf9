"""Real-time serve with the camera: frames on the exposure grid, paced to the wall clock, with ground truth."""

import threading
import time

from companion.wire import GroundTruth, decode_frame, keys, zenoh_config


def test_realtime_frames_follow_the_exposure_grid():
    import zenoh

    from flight_sim.serve import ServeConfig, SimServer

    endpoint = "tcp/127.0.0.1:17520"
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            mode="realtime",
            mavlink=("udpout:127.0.0.1:14660",),
            zenoh_listen=(endpoint,),
            frame_encoding="jpeg",
        )
    )
    session = zenoh.open(zenoh_config(connect=[endpoint]))
    headers, gts = [], []
    k = keys()
    session.declare_subscriber(k.frames, lambda s: headers.append(decode_frame(s.payload.to_bytes())[0]))
    session.declare_subscriber(k.ground_truth, lambda s: gts.append(GroundTruth.unpack(s.payload.to_bytes())))
    time.sleep(0.3)
    th = threading.Thread(target=srv.run, daemon=True)
    t0 = time.monotonic()
    th.start()
    try:
        time.sleep(2.0)
    finally:
        srv.stop()
        th.join(timeout=5)
        wall = time.monotonic() - t0
        srv.close()
        session.close()
    sim_s = srv.stats.sim_s
    # paced to the wall clock: never ahead of it (a loaded CPU may make it fall a little behind)
    assert 0.5 * wall < sim_s <= wall + 0.05, (sim_s, wall)
    assert len(headers) >= 0.9 * sim_s * 30, (len(headers), sim_s)
    idx = [h.frame_index for h in headers]
    assert idx == list(range(idx[0], idx[0] + len(idx)))  # none lost or reordered
    for h in headers:
        assert h.t_capture_ns == h.frame_index * 1_000_000_000 // 30  # exposure time, not render time
        assert h.encoding.name == "JPEG"
    by_index = {g.frame_index: g for g in gts}
    assert all(h.frame_index in by_index for h in headers[:-1])
