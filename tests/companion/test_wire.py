import math

import numpy as np
import pytest

from companion.wire import (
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
