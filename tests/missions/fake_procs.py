"""Small stand-ins for `flight-sim serve` and `companion run`, for the runner's own tests.

They speak the real wire formats (MAVLink over loopback UDP, zenoh with companion.wire) with the
same command-line options as the real programs, but simulate almost nothing: the sim moves a
target box across a tiny image and climbs/descends on command; the companion "tracks" by
reporting the ground-truth box of the frame it started, ``latency`` later, shifted down by a
fixed offset (the target moves sideways).
Run as ``python -m tests.missions.fake_procs serve|run ...``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import yaml
import zenoh
from pymavlink import mavutil

from companion import wire

W, H, FPS = 320, 240, 30.0


def _box(i: int) -> tuple[float, float, float, float]:
    return (10.0 + 0.5 * i, 20.0, 8.0, 6.0)


def sim(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--scenario")
    p.add_argument("--seed", type=int)
    p.add_argument("--lockstep", action="store_true")
    p.add_argument("--realtime", action="store_true")
    p.add_argument("--mavlink", action="append")
    p.add_argument("--autopilot")
    p.add_argument("--zenoh-listen")
    p.add_argument("--lockstep-participant", action="append")
    p.add_argument("--control-hz")
    a = p.parse_args(argv)
    sess = zenoh.open(wire.zenoh_config(listen=[a.zenoh_listen]))
    k = wire.keys()
    block = zenoh.CongestionControl.BLOCK  # as the real simulator: lockstep never drops a message
    pub_gt, pub_fr, pub_tick = (
        sess.declare_publisher(x, congestion_control=block) for x in (k.ground_truth, k.frames, k.tick)
    )
    gcs = mavutil.mavlink_connection(a.mavlink[1], source_system=1, source_component=1, dialect="common")
    alt, alt_target, armed = 0.0, 0.0, False
    i = 0
    try:
        while True:
            t = i / FPS
            while (m := gcs.recv_match(blocking=False)) is not None:
                if m.get_type() == "COMMAND_LONG":
                    if m.command == 400:
                        armed = True
                    elif m.command == 22:
                        alt_target = float(m.param7)
                    elif m.command == 21:
                        alt_target = 0.0
                    gcs.mav.command_ack_send(m.command, 0)
            alt += float(np.clip(alt_target - alt, -5.0 / FPS, 5.0 / FPS)) if armed else 0.0
            if i % 30 == 0:
                gcs.mav.heartbeat_send(2, 12, 128 if armed else 0, 0, 4)
            x, y, w, h = _box(i)
            hdr = wire.FrameHeader.at_pose(
                i,
                int(t * 1e9),
                wire.FrameEncoding.GRAY8,
                wire.CameraIntrinsics(W, H, 40.0, 40.0, W / 2, H / 2),
                gimbal_rpy_deg=(0.0, -45.0, 0.0),
                vehicle_rpy_deg=(0.0, 0.0, 0.0),
                vehicle_ned_m=(float(i) * 0.1 - 20.5, 0.0, -alt),
            )
            pub_gt.put(
                wire.GroundTruth(
                    i, int(t * 1e9), x, y, w, h, wire.Visibility.IN_VIEW, 1.0, i * 0.1, 0.0, 0.0, 3.0
                ).pack()
            )
            pub_fr.put(wire.encode_frame(hdr, np.zeros((H, W), np.uint8)))
            pub_tick.put(wire.LockstepTick(i, int(t * 1e9), 1, 0).pack())
            i += 1
            time.sleep(1.0 / FPS)  # about real time: the stand-in companion keeps up under load
    except KeyboardInterrupt:
        return 0
    finally:
        sess.close()


def companion(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--config")
    p.add_argument("--lockstep", action="store_true")
    a = p.parse_args(argv)
    with open(a.config) as f:
        cfg = yaml.safe_load(f)
    latency_s = float(cfg["tracking"]["latency"].removesuffix("ms")) / 1000.0
    offset = 1.0 if cfg["tracking"]["predictor"] == "good" else 4.0
    crash_after = int(os.environ.get("FAKE_COMPANION_CRASH_AFTER", "0"))
    rejects_left = int(os.environ.get("FAKE_COMPANION_REJECT_TRACKS", "0"))
    endpoint = "tcp/" + cfg["camera"]["url"].removeprefix("zenoh://")
    sess = zenoh.open(wire.zenoh_config(connect=[endpoint]))
    cam = mavutil.mavlink_connection(
        cfg["gcs"]["url"], source_system=1, source_component=100, dialect="common"
    )
    lock = threading.Lock()
    gts: list[wire.GroundTruth] = []
    sub = sess.declare_subscriber(
        wire.keys().ground_truth, lambda s: gts.append(wire.GroundTruth.unpack(s.payload.to_bytes()))
    )
    logf = open(cfg["log"]["path"], "a")  # noqa: SIM115 - open until the process ends
    logf.write(json.dumps({"kind": "header", "schema": "fake"}) + "\n")
    tracking = False
    busy_until = -1.0
    n_written = 0
    last_hb = 0.0
    try:
        while True:
            now = time.monotonic()
            if now - last_hb > 0.2:
                cam.mav.heartbeat_send(30, 8, 0, 0, 4)
                last_hb = now
            while (m := cam.recv_match(blocking=False)) is not None:
                if m.get_type() == "COMMAND_LONG":
                    if m.command == 2005 and rejects_left > 0:  # TRACK_RECTANGLE: "no frame yet"
                        rejects_left -= 1
                        cam.mav.statustext_send(4, b"track rejected: no video frame yet")
                        cam.mav.command_ack_send(m.command, 1)  # TEMPORARILY_REJECTED
                        continue
                    if m.command == 2005:  # TRACK_RECTANGLE (STOP_TRACKING is acknowledged but ignored)
                        tracking = True
                    cam.mav.command_ack_send(m.command, 0)
            with lock:
                pending = list(gts)
                gts.clear()
            for g in pending:
                t = g.t_capture_ns / 1e9
                if not tracking or t < busy_until:
                    continue
                busy_until = t + latency_s
                rec = {
                    "kind": "frame",
                    "frame_index": g.frame_index,
                    "t_capture_s": t,
                    "t_start_s": t,
                    "t_done_s": t + latency_s,
                    "box_xywh": [g.x_px, g.y_px + offset, g.w_px, g.h_px],
                    "score": 0.9,
                }
                logf.write(json.dumps(rec) + "\n")
                logf.flush()
                n_written += 1
                if crash_after and n_written >= crash_after:
                    os._exit(3)
            time.sleep(0.002)
    except KeyboardInterrupt:
        return 0
    finally:
        sub.undeclare()
        sess.close()


if __name__ == "__main__":
    role = sys.argv[1]  # the real programs' sub-command names
    sys.exit(sim(sys.argv[2:]) if role == "serve" else companion(sys.argv[2:]))
