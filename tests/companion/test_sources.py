"""Frame sources chosen by URL: zenoh stream (real sessions on loopback), video file, replay."""

from __future__ import annotations

import numpy as np
import pytest

from companion.sources import SourceError, open_source
from companion.sources.zenoh_stream import parse_zenoh_url
from companion.wire import encode_frame
from pvtpp.clock import MonotonicClock, VirtualClock
from tests.companion.doubles import frame_header, zenoh_camera


def test_zenoh_url_parsing():
    u = parse_zenoh_url("zenoh:")
    assert (u.endpoint, u.key, u.listen) == ("tcp/127.0.0.1:7447", "pvtpp/camera/frame", False)
    u = parse_zenoh_url("zenoh://127.0.0.1:17601/uav2/camera/frame?listen=1")
    assert (u.endpoint, u.key, u.listen) == ("tcp/127.0.0.1:17601", "uav2/camera/frame", True)
    with pytest.raises(SourceError, match="HOST:PORT"):
        parse_zenoh_url("zenoh://nohostport")


def test_zenoh_source_decodes_frames_and_counts_bad_ones():
    with zenoh_camera(17611, VirtualClock(5_000_000_000), stamp="sender") as (src, pub):
        img = np.full((48, 64, 3), 7, np.uint8)
        pub.put(encode_frame(frame_header(0), img))
        pub.put(b"garbage that is not a frame")
        pub.put(encode_frame(frame_header(1, 32, 24), np.zeros((24, 32, 3), np.uint8)))  # wrong size
        pub.put(encode_frame(frame_header(2), img))
        assert src.wait_arrived(4, 5.0)
        frames = src.poll()
        assert [f.frame_index for f in frames] == [0, 2]
        assert frames[1].t_capture_s == pytest.approx(2 * 0.033333333)
        assert frames[0].header.gimbal_pitch_deg == -30.0
        assert frames[0].intrinsics.fx_px == 50.0
        assert int(frames[0].image[0, 0, 0]) == 7
        assert src.stats.skipped == {"undecodable": 1, "wrong_shape": 1}
        assert src.stats.received == 4 and src.stats.delivered == 2


def test_zenoh_synced_stamps_keep_sender_intervals_on_our_clock():
    clock = VirtualClock(9_000_000_000)
    with zenoh_camera(17613, clock) as (src, pub):  # default: synced
        img = np.zeros((48, 64, 3), np.uint8)
        pub.put(encode_frame(frame_header(10), img))  # captured at 0.333 s sender time, arrives at 9.0
        assert src.wait_arrived(1, 5.0)
        clock.set_s(9.2)
        pub.put(encode_frame(frame_header(11), img))  # arrives late (jitter): keeps the sender's interval
        pub.put(encode_frame(frame_header(12), img))
        assert src.wait_arrived(3, 5.0)
        f = src.poll()
        assert [x.frame_index for x in f] == [10, 11, 12]
        assert f[0].t_capture_s == pytest.approx(9.0)
        assert f[1].t_capture_s - f[0].t_capture_s == pytest.approx(1 / 30, abs=1e-6)
        assert f[2].t_capture_s - f[0].t_capture_s == pytest.approx(2 / 30, abs=1e-6)


def test_zenoh_arrival_stamps_use_our_clock():
    with zenoh_camera(17612, VirtualClock(7_000_000_000), stamp="arrival") as (src, pub):
        pub.put(encode_frame(frame_header(3), np.zeros((48, 64, 3), np.uint8)))
        assert src.wait_arrived(1, 5.0)
        (f,) = src.poll()
        assert f.t_capture_s == 7.0


def test_video_file_paced_by_the_clock(video):
    clock = VirtualClock()
    src = open_source(f"file:{video}", clock)
    first = src.poll()
    assert [f.frame_index for f in first] == [0]
    clock.set_s(0.35)
    got = src.poll()
    assert [f.frame_index for f in got] == [1, 2, 3]
    assert [f.t_capture_s for f in got] == pytest.approx([0.1, 0.2, 0.3])
    assert got[0].image.shape == (48, 64, 3)
    clock.set_s(5.0)
    assert len(src.poll()) == 8 and src.exhausted()
    src.close()


def test_replay_uses_logged_frames_and_times(replay_url):
    clock = VirtualClock(10_000_000_000)
    src = open_source(replay_url, clock)
    a = src.poll()
    assert [(f.frame_index, f.t_capture_s) for f in a] == [(2, 10.0)]
    clock.set_s(11.0)
    b = src.poll()
    assert [f.frame_index for f in b] == [5, 9] and b[1].t_capture_s == pytest.approx(10.7)
    # frame 9 of the clip has its left 40 columns bright
    assert b[1].image[10, 38, 0] > 150 and b[1].image[10, 45, 0] < 50
    assert src.exhausted()
    src.close()


def test_bad_urls_are_named():
    clock = MonotonicClock()
    with pytest.raises(SourceError, match="not understood"):
        open_source("carrier-pigeon://x", clock)
    with pytest.raises(SourceError, match="does not exist"):
        open_source("file:/nonexistent/clip.mp4", clock)
    with pytest.raises(SourceError, match="video="):
        open_source("replay:/tmp/x.jsonl", clock)


def test_synced_stamps_follow_a_drifting_sender():
    from companion.sources.zenoh_stream import CaptureSync

    sync = CaptureSync(window=5)
    # the sender's clock runs at half speed: capture i/30 arrives at 2 i/30 on ours
    stamps = [sync.stamp(2 * i / 30, i / 30) for i in range(20)]
    lag = [t - 2 * i / 30 for i, t in enumerate(stamps)]
    assert all(v <= 1e-9 for v in lag)  # never after arrival
    assert lag[-1] > -0.2  # followed within the window (a global min would lag by 0.63 s)
    assert stamps[1] - stamps[0] == pytest.approx(1 / 30)  # sender intervals kept inside the window


def test_a_live_capture_whose_read_fails_reports_it_and_reopens(video):
    """A capture read by the grab thread (here a clip, whose end is a failed read): the failure is
    reported, not an exhaustion; reopening restarts the grab and frame indices go on."""
    from companion.sources.capture import LiveCaptureSource

    src = LiveCaptureSource(str(video), VirtualClock())
    try:
        assert src.reopenable and src.live
        src._thread.join(timeout=10)  # the grab thread ends at the failed read
        assert src.failure == "read failed" and not src.exhausted()
        first = src.poll()
        assert [f.frame_index for f in first] == list(range(12))
        # the failure is cleared before the new grab thread starts (read at that moment: the new
        # thread may read the whole clip and fail again before reopen() even returns)
        failure_at_restart = []
        start_grab = src._start_grab

        def start_and_record():
            failure_at_restart.append(src.failure)
            return start_grab()

        src._start_grab = start_and_record
        src.reopen()
        assert failure_at_restart == [None]
        src._thread.join(timeout=10)
        again = src.poll()
        assert [f.frame_index for f in again] == list(range(12, 24)) and src.failure == "read failed"
    finally:
        src.close()


def test_a_source_that_cannot_be_reopened_says_so(video):
    src = open_source(f"file:{video}", VirtualClock())
    try:
        assert not src.reopenable and src.failure is None
        with pytest.raises(SourceError, match="cannot be reopened"):
            src.reopen()
    finally:
        src.close()
