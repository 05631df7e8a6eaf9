"""Wire formats between processes: defined once, imported by both sides (companion and flight_sim).

Zenoh carries camera frames (a small binary header + pixels), simulation ground truth (its own key,
read only by loggers and metrics, never by the tracker) and the lockstep clock topics. Every
message starts with a 4-byte magic and a version byte, is little-endian and fixed-layout, and
decoding names what was wrong with a bad payload (:class:`WireError`).

Times on the wire are integer nanoseconds of the sender's clock (virtual time in lockstep runs).
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "DEFAULT_NAMESPACE",
    "DEFAULT_ZENOH_ENDPOINT",
    "LOCKSTEP_ENDS_HERE",
    "LOCKSTEP_READY_TICK",
    "CameraIntrinsics",
    "FrameEncoding",
    "FrameHeader",
    "GroundTruth",
    "LockstepDone",
    "LockstepTick",
    "Visibility",
    "WireError",
    "decode_frame",
    "encode_frame",
    "keys",
    "zenoh_config",
]

WIRE_VERSION = 1
DEFAULT_NAMESPACE = "pvtpp"
DEFAULT_ZENOH_ENDPOINT = "tcp/127.0.0.1:7447"


class WireError(ValueError):
    """A payload that does not decode; the message says which message type and what was wrong."""


@dataclass(frozen=True)
class Keys:
    """Zenoh key expressions for one namespace (one simulated vehicle / one camera)."""

    namespace: str = DEFAULT_NAMESPACE

    @property
    def frames(self) -> str:
        return f"{self.namespace}/camera/frame"

    @property
    def ground_truth(self) -> str:
        return f"{self.namespace}/sim/ground_truth"

    @property
    def tick(self) -> str:
        return f"{self.namespace}/lockstep/tick"

    def done(self, participant: str) -> str:
        return f"{self.namespace}/lockstep/done/{participant}"

    @property
    def done_any(self) -> str:
        return f"{self.namespace}/lockstep/done/*"


def keys(namespace: str = DEFAULT_NAMESPACE) -> Keys:
    return Keys(namespace)


#: how a connecting side retries an endpoint that does not answer yet (zenoh's ``connect/retry``)
_CONNECT_RETRY = {"period_init_ms": 50, "period_max_ms": 200, "period_increase_factor": 1.5}


def zenoh_config(
    listen: list[str] | None = None, connect: list[str] | None = None, *, wait_for_peers: bool = True
) -> Any:
    """A zenoh peer config bound to explicit endpoints with multicast and gossip scouting off.

    By default nothing listens on a public interface: pass ``listen=["tcp/127.0.0.1:7447"]`` on one
    side and ``connect=[...]`` on the other. For hardware-in-the-loop, listen on the chosen
    interface's address instead.

    ``wait_for_peers=False``: ``zenoh.open`` returns at once instead of waiting zenoh's scouting
    delay (500 ms) for a connect endpoint that is not listening yet, for a side that opens before
    its peer and waits for what it needs itself (a subscriber, or a lockstep participant, which
    waits for its match): with the peer up, a message put right after the open may reach no
    subscriber yet (the peer's declarations are still on their way).
    """
    import zenoh  # lazy: zenoh is only needed by processes that talk over it

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    if connect:
        # retry an endpoint that is not listening yet every 50-200 ms (zenoh's default backs off to
        # 1-4 s: a side started before its peer connected up to 4 s after the peer was up)
        cfg.insert_json5("connect/retry", json.dumps(_CONNECT_RETRY))
    if not wait_for_peers:
        cfg.insert_json5("scouting/delay", "0")
    return cfg


class _Packed:
    """Mixin for fixed-layout messages: ``_MAGIC`` + version byte + ``struct`` body of the fields."""

    _MAGIC: ClassVar[bytes]
    _BODY: ClassVar[struct.Struct]
    #: fields read back as an enum: field name -> (the enum, what a bad value is called)
    _ENUMS: ClassVar[dict[str, tuple[type[IntEnum], str]]] = {}

    def pack(self) -> bytes:
        values = [getattr(self, f.name) for f in fields(self)]  # type: ignore[arg-type]
        values = [int(v) if isinstance(v, IntEnum) else v for v in values]
        return self._MAGIC + bytes([WIRE_VERSION]) + self._BODY.pack(*values)

    @classmethod
    def _unpack_body(cls, payload: bytes | bytearray | memoryview) -> tuple[Any, ...]:
        data = bytes(payload)
        name = cls.__name__
        if len(data) < 5 or data[:4] != cls._MAGIC:
            raise WireError(f"{name}: bad magic {data[:4]!r} (expected {cls._MAGIC!r}); not a {name} payload")
        if data[4] != WIRE_VERSION:
            raise WireError(
                f"{name}: wire version {data[4]} is not supported (this side speaks {WIRE_VERSION})"
            )
        body = data[5:]
        if len(body) < cls._BODY.size:
            raise WireError(f"{name}: truncated payload ({len(body)} of {cls._BODY.size} body bytes)")
        return cls._BODY.unpack_from(body)

    @classmethod
    def unpack(cls, payload: bytes | bytearray | memoryview):
        values = list(cls._unpack_body(payload))
        for i, f in enumerate(fields(cls)):  # type: ignore[arg-type]
            if f.name in cls._ENUMS:
                enum, what = cls._ENUMS[f.name]
                try:
                    values[i] = enum(values[i])
                except ValueError:
                    raise WireError(f"{cls.__name__}: unknown {what} {values[i]}") from None
        return cls(*values)  # type: ignore[call-arg]


class FrameEncoding(IntEnum):
    BGR8 = 0  # raw H x W x 3 uint8, OpenCV's channel order
    JPEG = 1  # JPEG bytes (decoded with cv2)
    GRAY8 = 2  # raw H x W uint8


@dataclass(frozen=True)
class _Pinhole:
    """The pinhole intrinsics' fields (pixels), declared once for :class:`CameraIntrinsics` and
    :class:`FrameHeader`."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float


@dataclass(frozen=True)
class CameraIntrinsics(_Pinhole):
    """Pinhole intrinsics in pixels."""

    @classmethod
    def from_hfov(cls, width_px: int, height_px: int, hfov_deg: float) -> CameraIntrinsics:
        fx = (width_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width_px, height_px, fx, fx, width_px / 2.0, height_px / 2.0)


@dataclass(frozen=True)
class _FrameStamp:
    """Which frame, when, and how its pixels are encoded: the first fields of :class:`FrameHeader`."""

    frame_index: int
    t_capture_ns: int
    encoding: FrameEncoding


@dataclass(frozen=True)
class FrameHeader(_Packed, _Pinhole, _FrameStamp):
    """Everything a consumer needs to know about one camera frame, except the pixels.

    Angles are degrees. Gimbal angles are relative to the vehicle body (pitch negative = down);
    vehicle attitude and position are in the local NED frame at the time of exposure.

    Fields, in wire order (a dataclass lists its bases' fields last base first): the stamp
    (``frame_index``, ``t_capture_ns``, ``encoding``), the intrinsics (``width_px`` ... ``cy_px``),
    then the pose and ``payload_len`` below.
    """

    gimbal_roll_deg: float
    gimbal_pitch_deg: float
    gimbal_yaw_deg: float
    vehicle_roll_deg: float
    vehicle_pitch_deg: float
    vehicle_yaw_deg: float
    vehicle_north_m: float
    vehicle_east_m: float
    vehicle_down_m: float
    payload_len: int

    _MAGIC: ClassVar[bytes] = b"PVTF"
    _BODY: ClassVar[struct.Struct] = struct.Struct("<qqBII" + "d" * 13 + "I")
    _ENUMS: ClassVar[dict[str, tuple[type[IntEnum], str]]] = {"encoding": (FrameEncoding, "frame encoding")}

    @classmethod
    def at_pose(
        cls,
        frame_index: int,
        t_capture_ns: int,
        encoding: FrameEncoding,
        intrinsics: _Pinhole,
        gimbal_rpy_deg: tuple[float, float, float],
        vehicle_rpy_deg: tuple[float, float, float],
        vehicle_ned_m: tuple[float, float, float],
    ) -> FrameHeader:
        """The header of a frame taken with ``intrinsics`` at a pose: the gimbal's roll, pitch and
        yaw relative to the body, the vehicle's attitude and its local NED position (the one way
        the simulator and the companion build one; ``payload_len`` 0, :func:`encode_frame` sets it)."""
        sizes = (int(intrinsics.width_px), int(intrinsics.height_px))
        focal = (
            float(intrinsics.fx_px),
            float(intrinsics.fy_px),
            float(intrinsics.cx_px),
            float(intrinsics.cy_px),
        )
        pose = (*gimbal_rpy_deg, *vehicle_rpy_deg, *vehicle_ned_m)
        if len(pose) != 9:
            raise WireError(f"frame {frame_index}: a pose is 3 gimbal angles, 3 vehicle angles, 3 NED metres")
        return cls(frame_index, t_capture_ns, encoding, *sizes, *focal, *pose, 0)

    @property
    def t_capture_s(self) -> float:
        return self.t_capture_ns / 1e9

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(*(getattr(self, f.name) for f in fields(_Pinhole)))

    @classmethod
    def packed_size(cls) -> int:
        return 5 + cls._BODY.size


def _raw_shape(header: FrameHeader) -> tuple[int, ...]:
    """The array shape of a raw (not JPEG) frame: H x W x 3 for BGR8, H x W for GRAY8."""
    if header.encoding == FrameEncoding.BGR8:
        return (header.height_px, header.width_px, 3)
    return (header.height_px, header.width_px)


def encode_frame(header: FrameHeader, image: np.ndarray | bytes) -> bytes:
    """Header + pixels. ``header.payload_len`` is recomputed from the image."""
    if header.encoding == FrameEncoding.JPEG:
        data = bytes(image) if not isinstance(image, np.ndarray) else image.tobytes()
    else:
        arr = np.ascontiguousarray(image)
        want = _raw_shape(header)
        if arr.dtype != np.uint8 or arr.shape != want:
            raise WireError(f"encode_frame: image is {arr.dtype} {arr.shape}, header says uint8 {want}")
        data = arr.tobytes()
    hdr = FrameHeader(
        **{**{f.name: getattr(header, f.name) for f in fields(header)}, "payload_len": len(data)}
    )
    return hdr.pack() + data


def decode_frame(payload: bytes | bytearray | memoryview) -> tuple[FrameHeader, np.ndarray]:
    """Split a frame payload into its header and an image array (BGR8 for JPEG too)."""
    data = bytes(payload)
    header = FrameHeader.unpack(data)
    start = FrameHeader.packed_size()
    pixels = data[start:]
    if len(pixels) != header.payload_len:
        raise WireError(
            f"frame {header.frame_index}: payload is {len(pixels)} bytes, header says {header.payload_len}"
        )
    if header.encoding == FrameEncoding.JPEG:
        import cv2

        img = cv2.imdecode(np.frombuffer(pixels, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise WireError(f"frame {header.frame_index}: JPEG payload does not decode")
        return header, img
    shape = _raw_shape(header)
    if int(np.prod(shape)) != len(pixels):
        raise WireError(
            f"frame {header.frame_index}: {len(pixels)} pixel bytes do not fill {header.encoding.name} {shape}"
        )
    return header, np.frombuffer(pixels, np.uint8).reshape(shape)


class Visibility(IntEnum):
    IN_VIEW = 0
    PARTIAL = 1  # partly occluded or partly outside the image
    OUT_OF_VIEW = 2  # not visible at all (box is NaN)


@dataclass(frozen=True)
class GroundTruth(_Packed):
    """The target's ground truth for one frame (simulation only; never given to the tracker)."""

    frame_index: int
    t_capture_ns: int
    x_px: float
    y_px: float
    w_px: float
    h_px: float
    visibility: Visibility
    visible_fraction: float
    target_north_m: float
    target_east_m: float
    target_down_m: float
    target_speed_m_s: float

    _MAGIC: ClassVar[bytes] = b"PVTG"
    _BODY: ClassVar[struct.Struct] = struct.Struct("<qqddddBddddd")
    _ENUMS: ClassVar[dict[str, tuple[type[IntEnum], str]]] = {"visibility": (Visibility, "visibility")}


#: the ``tick_index`` of a participant's ready (a :class:`LockstepDone` before tick 0)
LOCKSTEP_READY_TICK = -1
#: the ``n_mavlink`` of a participant's last done: "the run ends at this tick" (nothing sent at it)
LOCKSTEP_ENDS_HERE = 0xFFFFFFFF


@dataclass(frozen=True)
class LockstepTick(_Packed):
    """The sim's virtual clock reached ``t_ns``; participants handle tick ``tick_index`` and answer.

    Before handling the tick a participant waits until it holds the ``frames_in_tick`` camera
    frames published for ``(t_prev, t]`` and the ``n_mavlink`` MAVLink messages the sim sent on the
    participant's MAVLink link since the previous tick, so its inputs never depend on wall time.
    """

    tick_index: int
    t_ns: int
    frames_in_tick: int  # camera frames published for (t_prev, t]
    n_mavlink: int  # MAVLink messages sent to the participant's link for (t_prev, t]

    _MAGIC: ClassVar[bytes] = b"PVTT"
    _BODY: ClassVar[struct.Struct] = struct.Struct("<qqII")


@dataclass(frozen=True)
class LockstepDone(_Packed):
    """A participant finished tick ``tick_index`` after sending ``n_mavlink`` MAVLink messages at it.

    ``tick_index`` :data:`LOCKSTEP_READY_TICK` (the tick before tick 0) says "ready": every zenoh
    subscription the participant needs from tick 0 on is declared (on the session it answers on).
    ``n_mavlink`` :data:`LOCKSTEP_ENDS_HERE` says "the run ends at this tick" (:attr:`ends_here`):
    the participant sent nothing at it and stops; the simulator publishes no later tick and closes
    once every other participant answered this one.
    """

    tick_index: int
    n_mavlink: int
    participant_id: int

    @property
    def ends_here(self) -> bool:
        return self.n_mavlink == LOCKSTEP_ENDS_HERE

    _MAGIC: ClassVar[bytes] = b"PVTD"
    _BODY: ClassVar[struct.Struct] = struct.Struct("<qIi")
