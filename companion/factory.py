"""A companion built from its configuration: the tracker and predictor by registry id, the
camera, the vehicle link and the GCS camera component by URL, the flight log by path.

:func:`build_companion` resolves everything that can fail without touching the outside first
(the tracker, the predictor, the latency model), then opens the parts; if opening one fails, the
parts already open are closed.

A tracker that declares ``needs_ground_truth`` (the ``gt-noise`` oracle) is built once the
simulator's ground-truth stream is open, with :meth:`GroundTruthFeed.box` as its ground truth; a
configuration without that stream (not a flight_sim camera, or ground truth switched off) is
refused with a :class:`~pvtpp.config.ConfigError` before anything opens
(:func:`ground_truth_problem`). ``tracking.tracker_config`` holds the tracker's own settings (the
fields of its ``config_class``; a ``seed`` field defaults to ``tracking.seed``).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from companion.appearance import AppearanceWatch
from companion.attitude import TelemetryAttitude
from companion.box_gate import with_box_gate
from companion.camera_component import CameraComponent
from companion.config import (
    CompanionConfig,
    SigningConfig,
    TrackingConfig,
    VehicleLinkConfig,
    lockstep_problem,
)
from companion.forecast_guard import with_guard
from companion.horizon import with_horizon
from companion.input_filter import with_input_filter
from companion.mavlink_endpoint import check_endpoint
from companion.mavlink_signing import LinkSigning, load_signing_key
from companion.pipeline import TrackingPipeline, resolve_latency
from companion.reacquire import Reacquirer
from companion.sources.stamps import ArrivalStamp
from companion.vehicle import open_link
from companion.vehicle.base import VehicleLink
from pvtpp.clock import Clock
from pvtpp.config import ConfigError, from_dict
from pvtpp.records.flightlog import FlightLogWriter
from pvtpp.trackers import tracker_class
from pvtpp.trackers.base import Tracker

if TYPE_CHECKING:
    from companion.app import Companion

log = logging.getLogger(__name__)

__all__ = [
    "GROUND_TRUTH_WAIT_S",
    "build_companion",
    "configured_predictor",
    "configured_tracker",
    "features_problem",
    "flight_predictor",
    "ground_truth_problem",
    "load_predictor",
    "load_tracker",
    "open_vehicle",
    "place_on_device",
    "predictor_settings",
    "telemetry_attitude",
    "torch_device",
    "tracker_needs_ground_truth",
    "tracker_provides_features",
    "tracker_settings",
]

#: wall seconds a real-time ground-truth tracker waits for its frame's ground truth (published by
#: the simulator just before the frame; in lockstep it is always there already)
GROUND_TRUTH_WAIT_S = 0.2

_CONFIG_SOURCE = "companion config"


def load_tracker(name: str, checkpoint: str | None = None, **kw: Any) -> Tracker:
    """A tracker by registry id (and weights file; other keywords to its factory), through
    :func:`pvtpp.load_tracker`."""
    import pvtpp

    return pvtpp.load_tracker(name, checkpoint=checkpoint, **kw)


def tracker_needs_ground_truth(name: str) -> bool:
    """True when the registered tracker ``name`` is built with ground truth (``gt-noise``)."""
    cls = tracker_class(name)
    return cls is not None and cls.needs_ground_truth


def tracker_provides_features(name: str) -> bool:
    """True when the registered tracker ``name`` declares the template and search features a
    visual predictor (P_V, P_MV) reads (:attr:`~pvtpp.trackers.base.Tracker.provides_features`);
    a tracker registered as a factory is asked once built."""
    cls = tracker_class(name)
    return cls is not None and cls.provides_features


def features_problem(config: CompanionConfig, predictor: Any, tracker: Tracker | None) -> str | None:
    """Why ``predictor`` cannot run on the configured tracker's output (None: it can): a visual
    predictor needs the tracker's features. ``tracker``: the built one (None for a ground-truth
    tracker, which is built later; its class is asked)."""
    t = config.tracking
    provides = tracker.provides_features if tracker is not None else tracker_provides_features(t.tracker)
    if not predictor.requires_features or provides:
        return None
    return (
        f"predictor {t.predictor!r} needs the tracker's template and search features, and tracker "
        f"{t.tracker!r} gives none (a Siamese tracker does; a motion predictor such as pvtpp-m or kf "
        "needs none)"
    )


def ground_truth_problem(config: CompanionConfig) -> str | None:
    """Why ``config`` gives a ground-truth tracker no ground truth of each frame it tracks (None: it does)."""
    url = config.camera.url
    if not url.startswith("zenoh:"):
        return f"needs the simulator's ground-truth stream, and camera.url {url!r} is not a flight_sim (zenoh:) camera"
    if not config.log.ground_truth:
        return "needs the simulator's ground-truth stream, which log.ground_truth: false switches off"
    if config.lockstep.enabled and not config.lockstep.wait_ground_truth:
        return "needs each frame's ground truth before the frame is tracked: lockstep.wait_ground_truth must be true"
    return None


def _component_settings(
    registry: Any, what: str, name: str, data: dict[str, Any] | None, key: str
) -> Any | None:
    """The ``config=`` of registered component ``name`` from its ``tracking.<key>`` mapping (None
    when its class has no ``config_class``; a mapping for one without it is an error naming ``key``)."""
    config_class = getattr(registry.load(name), "config_class", None)
    if config_class is None:
        if data is not None:
            raise ConfigError(_CONFIG_SOURCE, f"tracking.{key}", f"{what} {name!r} takes no config")
        return None
    return from_dict(config_class, dict(data or {}), _CONFIG_SOURCE, f"tracking.{key}")


def tracker_settings(config: CompanionConfig) -> Any | None:
    """The ``config=`` of a tracker with a ``config_class``, from ``tracking.tracker_config``
    (type-checked; its ``seed`` defaults to ``tracking.seed``); None for the others, or when the
    tracker reads its config from ``tracking.tracker_checkpoint``."""
    from pvtpp.registries import TRACKERS

    t = config.tracking
    config_class = getattr(TRACKERS.load(t.tracker), "config_class", None)
    if config_class is not None and t.tracker_config is None and t.tracker_checkpoint is not None:
        return None  # the checkpoint is the tracker's config file (gt-noise: a GtNoiseConfig YAML)
    data = None if t.tracker_config is None else dict(t.tracker_config)
    if config_class is not None and "seed" in {f.name for f in dataclasses.fields(config_class)}:
        data = dict(data or {})
        data.setdefault("seed", t.seed)
    return _component_settings(TRACKERS, "tracker", t.tracker, data, "tracker_config")


def predictor_settings(config: CompanionConfig) -> Any | None:
    """The ``config=`` of a predictor with a ``config_class`` (the ONNX predictors' runtime:
    providers, threads), from ``tracking.predictor_config``; None for the others."""
    from pvtpp.registries import PREDICTORS

    t = config.tracking
    return _component_settings(PREDICTORS, "predictor", t.predictor, t.predictor_config, "predictor_config")


def configured_tracker(config: CompanionConfig) -> Callable[..., Tracker]:
    """``tracking.tracker`` as the config says, resolved now (its id, checkpoint,
    ``tracking.tracker_config`` and ``tracking.device``: a bad setting fails here, before anything
    is opened or loaded); call the result to build it on that device (``ground_truth=`` for a
    tracker that needs it)."""
    t = config.tracking
    settings = tracker_settings(config)
    kw = {} if settings is None else {"config": settings}
    device = torch_device(t)

    def build(**extra: Any) -> Tracker:
        tracker = load_tracker(t.tracker, t.tracker_checkpoint, **kw, **extra)
        place_on_device(tracker, "tracker", t, device)
        return tracker

    return build


def configured_predictor(config: CompanionConfig) -> Any:
    """``tracking.predictor`` built as the config says: its checkpoint, the frame rate and
    ``tracking.predictor_config``, on ``tracking.device`` (no forecast guard: :func:`with_guard`
    adds it)."""
    t = config.tracking
    settings = predictor_settings(config)
    kw = {} if settings is None else {"config": settings}
    predictor = load_predictor(t.predictor, t.predictor_checkpoint, t.fps, **kw)
    place_on_device(predictor, "predictor", t, torch_device(t))
    return predictor


def flight_predictor(config: CompanionConfig) -> Any:
    """The predictor a flight runs: :func:`configured_predictor` behind the input filter
    (``tracking.input_filter``), the horizon extension (``tracking.past_horizon``) and the
    forecast guard (``tracking.forecast_guard``), innermost first."""
    t = config.tracking
    inner = with_horizon(with_input_filter(configured_predictor(config), t.input_filter), t.past_horizon)
    return with_guard(inner, t.predictor, t.forecast_guard)


def load_predictor(name: str, checkpoint: str | None = None, fps: float = 30.0, **kw: Any):
    """A predictor by registry id, with an optional checkpoint (other keywords to its factory),
    through :func:`pvtpp.load_predictor`."""
    import pvtpp

    if checkpoint:
        return pvtpp.load_predictor(name, checkpoint=checkpoint, fps=fps, **kw)
    return pvtpp.load_predictor(name, fps=fps, **kw)


def open_vehicle(vc: VehicleLinkConfig, clock: Clock, timesync: bool = True) -> VehicleLink:
    """The vehicle link of the ``vehicle`` config, on the backend its URL (or ``backend``) names
    (``timesync``: False in lockstep, whose telemetry stamps are the simulator's clock)."""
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
        signing=link_signing(vc.signing, clock, "vehicle link"),
        timesync_interval_s=vc.timesync_interval_s if timesync else 0.0,
    )


def link_signing(sc: SigningConfig, clock: Clock, name: str) -> LinkSigning | None:
    """A link's signing (``vehicle.signing``, ``gcs.signing``), None while no key file is configured."""
    if not sc.enabled:
        return None
    return LinkSigning(
        load_signing_key(sc.key_file),
        clock,
        link_id=sc.link_id,
        require_signed=sc.require_signed,
        name=name,
    )


def telemetry_attitude(config: CompanionConfig) -> TelemetryAttitude | None:
    """The buffer of ATTITUDE, gimbal status and position for frames without attitude headers,
    where ``camera.attitude`` can read it (``auto``, ``telemetry``); None for ``header``, which
    never does. Its stamps are the sender's in lockstep (the simulator's clock is ours), else
    mapped onto our clock."""
    if config.camera.attitude == "header":
        return None
    return TelemetryAttitude("sender" if config.lockstep.enabled else "synced")


def appearance_watch(t: TrackingConfig) -> AppearanceWatch | None:
    """The colour check of the tracked boxes (``tracking.appearance_watch``), None when it is off."""
    return AppearanceWatch(t.appearance_watch) if t.appearance_watch.enabled else None


def reacquirer(t: TrackingConfig, tracker: Tracker) -> Reacquirer | None:
    """The re-acquisition rule after LOST (``tracking.reacquire``), None when it is off or the
    tracker cannot re-detect (said at start-up: a lost target is then held until a new track)."""
    if not t.reacquire.enabled:
        return None
    if not tracker.can_redetect:
        log.warning(
            "tracker %s cannot re-detect a lost target: after LOST the companion holds until a new "
            "track command (tracking.reacquire needs a tracker with can_redetect)",
            t.tracker,
        )
        return None
    return Reacquirer(t.reacquire, t.box_gate)


def torch_device(t: TrackingConfig) -> str:
    """``tracking.device`` resolved (``cpu`` or ``cuda``); ``cuda`` where torch finds no CUDA
    device is a :class:`~pvtpp.config.ConfigError` naming the key."""
    from pvtpp.devices import DeviceUnavailable, resolve_device

    try:
        return resolve_device(t.device, "tracking.device")
    except DeviceUnavailable as exc:
        raise ConfigError(_CONFIG_SOURCE, exc.key, exc.problem) from exc


def place_on_device(part: Any, what: str, t: TrackingConfig, device: str) -> None:
    """Move the tracker or predictor ``part`` (``what``) to ``device``. On the CPU nothing moves
    (torch's modules are there already); ``cuda`` for a part that does not run on torch is refused
    where ``tracking.device`` says ``cuda``, and leaves it on the CPU for ``auto``."""
    if device == "cpu":
        return
    if not part.runs_on_torch_device:
        if t.device == "cuda":
            raise ConfigError(
                _CONFIG_SOURCE,
                "tracking.device",
                f"cuda, but {what} {getattr(t, what)!r} does not run on torch (an ONNX export picks "
                f"the GPU with tracking.{what}_config providers; set tracking.device: cpu or auto)",
            )
        log.info("tracking.device auto: %s %s stays on the CPU", what, getattr(t, what))
        return
    part.use_device(device)
    log.info("%s %s runs on %s", what, getattr(t, what), device)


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
    check_endpoint(config.vehicle.url)  # a missing or forbidden serial port, said before anything opens
    t = config.tracking
    latency = resolve_latency(t.latency, t.seed)
    if lockstep and latency is None:
        raise ValueError(
            "lockstep needs an emulated latency: set tracking.latency (e.g. 45ms or a profile id)"
        )
    build_tracker = configured_tracker(config)
    needs_gt = tracker_needs_ground_truth(t.tracker)
    if needs_gt:  # built once the ground-truth stream is open
        problem = ground_truth_problem(config)
        if problem is not None:
            raise ConfigError(_CONFIG_SOURCE, "tracking.tracker", f"tracker {t.tracker!r} {problem}")
        tracker: Tracker | None = None
    else:
        tracker = build_tracker()
    predictor = flight_predictor(config)
    problem = features_problem(config, predictor, tracker)
    if problem is not None:  # it would fail on every frame of the flight
        raise ConfigError(_CONFIG_SOURCE, "tracking.predictor", problem)
    opened: list[Any] = []
    try:
        session = None
        gt = None
        cam = config.camera
        # cameras without exposure times: arrival less the configured delay (zenoh frames carry theirs)
        src_kwargs: dict[str, Any] = {
            "exposure": ArrivalStamp(
                cam.exposure_delay_ms / 1000.0, cam.exposure_delay_uncertainty_ms / 1000.0
            ),
            "stamp": cam.stamp,  # an OpenCV capture's buffer times (synced / sender) or arrival
        }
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
                opened.append(gt)
        if needs_gt:
            assert gt is not None  # ground_truth_problem said the stream is there
            wait_s = 0.0 if lockstep else GROUND_TRUTH_WAIT_S
            tracker = build_tracker(ground_truth=lambda f, feed=gt: feed.box(f, wait_s))
        assert tracker is not None
        tracker = with_box_gate(tracker, t.box_gate, t.fps)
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
        pipeline.reacquire = reacquirer(t, tracker)
        pipeline.appearance = appearance_watch(t)
        vehicle = open_vehicle(config.vehicle, clock, timesync=not lockstep)
        opened.append(vehicle)
        vehicle.attitude = telemetry_attitude(config)
        if vehicle.attitude is not None:
            vehicle.attitude.timesync = vehicle.timesync
        camera = None
        if config.gcs.enabled:
            camera = CameraComponent(
                config.gcs.url,
                shared_link=vehicle if config.gcs.url == "vehicle" else None,
                system_id=config.vehicle.system_id,
                component_id=config.gcs.component_id,
                camera_device_id=config.gcs.camera_device_id,
                status_interval_s=config.gcs.status_interval_s,
                signing=link_signing(config.gcs.signing, clock, "GCS link"),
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
