"""Training of SiamRPN++-style trackers on synthetic aerial sequences (the project's default) and,
with ``source: renders``, on the simulator's rendered flights as well.

The model-specific part (:class:`SiamRPNActor`: anchor targets and the RPN loss, as pysot's
``AnchorTarget`` / ``select_cross_entropy_loss`` / ``weight_l1_loss``) is kept apart from the loop
(:func:`train`). Pairs are cropped exactly as the tracker crops (:func:`get_subwindow`), with the
search centre shifted and its scale jittered. Checkpoints carry the model config and are written
atomically (temp file + rename).

``source: renders`` mixes pairs from a ``flight-sim dataset`` export (``renders_dir``, read by
:mod:`pvtpp.data.renders`) into the synthetic ones (``renders_fraction`` of each batch): positives
from a template on which the target is visible and a search frame within ``max_gap_frames`` on which
at least half of it is, and hard negatives (``hard_negative_prob``, pysot / DaSiamRPN style): the
template of the target against a search region centred on a look-alike, whose anchors there are
labelled background (the target keeps its positive labels where it is in the same crop).
``init_checkpoint`` starts from a project checkpoint instead of random weights (fine-tuning).
"""

from __future__ import annotations

import logging
import math
import os
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.clock import Clock
from pvtpp.data.aerial import AerialConfig, AerialSequence, generate_sequence
from pvtpp.fieldchecks import require_in_range

__all__ = ["SiamRPNActor", "TrackerTrainConfig", "TrainResult", "save_checkpoint", "train"]

log = logging.getLogger(__name__)

#: training sequences use seeds from here upwards; evaluation uses small seeds (held out)
TRAIN_SEED_BASE = 1_000_000
#: ``TrackerTrainConfig.source``: synthetic pairs alone, or mixed with a rendered export's
SOURCES = ("synthetic", "renders")
#: a template frame shows at least this share of the target; a positive search frame at least half
_TEMPLATE_VISIBLE = 0.9
_SEARCH_VISIBLE = 0.5


@dataclass(frozen=True)
class TrackerTrainConfig:
    preset: str = "siamrpn_tiny"
    seed: int = 0
    steps: int = 900
    batch_size: int = 16
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 30
    grad_clip: float = 10.0
    #: sequences kept in memory; one is replaced every ``refresh_every`` steps
    pool_size: int = 8
    refresh_every: int = 5
    max_gap_frames: int = 20
    #: search-centre shift (pixels of the 255 crop, uniform in +-) and scale jitter (log-uniform +-)
    shift_px: float = 48.0
    scale_jitter: float = 0.18
    neg_prob: float = 0.15
    #: pysot AnchorTarget
    thr_high: float = 0.6
    thr_low: float = 0.3
    pos_num: int = 16
    total_num: int = 64
    cls_weight: float = 1.0
    loc_weight: float = 1.2
    threads: int = 1
    #: stop early (saving what is trained) once this much clock time has passed; 0 = no limit
    time_budget_s: float = 0.0
    #: stop after this many steps (the schedule still spans ``steps``); 0 = run all ``steps``.
    #: Reproduces a run that the time budget cut short (its checkpoint records ``steps_done``).
    stop_at_step: int = 0
    sequences: AerialConfig = field(default_factory=lambda: AerialConfig(n_frames=40))
    #: where the pairs come from (one of SOURCES); ``renders`` reads ``renders_dir``
    source: str = "synthetic"
    renders_dir: str = ""
    #: share of the pairs drawn from the renders (the rest synthetic, so nothing is forgotten)
    renders_fraction: float = 0.6
    #: share of the render pairs that are hard negatives (the search centred on a look-alike)
    hard_negative_prob: float = 0.2
    #: a project checkpoint to start from (fine-tuning); empty: random initialisation
    init_checkpoint: str = ""

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"source: unknown {self.source!r} (known: {', '.join(SOURCES)})")
        if self.source == "renders" and not self.renders_dir:
            raise ValueError("renders_dir: source 'renders' needs the folder of a flight-sim dataset export")
        require_in_range(self, "renders_fraction", 0, 1)
        require_in_range(self, "hard_negative_prob", 0, 1)


@dataclass(frozen=True)
class TrainResult:
    steps_done: int
    final_loss: float
    elapsed_s: float
    checkpoint: Path | None


class SiamRPNActor:
    """Anchor targets and loss for a :class:`pvtpp.models.siamrpn.SiamRPN` (pysot's definitions)."""

    def __init__(self, model: Any, cfg: TrackerTrainConfig) -> None:
        from pvtpp.models.siamrpn import base_anchors

        self.model = model
        self.cfg = cfg
        t = model.config.track
        self.exemplar = t.exemplar_size
        self.instance = t.instance_size
        self.score_size = (t.instance_size - t.exemplar_size) // model.config.anchor.stride + 1 + t.base_size
        stride = model.config.anchor.stride
        anchors = base_anchors(model.config.anchor)  # A x 4 corners around 0
        im_c = t.instance_size // 2
        a0 = im_c - self.score_size // 2 * stride
        cx = ((anchors[:, 0] + anchors[:, 2]) / 2 + a0)[:, None, None] + np.arange(self.score_size)[
            None, None, :
        ] * stride
        cy = ((anchors[:, 1] + anchors[:, 3]) / 2 + a0)[:, None, None] + np.arange(self.score_size)[
            None, :, None
        ] * stride
        shape = (anchors.shape[0], self.score_size, self.score_size)
        w = np.broadcast_to((anchors[:, 2] - anchors[:, 0])[:, None, None], shape)
        h = np.broadcast_to((anchors[:, 3] - anchors[:, 1])[:, None, None], shape)
        cx = np.broadcast_to(cx, shape)
        cy = np.broadcast_to(cy, shape)
        self.anchor_center = np.stack([cx, cy, w, h]).astype(np.float32)  # 4 x A x S x S
        self.anchor_corner = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]).astype(np.float32)

    def targets(
        self, box_cxcywh: np.ndarray | None, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """cls (A x S x S: 1 pos, 0 neg, -1 ignore), loc delta (4 x A x S x S) and loc weight."""
        cfg = self.cfg
        A, S = self.anchor_center.shape[1], self.score_size
        cls = -np.ones((A, S, S), np.int64)
        delta = np.zeros((4, A, S, S), np.float32)
        weight = np.zeros((A, S, S), np.float32)

        def select(idx: tuple[np.ndarray, ...], keep: int) -> tuple[tuple[np.ndarray, ...], int]:
            n = len(idx[0])
            if n <= keep:
                return idx, n
            chosen = rng.permutation(n)[:keep]
            return tuple(p[chosen] for p in idx), keep

        if box_cxcywh is None:  # negative pair: background anchors near the centre
            c = S // 2
            r = 3
            sub = np.zeros((A, S, S), bool)
            sub[:, c - r : c + r + 1, c - r : c + r + 1] = True
            neg, _ = select(np.where(sub), cfg.pos_num)
            cls[neg] = 0
            return cls, delta, weight
        tcx, tcy, tw, th = (float(v) for v in box_cxcywh)
        cx, cy, w, h = self.anchor_center
        delta[0] = (tcx - cx) / w
        delta[1] = (tcy - cy) / h
        delta[2] = np.log(max(tw, 1e-3) / w)
        delta[3] = np.log(max(th, 1e-3) / h)
        x1, y1, x2, y2 = self.anchor_corner
        ix = np.clip(np.minimum(x2, tcx + tw / 2) - np.maximum(x1, tcx - tw / 2), 0, None)
        iy = np.clip(np.minimum(y2, tcy + th / 2) - np.maximum(y1, tcy - th / 2), 0, None)
        inter = ix * iy
        overlap = inter / ((x2 - x1) * (y2 - y1) + tw * th - inter)
        pos, pos_num = select(np.where(overlap > cfg.thr_high), cfg.pos_num)
        neg, _ = select(np.where(overlap < cfg.thr_low), cfg.total_num - cfg.pos_num)
        cls[pos] = 1
        weight[pos] = 1.0 / (pos_num + 1e-6)
        cls[neg] = 0
        return cls, delta, weight

    def loss(self, batch: dict[str, Any]) -> tuple[Any, dict[str, float]]:
        cls_out, loc_out = self.model(batch["template"], batch["search"])
        return self.loss_from_outputs(cls_out, loc_out, batch["cls"], batch["delta"], batch["weight"])

    def loss_from_outputs(
        self, cls_out: Any, loc_out: Any, label: Any, delta: Any, weight: Any
    ) -> tuple[Any, dict[str, float]]:
        """The RPN loss of outputs already computed (``label`` / ``delta`` / ``weight`` from
        :meth:`targets`, stacked over the batch): ``cls_weight * cls + loc_weight * loc``."""
        import torch
        import torch.nn.functional as F

        logp = self.model.log_softmax(cls_out)  # B x A x S x S x 2

        def nll(sel: torch.Tensor, cls_id: int) -> torch.Tensor:
            if sel.sum() == 0:
                return logp.sum() * 0.0
            target = torch.full((int(sel.sum()),), cls_id, dtype=torch.long, device=logp.device)
            return F.nll_loss(logp[sel], target)

        cls_loss = 0.5 * nll(label == 1, 1) + 0.5 * nll(label == 0, 0)
        b, _, sh, sw = loc_out.size()
        pred = loc_out.view(b, 4, -1, sh, sw)
        diff = (pred - delta).abs().sum(dim=1)
        loc_loss = (diff * weight).sum() / b
        total = self.cfg.cls_weight * cls_loss + self.cfg.loc_weight * loc_loss
        return total, {"cls": cls_loss.item(), "loc": loc_loss.item(), "total": total.item()}


def _s_of(t: Any, w: float, h: float) -> float:
    """The template's side in image pixels for a ``w`` x ``h`` target (pysot's context rule)."""
    p = t.context_amount * (w + h)
    return math.sqrt((w + p) * (h + p))


def _centre(b: Any) -> np.ndarray:
    return np.array([b[0] + (b[2] - 1) / 2, b[1] + (b[3] - 1) / 2])


def _template(actor: SiamRPNActor, frame: np.ndarray, box: Any) -> np.ndarray:
    from pvtpp.trackers.siamrpn import get_subwindow

    t = actor.model.config.track
    side = round(_s_of(t, box[2], box[3]))
    return get_subwindow(frame, _centre(box), t.exemplar_size, side, np.mean(frame, axis=(0, 1)))[0]


def _search(
    actor: SiamRPNActor, frame: np.ndarray, xc: np.ndarray, s_x: int, box: Any, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The search crop of side ``s_x`` image px around ``xc`` and its anchor targets for the target
    at ``box`` (image x, y, w, h; None: not in this search)."""
    from pvtpp.trackers.siamrpn import get_subwindow

    t = actor.model.config.track
    x = get_subwindow(frame, xc, t.instance_size, s_x, np.mean(frame, axis=(0, 1)))[0]
    if box is None:
        return (x, *actor.targets(None, rng))
    k = s_x / t.instance_size  # image px per crop px
    gt_c = _centre(box)
    centre = t.instance_size // 2
    crop_box = np.array(
        [centre + (gt_c[0] - xc[0]) / k, centre + (gt_c[1] - xc[1]) / k, box[2] / k, box[3] / k]
    )
    return (x, *actor.targets(crop_box, rng))


def _positive_search(
    actor: SiamRPNActor, frame: np.ndarray, box: Any, cfg: TrackerTrainConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A search around the target's ``box`` with the centre shifted and the scale jittered."""
    t = actor.model.config.track
    scale = math.exp(rng.uniform(-cfg.scale_jitter, cfg.scale_jitter))
    s_x = round(_s_of(t, box[2], box[3]) * t.instance_size / t.exemplar_size * scale)
    shift = rng.uniform(-cfg.shift_px, cfg.shift_px, 2) * s_x / t.instance_size
    return _search(actor, frame, _centre(box) + shift, s_x, box, rng)


def _sample_pair(
    rng: np.random.Generator, pool: list[AerialSequence], cfg: TrackerTrainConfig, actor: SiamRPNActor
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = actor.model.config.track
    seq = pool[int(rng.integers(len(pool)))]
    n = len(seq)
    i = int(rng.integers(n))
    j = int(np.clip(i + rng.integers(-cfg.max_gap_frames, cfg.max_gap_frames + 1), 0, n - 1))
    zb, xb = seq.boxes[i], seq.boxes[j]
    zbox = (zb.x_px, zb.y_px, zb.w_px, zb.h_px)
    z = _template(actor, seq.frames[i], zbox)
    negative = rng.random() < cfg.neg_prob
    if negative:
        other = pool[int(rng.integers(len(pool)))]
        frame_x = other.frames[int(rng.integers(len(other)))]
        h, w = frame_x.shape[:2]
        xc = rng.uniform([w * 0.2, h * 0.2], [w * 0.8, h * 0.8])
        s_x = round(_s_of(t, zb.w_px, zb.h_px) * t.instance_size / t.exemplar_size)
        return (z, *_search(actor, frame_x, xc, s_x, None, rng))
    xbox = (xb.x_px, xb.y_px, xb.w_px, xb.h_px)
    return (z, *_positive_search(actor, seq.frames[j], xbox, cfg, rng))


def _usable(rs: Any, share: float) -> np.ndarray:
    gt = rs.sequence.gt_xywh
    ok = np.all(np.isfinite(gt), axis=1) & (np.nan_to_num(gt[:, 2]) >= 4) & (np.nan_to_num(gt[:, 3]) >= 4)
    return ok & (rs.visible_fraction >= share)


def _render_pair(
    rng: np.random.Generator, renders: list[Any], cfg: TrackerTrainConfig, actor: SiamRPNActor
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A pair from the rendered flights: a positive, or a hard negative on a look-alike."""
    t = actor.model.config.track
    rs = renders[int(rng.integers(len(renders)))]
    gt = rs.sequence.gt_xywh
    templates = np.flatnonzero(_usable(rs, _TEMPLATE_VISIBLE))
    i = int(templates[rng.integers(len(templates))])
    n = rs.sequence.n_frames
    window = np.arange(max(0, i - cfg.max_gap_frames), min(n, i + cfg.max_gap_frames + 1))
    z = _template(actor, rs.sequence.frame(i), gt[i])
    alike = [j for j in window if len(rs.lookalikes[j])]
    if alike and rng.random() < cfg.hard_negative_prob:
        j = int(alike[rng.integers(len(alike))])
        ab = rs.lookalikes[j][int(rng.integers(len(rs.lookalikes[j])))]
        s_x = round(_s_of(t, gt[i][2], gt[i][3]) * t.instance_size / t.exemplar_size)
        xc = _centre(ab) + rng.uniform(-8.0, 8.0, 2) * s_x / t.instance_size
        target = gt[j] if _usable(rs, _SEARCH_VISIBLE)[j] else None
        x, cls, delta, weight = _search(actor, rs.sequence.frame(j), xc, s_x, target, rng)
        _label_background(actor, cls, ab, xc, s_x)
        return z, x, cls, delta, weight
    searches = window[_usable(rs, _SEARCH_VISIBLE)[window]]
    j = int(searches[rng.integers(len(searches))])
    return (z, *_positive_search(actor, rs.sequence.frame(j), gt[j], cfg, rng))


def _label_background(actor: SiamRPNActor, cls: np.ndarray, box: Any, xc: np.ndarray, s_x: int) -> None:
    """Anchors centred on the look-alike ``box`` (image px; the crop of side ``s_x`` around ``xc``)
    that are not positives of the target become negatives (in place)."""
    t = actor.model.config.track
    k = s_x / t.instance_size
    c = t.instance_size // 2 + (_centre(box) - xc) / k
    half = np.maximum(np.asarray(box[2:], dtype=float) / k / 2, actor.model.config.anchor.stride)
    cx, cy = actor.anchor_center[0], actor.anchor_center[1]
    on = (np.abs(cx - c[0]) <= half[0]) & (np.abs(cy - c[1]) <= half[1]) & (cls != 1)
    cls[on] = 0


def _load_renders(cfg: TrackerTrainConfig) -> list[Any]:
    from pvtpp.data.renders import load_render_training_set

    renders = [r for r in load_render_training_set(cfg.renders_dir) if _usable(r, _TEMPLATE_VISIBLE).any()]
    if not renders:
        raise ValueError(f"renders_dir: {cfg.renders_dir} holds no sequence with a visible target")
    kinds = sorted({r.target_kind for r in renders})
    log.info("renders: %d sequences from %s (%s)", len(renders), cfg.renders_dir, ", ".join(kinds))
    return renders


def _sha256(path: str) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _initial_model(cfg: TrackerTrainConfig) -> Any:
    from pvtpp.models.siamrpn import PRESETS, SiamRPN

    if cfg.preset not in PRESETS:
        raise ValueError(f"train.preset: unknown preset {cfg.preset!r} (known: {', '.join(sorted(PRESETS))})")
    if not cfg.init_checkpoint:
        return SiamRPN(PRESETS[cfg.preset])
    from pvtpp.config import to_dict
    from pvtpp.trackers.siamrpn import load_project_model

    model = load_project_model(cfg.init_checkpoint)
    if to_dict(model.config) != to_dict(PRESETS[cfg.preset]):
        raise ValueError(f"init_checkpoint: {cfg.init_checkpoint} is not a {cfg.preset} network")
    log.info("fine-tuning from %s", cfg.init_checkpoint)
    return model


def save_checkpoint(path: str | Path, model: Any, extra: dict[str, Any] | None = None) -> Path:
    """Write ``{'config', 'state_dict', **extra}`` to ``path`` atomically (temp + rename)."""
    import torch

    from pvtpp.config import to_dict

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp-{os.getpid()}")
    payload = {"config": to_dict(model.config), "state_dict": model.state_dict(), **(extra or {})}
    try:
        torch.save(payload, tmp)
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def train(cfg: TrackerTrainConfig, out: str | Path, clock: Clock, progress: bool = True) -> TrainResult:
    """Train ``cfg.preset`` (from scratch, or from ``cfg.init_checkpoint``) and write the checkpoint to ``out``."""
    import torch
    from tqdm import tqdm

    from pvtpp.config import to_dict

    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model = _initial_model(cfg)
    renders = _load_renders(cfg) if cfg.source == "renders" else []
    model.train()
    actor = SiamRPNActor(model, cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    next_seed = TRAIN_SEED_BASE + cfg.seed * 100_000
    pool: deque[AerialSequence] = deque(maxlen=cfg.pool_size)
    for _ in range(cfg.pool_size):
        pool.append(generate_sequence(next_seed, cfg.sequences))
        next_seed += 1
    t0 = clock.now_s()
    losses: deque[float] = deque(maxlen=50)
    step = 0
    bar = tqdm(range(cfg.steps), desc="train", disable=not progress)
    for step in bar:
        if step and step % cfg.refresh_every == 0:
            pool.append(generate_sequence(next_seed, cfg.sequences))
            next_seed += 1
        lr = cfg.lr * min(1.0, (step + 1) / max(1, cfg.warmup_steps))
        lr *= 0.5 * (1 + math.cos(math.pi * step / cfg.steps)) * 0.98 + 0.02
        for g in opt.param_groups:
            g["lr"] = lr
        seqs = list(pool)
        samples = [
            _render_pair(rng, renders, cfg, actor)
            if renders and rng.random() < cfg.renders_fraction
            else _sample_pair(rng, seqs, cfg, actor)
            for _ in range(cfg.batch_size)
        ]
        batch = {
            "template": torch.from_numpy(np.stack([s[0] for s in samples])),
            "search": torch.from_numpy(np.stack([s[1] for s in samples])),
            "cls": torch.from_numpy(np.stack([s[2] for s in samples])),
            "delta": torch.from_numpy(np.stack([s[3] for s in samples])),
            "weight": torch.from_numpy(np.stack([s[4] for s in samples])),
        }
        loss, parts = actor.loss(batch)
        if not math.isfinite(parts["total"]):
            raise FloatingPointError(f"training diverged at step {step}: loss {parts}")
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        losses.append(parts["total"])
        bar.set_postfix(loss=f"{np.mean(losses):.3f}", cls=f"{parts['cls']:.3f}", loc=f"{parts['loc']:.3f}")
        if step % 50 == 0:
            log.info(
                "step %d lr %.2e loss %.4f (cls %.4f loc %.4f)",
                step,
                lr,
                parts["total"],
                parts["cls"],
                parts["loc"],
            )
        if cfg.stop_at_step and step + 1 >= cfg.stop_at_step:
            break
        if cfg.time_budget_s and clock.now_s() - t0 > cfg.time_budget_s:
            log.warning("time budget %.0f s reached after %d steps; saving", cfg.time_budget_s, step + 1)
            break
    elapsed = clock.now_s() - t0
    model.eval()
    final = float(np.mean(losses)) if losses else math.nan
    ckpt = save_checkpoint(
        out,
        model,
        {
            "train_config": to_dict(cfg),
            "meta": {
                "steps_done": step + 1,
                "final_loss": final,
                "elapsed_s": elapsed,
                **({"init_checkpoint_sha256": _sha256(cfg.init_checkpoint)} if cfg.init_checkpoint else {}),
            },
        },
    )
    log.info("wrote %s after %d steps (%.0f s, loss %.4f)", ckpt, step + 1, elapsed, final)
    return TrainResult(step + 1, final, elapsed, ckpt)
