"""Assemble a training run from a :class:`~pvtpp.train.config.TrainConfig` and run it."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.config import to_dict
from pvtpp.train.config import KALMAN, KALMAN_JOINT, TrainConfig

__all__ = ["load_groups", "load_trajectories", "train"]

log = logging.getLogger(__name__)


def _read_source(cfg: TrainConfig, source: str, path: str) -> list[np.ndarray]:
    from pvtpp.train.trajectories import make_trajectories

    d = cfg.data
    if source == "synthetic":
        from pvtpp.data.synthetic import make_synthetic

        ds = make_synthetic(n_sequences=d.synthetic.n_sequences, n_frames=d.synthetic.n_frames, seed=d.seed)
        return [seq.gt_xywh for seq in ds]
    if source == "smooth":
        return make_trajectories(d.smooth, d.seed)
    from pvtpp.data import training_sets as ts

    if not path:
        raise ValueError(f"data.path is required for data.source={source!r}")
    if source == "pysot-json":
        return ts.read_pysot_json(path)
    if source == "got10k":
        return ts.read_got10k(path)
    if source == "vid":
        return ts.read_vid(path)
    return ts.read_lasot(path)


def _group(cfg: TrainConfig, source: str, path: str, weight: float) -> Any:
    from pvtpp.train.sampling import TrajectoryGroup

    if source != "flight-logs":
        return TrajectoryGroup(_read_source(cfg, source, path), weight)
    from pvtpp.train.flight_logs import read_flight_data

    if not path:
        raise ValueError("data.path is required for data.source='flight-logs'")
    f = cfg.data.flight_logs
    data = read_flight_data(path, f.max_residual_sizes)
    log.info(
        "flight logs %s: %d runs, %d trajectories, %d strides, %d residual blocks",
        path,
        len(data.runs),
        len(data.trajectories),
        len(data.strides_frames),
        len(data.residuals),
    )
    return TrajectoryGroup(
        data.trajectories,
        weight,
        data.strides_frames if f.latency_schedule else (),
        data.residuals if f.tracker_noise else (),
    )


def load_groups(cfg: TrainConfig) -> list[Any]:
    """The sampler's trajectory groups: ``data.source`` (with the ``smooth_extra`` trajectories),
    then each ``data.mix`` entry, each with its share of the samples."""
    from dataclasses import replace

    from pvtpp.train.trajectories import make_trajectories

    d = cfg.data
    main = _group(cfg, d.source, d.path, 1.0 - sum(m.weight for m in d.mix))
    if d.smooth_extra > 0:
        extra = make_trajectories(replace(d.smooth, num_sequences=d.smooth_extra), d.seed + 1)
        main = replace(main, trajectories=list(main.trajectories) + extra)
    return [main, *(_group(cfg, m.source, m.path, m.weight) for m in d.mix)]


def load_trajectories(cfg: TrainConfig) -> list[np.ndarray]:
    """Every trajectory of :func:`load_groups`, in order."""
    return [t for g in load_groups(cfg) for t in g.trajectories]


def _image_sequences(cfg: TrainConfig) -> list[Any]:
    """Sequences with images, in the order of :func:`load_trajectories`: the synthetic sequences (or
    the ``smooth`` trajectories, rendered as ``SyntheticFrames``, or a GOT-10k / LaSOT / VID layout's
    runs with their image files), then the ``smooth_extra`` trajectories rendered as ``SyntheticFrames``."""
    from dataclasses import replace

    from pvtpp.data import training_sets as ts
    from pvtpp.data.base import Sequence
    from pvtpp.data.synthetic import SyntheticFrames, make_synthetic
    from pvtpp.train.trajectories import make_trajectories

    d = cfg.data
    readers = {"got10k": ts.got10k_sequences, "lasot": ts.lasot_sequences, "vid": ts.vid_sequences}
    if d.source not in ("synthetic", "smooth", *readers) or d.mix:
        raise ValueError(
            "features='tracker' needs images: use data.source synthetic, smooth, got10k, lasot or vid without "
            "data.mix (pysot-json and flight-logs give boxes only)"
        )

    def rendered(sm: Any, seed: int, name: str) -> list[Any]:
        out = []
        for i, gt in enumerate(make_trajectories(sm, seed)):
            frames = SyntheticFrames(gt, sm.width_px, sm.height_px, seed=seed * 1000 + 500 + i)
            out.append(
                Sequence(f"{name}{i:03d}", gt, image_size_px=(sm.width_px, sm.height_px), frames=frames)
            )
        return out

    if d.source in readers:
        if not d.path:
            raise ValueError(f"data.path is required for data.source={d.source!r}")
        seqs = readers[d.source](d.path)
    elif d.source == "smooth":
        seqs = rendered(d.smooth, d.seed, "smooth-main")
    else:
        seqs = list(
            make_synthetic(n_sequences=d.synthetic.n_sequences, n_frames=d.synthetic.n_frames, seed=d.seed)
        )
    if d.smooth_extra > 0:
        seqs += rendered(replace(d.smooth, num_sequences=d.smooth_extra), d.seed + 1, "smooth")
    return seqs


def _tracker(cfg: TrainConfig) -> Any:
    from pvtpp.registries import TRACKERS

    factory = TRACKERS.load(cfg.tracker)
    return factory(checkpoint=cfg.tracker_checkpoint) if cfg.tracker_checkpoint else factory()


def _tracker_features(cfg: TrainConfig, device: str, tracker: Any = None, net: Any = None) -> Any:
    """Features from the configured tracker's frozen backbone and trainable neck on the project's
    synthetic frames (and the rendered smooth trajectories); with ``features: tracker-encoded``,
    ``net``'s (the predictor's) frozen first layers' outputs."""
    from pvtpp.train.features import TrackerFeatureSource

    tracker = tracker if tracker is not None else _tracker(cfg)
    model = getattr(tracker, "model", None)
    if model is None:
        raise ValueError(f"tracker {cfg.tracker!r} has no .model with backbone and neck")
    w = cfg.loss
    rpn = (w.rpn_cls, w.rpn_loc) if (w.rpn_cls or w.rpn_loc) else None
    kw = {
        "neck_lr": cfg.optim.neck_lr,
        "train_neck": cfg.optim.neck_lr > 0,
        "head_lr": cfg.optim.head_lr,
        "rpn_weights": rpn,
        "seed": cfg.seed,
    }
    d = cfg.data
    encoded = cfg.features == "tracker-encoded"
    if encoded and not d.feature_cache:
        raise ValueError(
            "features=tracker-encoded needs data.feature_cache (the folder of the cached encodings)"
        )
    if not d.feature_cache:
        return TrackerFeatureSource(model.to(device), _image_sequences(cfg), **kw)
    from pvtpp.train.feature_cache import CachedFeatureSource

    s = cfg.sampling
    strides = range(s.latency_frames + 1 - s.jitter_frames, s.latency_frames + 2 + s.jitter_frames)
    # the cache key: the data config without the keys that cannot change the (synthetic) images
    skip = ("feature_cache", "feature_cache_dtype", "flight_logs", "mix")
    data = {k: v for k, v in to_dict(d).items() if k not in skip}
    if encoded:
        from pvtpp.train.feature_cache import EncodedFeatureSource

        if net is None or not hasattr(net, "encode"):
            raise ValueError(
                "features=tracker-encoded is for the visual predictors (net.kind visual or joint)"
            )
        return EncodedFeatureSource(
            model.to(device),
            _image_sequences(cfg),
            net,
            cache_root=d.feature_cache,
            data=data,
            strides=strides,
            dtype=d.feature_cache_dtype,
            **kw,
        )
    return CachedFeatureSource(
        model.to(device), _image_sequences(cfg), d.feature_cache, data, strides, d.feature_cache_dtype, **kw
    )


def _warm_start(model: Any, kind: str, path: str) -> None:
    """Initialise ``model`` from the predictor checkpoint at ``path`` (see ``init_checkpoint``)."""
    from pvtpp.models.predictors import joint_from_motion
    from pvtpp.predictors.loading import CheckpointError, read_predictor_checkpoint

    loaded = read_predictor_checkpoint(path)
    where = f"init_checkpoint {path}"
    if loaded.kind == "motion" and kind == "joint":
        src, dst = loaded.network, model
        for attr in ("num_input", "num_output"):
            if getattr(src, attr) != getattr(dst, attr):
                raise CheckpointError(
                    f"{where}: {attr} {getattr(src, attr)} != the config's {getattr(dst, attr)}"
                )
        if src.input_encode[0].out_features != dst.input_encode[0].out_features:
            raise CheckpointError(f"{where}: hidden_1 differs from the config's net.hidden_1")
        joint_from_motion(src, dst)
    elif loaded.kind == kind:
        try:
            model.load_state_dict(loaded.network.state_dict())
        except RuntimeError as exc:
            raise CheckpointError(f"{where}: does not fit the configured {kind} network: {exc}") from None
    else:
        raise CheckpointError(f"{where}: a {loaded.kind} network cannot initialise a {kind} one")
    log.info("warm start from %s (%s network)", path, loaded.kind)


def _build(cfg: TrainConfig, device: str) -> tuple[Any, Any, list[dict[str, Any]]]:
    """(model, actor, parameter groups)."""
    from pvtpp.train import actors

    n = cfg.net
    if n.kind == KALMAN_JOINT:
        from pvtpp.train.kalman_joint import JointKalmanActor

        if cfg.features != "tracker":
            raise ValueError("net.kind=kalman-joint (KF‡) trains with a tracker: set features=tracker")
        model = actors.KalmanModule()
        tracker = _tracker(cfg)
        feats = _tracker_features(cfg, device, tracker)
        groups = [{"params": list(model.parameters()), "lr": cfg.optim.lr}, *feats.param_groups()]
        return model, JointKalmanActor.from_config(model, feats, tracker, device), groups
    if n.kind == KALMAN:
        model = actors.KalmanModule()
        return (
            model,
            actors.KalmanActor(model, device),
            [{"params": list(model.parameters()), "lr": cfg.optim.lr}],
        )
    from pvtpp.predictors.loading import build_network
    from pvtpp.registries import learned_kind

    spec = learned_kind(n.kind)
    model = build_network(n.kind, **n.network_kwargs())
    if cfg.init_checkpoint:
        _warm_start(model, n.kind, cfg.init_checkpoint)
    model = model.to(device)
    groups: list[dict[str, Any]] = [{"params": list(model.parameters()), "lr": cfg.optim.lr}]
    feats = None
    if spec.uses_visual_features:
        if cfg.features in ("tracker", "tracker-encoded"):
            feats = _tracker_features(cfg, device, net=model)
        else:
            feats = actors.RandomFeatureSource(n.dwconv_id, seed=cfg.seed)
        groups += feats.param_groups()
    actor = spec.actor_class().from_config(model, feats, cfg.loss, n.motion_factor, device)
    return model, actor, groups


def _tracker_parts(feats: Any) -> dict[str, Any]:
    """The tracker modules joint training changes: the neck, and the RPN head with its losses."""
    parts = {"neck": feats.model.neck} if feats.train_neck else {}
    if getattr(feats, "rpn_loss_enabled", False):
        parts["rpn_head"] = feats.model.rpn_head
    return parts


def _trained_tracker_state(feats: Any) -> dict[str, Any]:
    return {
        f"{name}.{k}": v.detach().cpu()
        for name, module in _tracker_parts(feats).items()
        for k, v in module.state_dict().items()
    }


def _load_tracker_state(feats: Any, state: dict[str, Any]) -> None:
    for name, module in _tracker_parts(feats).items():
        prefix = f"{name}."
        module.load_state_dict({k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)})


def _without_epochs(config: Any) -> Any:
    if not isinstance(config, dict):
        return config
    optim = {k: v for k, v in config.get("optim", {}).items() if k != "epochs"}
    return {**config, "optim": optim}


def train(
    cfg: TrainConfig,
    out_path: str | Path,
    device: str = "cpu",
    resume: bool = False,
    progress: bool = True,
) -> Path:
    """Train the configured model; the checkpoint at ``out_path`` is rewritten after every epoch."""
    import torch

    from pvtpp.predictors.loading import KALMAN_FORMAT, PROJECT_FORMAT, _torch_load
    from pvtpp.registries import learned_kind
    from pvtpp.train.sampling import SamplingConfig, TemporalSampler
    from pvtpp.train.trainer import Trainer

    torch.set_num_threads(max(1, cfg.threads))
    torch.manual_seed(cfg.seed)
    out_path = Path(out_path)
    s = cfg.sampling
    sampler = TemporalSampler.mixed(
        load_groups(cfg),
        SamplingConfig(
            num_input=cfg.net.num_input,
            num_targets=cfg.net.num_output,
            latency_frames=s.latency_frames,
            jitter_frames=s.jitter_frames,
            template_range_frames=s.template_range_frames,
            samples_per_epoch=s.samples_per_epoch,
            input_noise=s.input_noise,
            input_noise_prob=s.input_noise_prob,
            noise_crops=s.noise_crops,
        ),
    )
    model, actor, groups = _build(cfg, device)
    o = cfg.optim
    trainer = Trainer(
        actor,
        groups,
        sampler,
        epochs=o.epochs,
        batch_size=o.batch_size,
        samples_per_epoch=s.samples_per_epoch,
        weight_decay=o.weight_decay,
        grad_clip=o.grad_clip,
        decay_epochs=o.decay_epochs,
        decay_factor=o.decay_factor,
        seed=cfg.seed,
        checkpoint_path=out_path,
        progress=progress,
    )
    config = to_dict(cfg)

    def make_checkpoint(state: Any) -> dict:
        common = {
            "epoch": state.epoch,
            "history": state.history,
            "optimizer": trainer.optimizer.state_dict(),
            "config": config,
        }
        feats = getattr(actor, "features", None)
        if feats is not None and hasattr(feats, "model"):
            # joint training changed the tracker's neck (and RPN head): keep them, in pysot naming
            common["tracker"] = cfg.tracker
            if _tracker_parts(feats):
                common["tracker_state_dict"] = _trained_tracker_state(feats)
        if cfg.net.kind in (KALMAN, KALMAN_JOINT):
            return {"format": KALMAN_FORMAT, **model.diagonals(), "state_dict": model.state_dict(), **common}
        sd = {f"predictor.{k}": v.detach().cpu() for k, v in model.state_dict().items()}
        return {
            "format": PROJECT_FORMAT,
            "kind": cfg.net.kind,
            "net": cfg.net.network_kwargs(),
            "motion_factor": cfg.net.motion_factor,
            # how the run-time predictor takes its motions (pvtpp.predictors.learned)
            "motion_convention": cfg.net.motion_convention,
            "schedule": {"pad": learned_kind(cfg.net.kind).pad, "targets": cfg.net.schedule_targets},
            "state_dict": sd,
            **common,
        }

    trainer.make_checkpoint = make_checkpoint
    if resume and out_path.exists():
        ckpt = _torch_load(out_path)
        if _without_epochs(ckpt.get("config")) != _without_epochs(config):
            raise ValueError(f"{out_path}: cannot resume: the checkpoint was written with a different config")
        if cfg.net.kind in (KALMAN, KALMAN_JOINT):
            model.load_state_dict(ckpt["state_dict"])
        else:
            model.load_state_dict({k[len("predictor.") :]: v for k, v in ckpt["state_dict"].items()})
        feats = getattr(actor, "features", None)
        if "tracker_state_dict" in ckpt and feats is not None and hasattr(feats, "model"):
            _load_tracker_state(feats, ckpt["tracker_state_dict"])
        trainer.load_state(ckpt)
        log.info("resuming %s after epoch %d", out_path, trainer.state.epoch)
    trainer.fit()
    return out_path
