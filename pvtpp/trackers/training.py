"""Training of SiamRPN++-style trackers on synthetic aerial sequences (the project's default).

The model-specific part (:class:`SiamRPNActor`: anchor targets and the RPN loss, as pysot's
``AnchorTarget`` / ``select_cross_entropy_loss`` / ``weight_l1_loss``) is kept apart from the loop
(:func:`train`). Pairs are cropped exactly as the tracker crops (:func:`get_subwindow`), with the
search centre shifted and its scale jittered. Checkpoints carry the model config and are written
atomically (temp file + rename).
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

__all__ = ["SiamRPNActor", "TrackerTrainConfig", "TrainResult", "save_checkpoint", "train"]

log = logging.getLogger(__name__)

#: training sequences use seeds from here upwards; evaluation uses small seeds (held out)
TRAIN_SEED_BASE = 1_000_000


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


def _sample_pair(
    rng: np.random.Generator, pool: list[AerialSequence], cfg: TrackerTrainConfig, actor: SiamRPNActor
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    from pvtpp.trackers.siamrpn import get_subwindow

    t = actor.model.config.track
    seq = pool[int(rng.integers(len(pool)))]
    n = len(seq)
    i = int(rng.integers(n))
    j = int(np.clip(i + rng.integers(-cfg.max_gap_frames, cfg.max_gap_frames + 1), 0, n - 1))
    zb, xb = seq.boxes[i], seq.boxes[j]

    def s_of(w: float, h: float) -> float:
        p = t.context_amount * (w + h)
        return math.sqrt((w + p) * (h + p))

    frame_z = seq.frames[i]
    avg = np.mean(frame_z, axis=(0, 1))
    zc = np.array([zb.x_px + (zb.w_px - 1) / 2, zb.y_px + (zb.h_px - 1) / 2])
    z = get_subwindow(frame_z, zc, t.exemplar_size, round(s_of(zb.w_px, zb.h_px)), avg)[0]
    negative = rng.random() < cfg.neg_prob
    if negative:
        other = pool[int(rng.integers(len(pool)))]
        frame_x = other.frames[int(rng.integers(len(other)))]
        h, w = frame_x.shape[:2]
        xc = rng.uniform([w * 0.2, h * 0.2], [w * 0.8, h * 0.8])
        s_x = s_of(zb.w_px, zb.h_px) * t.instance_size / t.exemplar_size
        x = get_subwindow(frame_x, xc, t.instance_size, round(s_x), np.mean(frame_x, axis=(0, 1)))[0]
        cls, delta, weight = actor.targets(None, rng)
        return z, x, cls, delta, weight
    frame_x = seq.frames[j]
    scale = math.exp(rng.uniform(-cfg.scale_jitter, cfg.scale_jitter))
    s_x = round(s_of(xb.w_px, xb.h_px) * t.instance_size / t.exemplar_size * scale)
    k = s_x / t.instance_size  # image px per crop px
    shift = rng.uniform(-cfg.shift_px, cfg.shift_px, 2) * k
    gt_c = np.array([xb.x_px + (xb.w_px - 1) / 2, xb.y_px + (xb.h_px - 1) / 2])
    xc = gt_c + shift
    x = get_subwindow(frame_x, xc, t.instance_size, s_x, np.mean(frame_x, axis=(0, 1)))[0]
    centre = t.instance_size // 2
    box = np.array([centre + (gt_c[0] - xc[0]) / k, centre + (gt_c[1] - xc[1]) / k, xb.w_px / k, xb.h_px / k])
    cls, delta, weight = actor.targets(box, rng)
    return z, x, cls, delta, weight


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
    """Train ``cfg.preset`` from scratch and write the checkpoint to ``out``."""
    import torch
    from tqdm import tqdm

    from pvtpp.config import to_dict
    from pvtpp.models.siamrpn import PRESETS, SiamRPN

    if cfg.preset not in PRESETS:
        raise ValueError(f"train.preset: unknown preset {cfg.preset!r} (known: {', '.join(sorted(PRESETS))})")
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model = SiamRPN(PRESETS[cfg.preset])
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
        samples = [_sample_pair(rng, list(pool), cfg, actor) for _ in range(cfg.batch_size)]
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
            "meta": {"steps_done": step + 1, "final_loss": final, "elapsed_s": elapsed},
        },
    )
    log.info("wrote %s after %d steps (%.0f s, loss %.4f)", ckpt, step + 1, elapsed, final)
    return TrainResult(step + 1, final, elapsed, ckpt)
