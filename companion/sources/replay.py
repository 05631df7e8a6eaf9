"""Replay of a recorded flight: the logged frames, on the logged capture schedule.

URL: ``replay:FLIGHT.jsonl?video=VIDEO`` where ``VIDEO`` holds the frames the flight saw (frame
``i`` of the video is frame index ``i``). Frames are released on the clock at the logged capture
times (shifted so the first logged frame is available at the first poll), which re-runs a flight
through a different tracker, predictor or controller with the original timing.
"""

from __future__ import annotations

from pathlib import Path
from urllib.parse import parse_qs

from companion.sources.base import FrameSource, RawFrame, SourceError
from pvtpp.clock import Clock
from pvtpp.records.flightlog import read_flight_log
from pvtpp.records.raw import RawFormatError


def parse_replay_url(url: str) -> tuple[Path, Path]:
    if not url.startswith("replay:"):
        raise SourceError(f"not a replay URL: {url!r}")
    body = url[len("replay:") :]
    path, _, query = body.partition("?")
    video = parse_qs(query).get("video", [None])[0]
    if not path:
        raise SourceError(f"replay URL {url!r}: no flight log path")
    if not video:
        raise SourceError(f"replay URL {url!r}: needs ?video=FILE with the flight's frames")
    return Path(path), Path(video)


class ReplaySource(FrameSource):
    live = False

    def __init__(self, url: str, clock: Clock, *, expected_hw=None) -> None:
        super().__init__(expected_hw)
        import cv2

        log_path, video = parse_replay_url(url)
        try:
            flight = read_flight_log(log_path)
        except RawFormatError as exc:
            raise SourceError(f"replay: {exc}") from exc
        if not flight.records:
            raise SourceError(f"replay: {log_path} has no frame records")
        if not video.is_file():
            raise SourceError(f"replay: video {video} does not exist")
        self._schedule = sorted({(r.frame_index, r.t_capture_s) for r in flight.records})
        self._cap = cv2.VideoCapture(str(video))
        if not self._cap.isOpened():
            raise SourceError(f"replay: OpenCV cannot open {video}")
        self.clock = clock
        self._pos = 0  # next video frame index to read
        self._next = 0  # next schedule entry
        self._t0: float | None = None
        self._t_first = self._schedule[0][1]

    def _poll_raw(self) -> list[RawFrame]:
        now = self.clock.now_s()
        if self._t0 is None:
            self._t0 = now
        out = []
        while self._next < len(self._schedule):
            index, t_cap = self._schedule[self._next]
            t = self._t0 + (t_cap - self._t_first)
            if t > now + 1e-9:
                break
            img = None
            while self._pos <= index:
                ok, frame = self._cap.read()
                if not ok:
                    raise SourceError(f"replay: video ends before logged frame {index}")
                if self._pos == index:
                    img = frame
                self._pos += 1
            out.append(RawFrame(index, t, img))
            self._next += 1
        return out

    def exhausted(self) -> bool:
        return self._next >= len(self._schedule)

    def close(self) -> None:
        self._cap.release()
