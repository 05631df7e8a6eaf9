"""What ``flight-sim serve`` runs: :class:`ServeConfig` (YAML / ``--set`` / command line) and the scenario it loads."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from companion.mavlink_endpoint import parse_serial
from companion.mavlink_signing import load_signing_key

__all__ = ["DEFAULT_MAVLINK", "DEFAULT_SCENARIO", "ServeConfig", "config_yaml", "load_scenario"]

DEFAULT_MAVLINK = ["udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550"]


@dataclass(frozen=True)
class ServeConfig:
    scenario: str | None = None
    scenario_override: str | None = None  # JSON/YAML mapping deep-merged into the scenario
    seed: int | None = None
    mode: Literal["realtime", "lockstep"] = "realtime"
    mavlink: tuple[str, ...] = tuple(DEFAULT_MAVLINK)
    autopilot: Literal["px4", "ardupilot"] = "px4"
    zenoh_listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    zenoh_connect: tuple[str, ...] = ()
    namespace: str = "pvtpp"
    participants: tuple[str, ...] = ()
    lockstep_timeout_s: float = 60.0
    duration_s: float | None = None
    camera: bool = True
    # render and publish frames also during a landing descent (LAND, RTL's last leg); false: the
    # camera pauses there (a mission's landing, which nothing scores, then runs at the speed of
    # the simulator without its camera) and resumes if the descent is left
    camera_while_landing: bool = True
    frame_encoding: Literal["bgr8", "jpeg"] = "bgr8"
    jpeg_quality: int = 90
    physics_hz: int | None = None
    control_hz: int = 50
    tlog: str | None = None
    # MAVLink 2 signing on every link (64 hex characters: the 32-byte secret): sign all that is
    # sent, accept only correctly signed messages
    signing_key: str | None = None
    # draw each frame's ground pass on a second thread while the main one places the bodies and
    # computes the ground truth (the same bytes; sooner only where a second core is free)
    render_overlap: bool = False
    # draw a magnified ground's detail, clouds and colour modulation at half resolution (about 1 ms
    # less a frame, but other pixels: flights are no longer the reference ones)
    render_half_res_ground: bool = False

    def __post_init__(self) -> None:
        for url in self.mavlink:  # a bad serial baud is said when the config loads
            parse_serial(url, "mavlink")
        if self.signing_key:
            load_signing_key(self.signing_key)  # so is a missing or malformed key file


DEFAULT_SCENARIO = "follow-car-v0"


def config_yaml(cfg: ServeConfig) -> str:
    """``flight-sim serve --print-config``: the resolved config as YAML (loads back with ``--config``)."""
    import yaml

    from pvtpp.config import to_dict

    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


def load_scenario(name: str | None, override_path: str | None = None):
    """The scenario (``DEFAULT_SCENARIO`` when no name is given), with an optional override file merged in.

    Unknown ids raise listing the known ones; a bad override file raises naming the file and key.
    """
    from collections.abc import Mapping
    from pathlib import Path

    from flight_sim.scene.scenarios import get_scenario
    from pvtpp.config import ConfigError, safe_yaml

    scenario = get_scenario(name or DEFAULT_SCENARIO)
    if override_path is None:
        return scenario
    path = Path(override_path)
    try:
        changes = safe_yaml(path.read_text(), str(path))  # JSON is YAML; anchors and aliases refused
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the scenario override: {exc.strerror}") from None
    except ConfigError as exc:
        raise ValueError(f"cannot read the scenario override: {exc}") from None
    if not isinstance(changes, Mapping):
        raise ValueError(f"{path}: a scenario override must be a mapping, got {type(changes).__name__}")
    return scenario.override(changes, source=str(path))
