"""Accuracy of the predictors under e-LAE with the ground-truth-plus-noise tracker.

Uses the project's benchmark: held-out sequences of ``pvtpp.data.synthetic`` (seed 2027; the
shipped predictors were trained on seed 1), the ``gt-noise`` oracle tracker (default noise:
centre 0.03, size 0.03, drift 0.01; per-sequence seeds), the online any-speed runner
(``pvtpp.bench.runner``: newest frame when free, the predictor on the same serial timeline with
the profile's 5 ms predictor step, forecasts stamped when it ends) on the Jetson Xavier latency
profiles (``xavier-siamrpn-mobile-v1`` ~45 ms, ``xavier-siammask-v1`` ~71 ms,
``xavier-siamrpn-r50-v1`` ~166 ms per frame, 5 % jitter), and the e-LAE pairing and metrics
(``pvtpp.bench.evaluate``: σ ∈ {0, 0.02, …, 1.0}, mAUC / mDP the means over σ).

The gt-noise tracker has no search region, so the dual KF's pre-forecaster cannot help it here
(``pvt-dual-kf`` scores as ``kf``), and no features, so the visual predictors (``pvtpp-v``,
``pvtpp-mv``) need a real tracker: ``--tracker default`` runs the default tracker
(``siamrpn-tiny-v1``) on the rendered frames of the same held-out sequences instead (slow on a CPU:
use fewer ``--sequences``).

Run (from the repository root):  nice -n 10 python -m benchmarks.accuracy_predictors
        [--sequences 40] [--frames 300] [--seed 2027] [--checkpoint NAME=PATH ...] [--only NAME ...]
        [--tracker gt-noise|default] [--visual]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

WEIGHTS = Path(__file__).resolve().parent.parent / "pvtpp" / "predictors" / "weights"
PROFILES = ["xavier-siamrpn-mobile-v1", "xavier-siammask-v1", "xavier-siamrpn-r50-v1"]


def _factory(spec: str):
    """A predictor factory ``fps -> Predictor`` for a registry id or a checkpoint path (None: none)."""
    if spec == "none":
        return None
    from pvtpp import load_predictor

    return lambda fps: load_predictor(spec, fps=fps)


def predictors(weights: Path, visual: bool = False) -> dict[str, str]:
    table = {name: name for name in ("none", "kf", "pvt-dual-kf", "kf-learned", "pvtpp-m")}
    raw = weights / "pvtpp_m_raw.pt"
    if raw.exists():
        table["pvtpp-m, raw motion (ablation)"] = str(raw)
    if visual:
        table["pvtpp-v"] = "pvtpp-v"
        table["pvtpp-mv"] = "pvtpp-mv"
    return table


def score(
    dataset, predictor_spec: str, profile_id: str, seed: int, tracker: str = "gt-noise"
) -> tuple[float, float]:
    from pvtpp.bench.evaluate import evaluate_raw
    from pvtpp.bench.latency import resolve_profile
    from pvtpp.bench.runner import EmulatedTiming, OnlineRunner, RunConfig, run_dataset, tracker_factory_for

    name = f"{tracker}+{predictor_spec}@{profile_id}"
    runner = OnlineRunner(
        tracker_factory_for(tracker),
        EmulatedTiming(resolve_profile(profile_id)),
        _factory(predictor_spec),
        RunConfig(seed=seed, max_forecast_frames=12),
        name=name,
    )
    raws = run_dataset(runner, dataset, progress=False)
    summary = evaluate_raw(dataset, name, raws).summary()
    return summary["mAUC"], summary["mDP"]


def main(argv: list[str] | None = None) -> int:
    import torch
    from tqdm import tqdm

    from pvtpp.data.synthetic import make_synthetic

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=40)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seed", type=int, default=2027, help="held-out synthetic seed (training uses 1)")
    ap.add_argument("--profiles", nargs="+", default=PROFILES)
    ap.add_argument("--weights", type=Path, default=WEIGHTS)
    ap.add_argument("--checkpoint", action="append", default=[], metavar="NAME=PATH", help="also evaluate")
    ap.add_argument("--only", nargs="*", help="evaluate only these rows")
    ap.add_argument("--tracker", default="gt-noise", help="tracker registry id (gt-noise, default, ...)")
    ap.add_argument("--visual", action="store_true", help="add pvtpp-v and pvtpp-mv (need a feature tracker)")
    args = ap.parse_args(argv)
    if args.visual and args.tracker.startswith("gt-noise"):
        ap.error("--visual needs a tracker that provides features (e.g. --tracker default)")
    torch.set_num_threads(1)
    dataset = make_synthetic(n_sequences=args.sequences, n_frames=args.frames, seed=args.seed)
    table = predictors(args.weights, args.visual)
    for item in args.checkpoint:
        label, _, path = item.partition("=")
        table[label] = path
    if args.only:
        table = {k: v for k, v in table.items() if k in args.only}
    results = {}
    for label, spec in tqdm(table.items(), desc="predictors"):
        results[label] = [score(dataset, spec, p, args.seed, args.tracker) for p in args.profiles]
    print(
        f"held-out pvtpp.data.synthetic: {args.sequences} sequences x {args.frames} frames, seed {args.seed},"
        f" tracker {args.tracker}"
    )
    print("| predictor | " + " | ".join(f"{p} mAUC | mDP" for p in args.profiles) + " |")
    print("|---" * (1 + 2 * len(args.profiles)) + "|")
    for label, row in results.items():
        print(f"| {label} | " + " | ".join(f"{a:.3f} | {d:.3f}" for a, d in row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
