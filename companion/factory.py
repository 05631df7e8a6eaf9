"""A companion built from its configuration: the tracker and predictor by registry id, the
camera, the vehicle link and the GCS camera component by URL, the flight log by path.

:func:`build_companion` resolves everything that can fail without touching the outside first
(the tracker, the predictor, the latency model), then opens the parts; if opening one fails, the
parts already open are closed.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from companion.camera_component import CameraComponent
from companion.config import CompanionConfig, VehicleLinkConfig, lockstep_problem
from companion.pipeline import TrackingPipeline, resolve_latency
from companion.vehicle import open_link
from companion.vehicle.base import VehicleLink
from pvtpp.clock import Clock
from pvtpp.records.flightlog import FlightLogWriter

if TYPE_CHECKING:
    from companion.app import Companion

log = logging.getLogger(__name__)

__all__ = ["build_companion", "load_predictor", "load_tracker", "open_vehicle"]


def load_tracker(name: str, checkpoint: str | None = None):
    """A tracker by registry id (and weights file), through :func:`pvtpp.load_tracker`."""
    import pvtpp

    return pvtpp.load_tracker(name, checkpoint=checkpoint)


def load_predictor(name: str, checkpoint: str | None = None, fps: float = 30.0):
    """A predictor by registry id, with an optional checkpoint, through :func:`pvtpp.load_predictor`."""
    import pvtpp

    if checkpoint:
        return pvtpp.load_predictor(name, checkpoint=checkpoint, fps=fps)
    return pvtpp.load_predictor(name, fps=fps)


def open_vehicle(vc: VehicleLinkConfig, clock: Clock) -> VehicleLink:
    """The vehicle link of the ``vehicle`` config, on the backend its URL (or ``backend``) names."""
    return open_link(
        vc.url,
        clock,
        backend=vc.link_backend(),
        system_id=vc.system_id,
        component_id=vc.component_id,
        autopilot=vc.autopilot,
        stream_before_mode=vc.stream_before_mode,
        follow_system_id=vc.follow_target.system_id if vc.follow_target.enabled else None,
        autopilot_system_id=vc.autopilot_system_id or None,
    )


def build_companion(config: CompanionConfig, clock: Clock) -> Companion:
    """Open everything the configuration names (camera, vehicle, GCS, log) and wire it up.

    The tracker, predictor and latency model are resolved first, so a bad id fails before any
    socket or session is opened; if opening a later part fails, the parts already open are closed.
    """
    from companion.app import Companion  # imported when used: app imports build_companion from here
    from companion.sources import open_source

    lockstep = config.lockstep.enabled
    problem = lockstep_problem(config)  # a config changed after it was built skips __post_init__
    if problem is not None:
        raise ValueError(problem)
    t = config.tracking
    latency = resolve_latency(t.latency, t.seed)
    if lockstep and latency is None:
        raise ValueError(
            "lockstep needs an emulated latency: set tracking.latency (e.g. 45ms or a profile id)"
        )
    tracker = load_tracker(t.tracker, t.tracker_checkpoint)
    predictor = load_predictor(t.predictor, t.predictor_checkpoint, t.fps)
    opened: list[Any] = []
    try:
        session = None
        gt = None
        src_kwargs: dict[str, Any] = {}
        if config.camera.url.startswith("zenoh:"):
            import zenoh

            from companion.sources.zenoh_stream import parse_zenoh_url
            from companion.wire import keys, zenoh_config

            zu = parse_zenoh_url(config.camera.url, config.namespace)
            cfg = zenoh_config(listen=[zu.endpoint]) if zu.listen else zenoh_config(connect=[zu.endpoint])
            session = zenoh.open(cfg)
            opened.append(session)
            stamp = "sender" if lockstep else config.camera.stamp
            src_kwargs = {"stamp": stamp, "session": session, "namespace": config.namespace}
            if config.log.ground_truth:
                from companion.groundtruth import GroundTruthFeed

                gt = GroundTruthFeed(session, keys(config.namespace).ground_truth)
        source = open_source(config.camera.url, clock, **src_kwargs)
        opened.append(source)
        pipeline = TrackingPipeline(
            tracker,
            predictor,
            clock,
            latency=latency,
            predictor_latency_s=t.predictor_latency_ms / 1000.0,
            min_score=t.min_score,
            search_hint=t.search_hint,
            emulate_predictor_cost=not t.predictor.startswith("none"),
            # none: the plain latest box (unless the ablation asks for it held in the world frame)
            ego_motion=t.ego_motion and (t.ego_motion_for_none or not t.predictor.startswith("none")),
        )
        vehicle = open_vehicle(config.vehicle, clock)
        opened.append(vehicle)
        camera = None
        if config.gcs.enabled:
            camera = CameraComponent(
                config.gcs.url,
                shared_link=vehicle if config.gcs.url == "vehicle" else None,
                system_id=config.vehicle.system_id,
                component_id=config.gcs.component_id,
                camera_device_id=config.gcs.camera_device_id,
                status_interval_s=config.gcs.status_interval_s,
            )
            opened.append(camera)
        from pvtpp.config import to_dict

        writer = FlightLogWriter(
            config.log.path,
            {"config": to_dict(config), "clock": type(clock).__name__, "predictor": t.predictor},
            video="flight",
            tracker=t.tracker,
            fps=t.fps,
            fsync=config.log.fsync,
        )
    except BaseException:
        for part in reversed(opened):
            try:
                part.close()
            except Exception as exc:  # already failing: report and go on closing
                log.warning("closing %s after a start-up failure: %s", type(part).__name__, exc)
        raise
    return Companion(config, clock, source, pipeline, vehicle, camera, writer, gt, session=session)
