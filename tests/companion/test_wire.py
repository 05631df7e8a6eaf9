import dataclasses
import math

import numpy as np
import pytest

from companion.wire import (
    LOCKSTEP_ENDS_HERE,
    LOCKSTEP_READY_TICK,
    CameraIntrinsics,
    FrameEncoding,
    FrameHeader,
    GroundTruth,
    LockstepDone,
    LockstepTick,
    Visibility,
    WireError,
    decode_frame,
    encode_frame,
    keys,
)


def _header(**kw):
    intr = CameraIntrinsics.from_hfov(64, 48, 80.0)
    base = dict(
        frame_index=5,
        t_capture_ns=166_666_666,
        encoding=FrameEncoding.BGR8,
        width_px=64,
        height_px=48,
        fx_px=intr.fx_px,
        fy_px=intr.fy_px,
        cx_px=32.0,
        cy_px=24.0,
        gimbal_roll_deg=0.0,
        gimbal_pitch_deg=-30.0,
        gimbal_yaw_deg=5.0,
        vehicle_roll_deg=1.0,
        vehicle_pitch_deg=-2.0,
        vehicle_yaw_deg=90.0,
        vehicle_north_m=1.5,
        vehicle_east_m=-2.5,
        vehicle_down_m=-25.0,
        payload_len=0,
    )
    base.update(kw)
    return FrameHeader(**base)


def test_frame_round_trip():
    img = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    hdr, out = decode_frame(encode_frame(_header(), img))
    assert np.array_equal(out, img)
    assert hdr.frame_index == 5 and hdr.t_capture_s == pytest.approx(1 / 6)
    assert hdr.payload_len == img.nbytes and hdr.gimbal_pitch_deg == -30.0
    assert hdr.intrinsics.fx_px == pytest.approx(32 / math.tan(math.radians(40)))


def test_bad_frames_are_named():
    img = np.zeros((48, 64, 3), np.uint8)
    good = encode_frame(_header(), img)
    with pytest.raises(WireError, match="magic"):
        decode_frame(b"XXXX" + good[4:])
    with pytest.raises(WireError, match="truncated"):
        decode_frame(good[:20])
    with pytest.raises(WireError, match="frame 5: payload is"):
        decode_frame(good[:-1])
    with pytest.raises(WireError, match="header says"):
        encode_frame(_header(), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(WireError, match="version"):
        decode_frame(good[:4] + bytes([99]) + good[5:])


def test_small_messages_round_trip():
    gt = GroundTruth(3, 100, 1.0, 2.0, 3.0, 4.0, Visibility.PARTIAL, 0.5, 10.0, 20.0, 0.0, 8.0)
    assert GroundTruth.unpack(gt.pack()) == gt
    tick = LockstepTick(42, 840_000_000, 1, 7)
    assert LockstepTick.unpack(tick.pack()) == tick
    done = LockstepDone(42, 3, 1)
    assert LockstepDone.unpack(done.pack()) == done
    with pytest.raises(WireError, match="LockstepDone: bad magic"):
        LockstepDone.unpack(tick.pack())
    assert keys("uav1").done("companion") == "uav1/lockstep/done/companion"


# ----- golden bytes: the layout on the wire, pinned byte for byte ------------------------------------
# A sim and a companion of different versions talk through these bytes; a change to a field's order,
# type, magic, version or enum value must fail here, not in a flight. Each vector is written out
# field by field, one hex group per field (little-endian; q int64, I uint32, i int32, B uint8,
# d float64).

GOLDEN_FRAME_HEADER = FrameHeader(
    7, 1_000_000_000, FrameEncoding.GRAY8, 2, 2, 100.0, 100.0, 1.0, 1.0,
    0.5, -30.0, 5.0, 1.0, -2.0, 90.0, 1.5, -2.5, -25.0, 4,
)  # fmt: skip
# magic "PVTF", version 1, frame_index 7 (q), t_capture_ns 1e9 (q), encoding GRAY8 = 2 (B),
# width_px 2, height_px 2 (I I), fx_px 100, fy_px 100, cx_px 1, cy_px 1 (d x 4), gimbal roll 0.5,
# pitch -30, yaw 5 (d x 3), vehicle roll 1, pitch -2, yaw 90 (d x 3), north 1.5, east -2.5,
# down -25 (d x 3), payload_len 4 (I)
GOLDEN_FRAME_HEADER_BYTES = bytes.fromhex(
    "50565446 01 0700000000000000 00ca9a3b00000000 02 02000000 02000000"
    " 0000000000005940 0000000000005940 000000000000f03f 000000000000f03f"
    " 000000000000e03f 0000000000003ec0 0000000000001440"
    " 000000000000f03f 00000000000000c0 0000000000805640"
    " 000000000000f83f 00000000000004c0 00000000000039c0 04000000"
)

GOLDEN_GROUND_TRUTH = GroundTruth(3, 100, 1.0, 2.0, 3.0, 4.0, Visibility.PARTIAL, 0.5, 10.0, 20.0, -0.25, 8.0)
# magic "PVTG", version 1, frame_index 3 (q), t_capture_ns 100 (q), x 1, y 2, w 3, h 4 (d x 4),
# visibility PARTIAL = 1 (B), visible_fraction 0.5, target north 10, east 20, down -0.25, speed 8 (d x 5)
GOLDEN_GROUND_TRUTH_BYTES = bytes.fromhex(
    "50565447 01 0300000000000000 6400000000000000"
    " 000000000000f03f 0000000000000040 0000000000000840 0000000000001040 01"
    " 000000000000e03f 0000000000002440 0000000000003440 000000000000d0bf 0000000000002040"
)

GOLDEN_TICK = LockstepTick(42, 840_000_000, 1, 7)
# magic "PVTT", version 1, tick_index 42 (q), t_ns 0.84e9 (q), frames_in_tick 1 (I), n_mavlink 7 (I)
GOLDEN_TICK_BYTES = bytes.fromhex("50565454 01 2a00000000000000 0062113200000000 01000000 07000000")

GOLDEN_DONE = LockstepDone(42, 3, 1)
# magic "PVTD", version 1, tick_index 42 (q), n_mavlink 3 (I), participant_id 1 (i)
GOLDEN_DONE_BYTES = bytes.fromhex("50565444 01 2a00000000000000 03000000 01000000")

GOLDEN_LAST_DONE = LockstepDone(900, LOCKSTEP_ENDS_HERE, 2)
# the ground station's last: tick_index 900 (q), n_mavlink 0xFFFFFFFF "the run ends here" (I), id 2 (i)
GOLDEN_LAST_DONE_BYTES = bytes.fromhex("50565444 01 8403000000000000 ffffffff 02000000")

GOLDEN = [
    (FrameHeader, GOLDEN_FRAME_HEADER, GOLDEN_FRAME_HEADER_BYTES),
    (GroundTruth, GOLDEN_GROUND_TRUTH, GOLDEN_GROUND_TRUTH_BYTES),
    (LockstepTick, GOLDEN_TICK, GOLDEN_TICK_BYTES),
    (LockstepDone, GOLDEN_DONE, GOLDEN_DONE_BYTES),
    (LockstepDone, GOLDEN_LAST_DONE, GOLDEN_LAST_DONE_BYTES),
]


def test_only_the_last_done_ends_the_run():
    assert GOLDEN_LAST_DONE.ends_here and not GOLDEN_DONE.ends_here
    assert not LockstepDone(LOCKSTEP_READY_TICK, 0, 1).ends_here


@pytest.mark.parametrize("cls,msg,golden", GOLDEN, ids=[c.__name__ for c, _, _ in GOLDEN])
def test_golden_bytes_both_ways(cls, msg, golden):
    assert msg.pack() == golden  # this side writes the pinned bytes
    got = cls.unpack(golden)  # ... and reads them back to the same message, enums typed
    assert got == msg
    assert [type(v) for v in vars(got).values()] == [type(v) for v in vars(msg).values()]


def test_a_header_at_a_pose_is_the_golden_header():
    """The simulator and the companion build a header with ``FrameHeader.at_pose``: the stamp, the
    intrinsics (sizes as integers, the rest as floats) and the pose, in wire order."""
    intr = CameraIntrinsics(2, 2, 100, 100, 1, 1)
    hdr = FrameHeader.at_pose(
        7, 1_000_000_000, FrameEncoding.GRAY8, intr, (0.5, -30.0, 5.0), (1.0, -2.0, 90.0), (1.5, -2.5, -25.0)
    )
    assert hdr == dataclasses.replace(GOLDEN_FRAME_HEADER, payload_len=0)
    assert type(hdr.fx_px) is float and type(hdr.width_px) is int
    assert encode_frame(hdr, np.zeros((2, 2), np.uint8))[:-4] == GOLDEN_FRAME_HEADER_BYTES  # payload_len 4
    with pytest.raises(WireError, match="frame 7: a pose is 3 gimbal angles"):
        FrameHeader.at_pose(7, 0, FrameEncoding.GRAY8, intr, (0.0, 0.0), (1.0, -2.0, 90.0), (0.0, 0.0, 0.0))


def test_golden_sizes_and_enum_values():
    assert [len(g) for _, _, g in GOLDEN] == [138, 94, 29, 21, 21]
    assert FrameHeader.packed_size() == len(GOLDEN_FRAME_HEADER_BYTES)
    assert {e.name: int(e) for e in FrameEncoding} == {"BGR8": 0, "JPEG": 1, "GRAY8": 2}
    assert {e.name: int(e) for e in Visibility} == {"IN_VIEW": 0, "PARTIAL": 1, "OUT_OF_VIEW": 2}


def test_golden_frame_payload():
    """A whole frame on the wire: the header (payload_len recomputed) followed by the raw pixels."""
    pixels = np.array([[1, 2], [3, 4]], np.uint8)
    wire = encode_frame(dataclasses.replace(GOLDEN_FRAME_HEADER, payload_len=0), pixels)
    assert wire == GOLDEN_FRAME_HEADER_BYTES + bytes.fromhex("01020304")
    hdr, img = decode_frame(GOLDEN_FRAME_HEADER_BYTES + bytes.fromhex("01020304"))
    assert hdr == GOLDEN_FRAME_HEADER and img.tolist() == [[1, 2], [3, 4]]
    # BGR8: rows of B, G, R bytes in OpenCV's order
    bgr = np.array([[[10, 20, 30], [40, 50, 60]], [[70, 80, 90], [100, 110, 120]]], np.uint8)
    wire = encode_frame(dataclasses.replace(GOLDEN_FRAME_HEADER, encoding=FrameEncoding.BGR8), bgr)
    assert wire[4 + 1 + 16] == 0 and wire[-4 - 12 : -12] == bytes.fromhex("0c000000")  # BGR8, 12 bytes
    assert wire[-12:] == bytes(range(10, 130, 10))


def test_golden_key_expressions():
    k = keys("uav1")
    assert (k.frames, k.ground_truth, k.tick, k.done("companion"), k.done_any) == (
        "uav1/camera/frame",
        "uav1/sim/ground_truth",
        "uav1/lockstep/tick",
        "uav1/lockstep/done/companion",
        "uav1/lockstep/done/*",
    )
    assert keys().frames == "pvtpp/camera/frame"


def test_unknown_enum_values_are_named():
    bad_encoding = GOLDEN_FRAME_HEADER_BYTES[:21] + bytes([9]) + GOLDEN_FRAME_HEADER_BYTES[22:]
    with pytest.raises(WireError, match="FrameHeader: unknown frame encoding 9"):
        FrameHeader.unpack(bad_encoding)
    bad_visibility = GOLDEN_GROUND_TRUTH_BYTES[:53] + bytes([7]) + GOLDEN_GROUND_TRUTH_BYTES[54:]
    with pytest.raises(WireError, match="GroundTruth: unknown visibility 7"):
        GroundTruth.unpack(bad_visibility)


def test_a_connecting_side_retries_quickly():
    """A side started before its peer listens retries every 50-200 ms (zenoh's default backs off to
    seconds, which held every mission's start-up for 1-4 s)."""
    import json

    from companion.wire import zenoh_config

    retry = json.loads(zenoh_config(connect=["tcp/127.0.0.1:7447"]).get_json("connect/retry"))
    assert retry["period_init_ms"] <= 50 and retry["period_max_ms"] <= 200
    assert json.loads(zenoh_config(listen=["tcp/127.0.0.1:7447"]).get_json("connect/retry")) is None


def test_a_side_that_opens_before_its_peer_need_not_wait_for_it():
    """``wait_for_peers=False`` (the mission's ground station, opened before the simulator is up):
    no scouting delay (zenoh.open returns at once instead of after 500 ms, docs/flight_sim.md), and
    the subscription it declares still reaches the peer that comes up later."""
    import threading
    import time

    import zenoh

    from companion.wire import zenoh_config

    endpoint = "tcp/127.0.0.1:17493"
    assert _scouting_delay(zenoh_config(connect=[endpoint], wait_for_peers=False)) == 0
    assert _scouting_delay(zenoh_config(connect=[endpoint])) is None  # zenoh's own (500 ms)
    early = zenoh.open(zenoh_config(connect=[endpoint], wait_for_peers=False))
    try:
        got = threading.Event()
        sub = early.declare_subscriber("pvtpp-test/early", lambda s: got.set())
        peer = zenoh.open(zenoh_config(listen=[endpoint]))
        try:
            pub = peer.declare_publisher("pvtpp-test/early")
            deadline = time.monotonic() + 5.0
            while not got.is_set() and time.monotonic() < deadline:
                pub.put(b"x")
                got.wait(0.05)
            assert got.is_set(), "the early side's subscription never reached the peer"
        finally:
            peer.close()
        sub.undeclare()
    finally:
        early.close()


def _scouting_delay(cfg):
    import json

    return json.loads(cfg.get_json("scouting/delay"))
