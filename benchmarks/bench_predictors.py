"""Forward latency and MACs of the PVT++ predictor networks, and their cost relative to the tracker.

Measured side by side in one run, on this machine's CPU with 2 torch threads, batch 1, eval mode,
``torch.no_grad``: the median over ``--repeats`` timed calls after a warm-up. P_M is timed both
as the ``nn.Module`` and through its fused NumPy evaluation (``pvtpp.models.fused``, what the
``pvtpp-m`` predictor runs), with their ratio. Also the full ``predict`` step of the ``pvtpp-m``
predictor (history to boxes; fused path and module path) and of ``kf``. The shipped P_M, P_V
and P_MV are timed as torch modules and as their ONNX exports on ONNX Runtime (CPU provider, one
thread; ``pvtpp.predictors.onnx_runtime``), interleaved call by call. The ratio to the
tracker uses the default registered tracker's ``track`` step on a 640×480 frame when a tracker is
registered and loadable (``pvtpp list trackers``), else SiamRPN++ MobileNetV2 with random weights
(the same compute), on a random frame.

Run (from the repository root):  nice -n 10 python -m benchmarks.bench_predictors [--repeats 200] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np


def _median_ms(fn, repeats: int, warmup: int = 10) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def _paired_median_ms(fn_a, fn_b, repeats: int, no_grad: bool = False) -> tuple[float, float]:
    """Medians of ``fn_a`` and ``fn_b`` timed alternately (the same load conditions for both)."""
    import contextlib

    import torch

    ctx = torch.no_grad() if no_grad else contextlib.nullcontext()
    with ctx:
        for _ in range(20):
            fn_a()
            fn_b()
        ta, tb = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn_a()
            t1 = time.perf_counter()
            fn_b()
            t2 = time.perf_counter()
            ta.append(t1 - t0)
            tb.append(t2 - t1)
    return 1000.0 * statistics.median(ta), 1000.0 * statistics.median(tb)


def _tracker_step_ms(repeats: int, threads: int) -> tuple[str, float] | None:
    import torch

    from pvtpp.registries import TRACKERS

    # the default tracker; SiamRPN++ MobileNetV2 (random weights time the same) if it cannot load
    for tid in ("default", "siamrpn-mobilev2-v1"):
        if tid in TRACKERS:
            try:
                tracker = TRACKERS.load(tid)()
            except Exception as exc:  # a tracker that cannot be built here (e.g. missing weights)
                print(f"# tracker {tid!r} not usable here: {exc}")
                continue
            from pvtpp.types import Box

            rng = np.random.default_rng(0)
            frame = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
            tracker.init(frame, Box(300, 220, 40, 40))
            torch.set_num_threads(threads)
            return tid, _median_ms(
                lambda tracker=tracker, frame=frame: tracker.track(frame), max(10, repeats // 10), warmup=3
            )
    return None


def main(argv: list[str] | None = None) -> int:
    import torch

    from pvtpp import load_predictor
    from pvtpp.models.fused import FusedMotionNet
    from pvtpp.models.predictors import JointPredictorNet, MotionPredictorNet, VisualPredictorNet, count_macs
    from pvtpp.types import Box, TrackResult

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    m_in = torch.randn(1, 3, 8)
    z, x = torch.randn(1, 256, 7, 7), torch.randn(1, 3, 256, 31, 31)
    nets = {
        "P_M (motion)": (MotionPredictorNet().eval(), (m_in,)),
        "P_V (visual)": (VisualPredictorNet().eval(), (z, x)),
        "P_MV (joint)": (JointPredictorNet().eval(), (m_in, z, x)),
        # the shipped P_V / P_MV sizes (dwconv_hd 32, N = 12)
        "P_V, hd 32, N 12": (VisualPredictorNet(dwconv_hd=32, num_output=12).eval(), (z, x)),
        "P_MV, hd 32, N 12": (JointPredictorNet(dwconv_hd=32, num_output=12).eval(), (m_in, z, x)),
    }
    rows = []
    for name, (net, inputs) in nets.items():
        with torch.no_grad():
            ms = _median_ms(lambda net=net, inputs=inputs: net(*inputs), args.repeats)
        rows.append((name, count_macs(net, *inputs), ms))
    # P_M: the module and the fused NumPy evaluation of the same weights, interleaved call by call
    pm_net = nets["P_M (motion)"][0]
    fused = FusedMotionNet.from_module(pm_net)
    m_np = m_in[0].numpy()
    module_ms, fused_ms = _paired_median_ms(
        lambda: pm_net(m_in), lambda: fused(m_np), args.repeats * 5, no_grad=True
    )
    rows.insert(1, ("P_M, fused NumPy path", count_macs(pm_net, m_in), fused_ms))

    # the shipped P_M / P_V / P_MV: the torch module and its ONNX export on ONNX Runtime (CPU
    # provider, one thread), interleaved call by call on the same inputs
    from pvtpp.predictors.onnx_runtime import DEFAULT_EXPORTS, GRAPH_INPUTS, OnnxPredictorNetwork

    onnx_rows = []
    for kind, pid in (("motion", "pvtpp-m"), ("visual", "pvtpp-v"), ("joint", "pvtpp-mv")):
        module = load_predictor(pid).network
        onnx_net = OnnxPredictorNetwork(DEFAULT_EXPORTS[kind])
        torch_in = {"motion": m_in, "template": z, "search": x}
        args_t = tuple(torch_in[n] for n in GRAPH_INPUTS[kind])
        feeds = {n: torch_in[n].numpy() for n in GRAPH_INPUTS[kind]}
        t_ms, o_ms = _paired_median_ms(
            lambda module=module, args_t=args_t: module(*args_t),
            lambda onnx_net=onnx_net, feeds=feeds: onnx_net.run(feeds),
            args.repeats,
            no_grad=True,
        )
        onnx_rows.append((pid, t_ms, o_ms))

    steps = {}
    for pid, kwargs in (("pvtpp-m", {}), ("pvtpp-m, module path", {"fast_path": False}), ("kf", {})):
        pred = load_predictor(pid.split(",")[0], **kwargs)
        pred.reset(Box(100, 100, 40, 30), 0, (640, 480))
        state = {"f": 0}

        def one(pred=pred, state=state):
            state["f"] += 1
            f = state["f"]
            pred.update(TrackResult(f, Box(100 + 2 * f % 300, 100, 40, 30), 1.0, f / 30, f / 30))
            pred.predict([f + 1, f + 2, f + 3])

        steps[pid] = _median_ms(one, args.repeats)
    tracker = _tracker_step_ms(args.repeats, args.threads)

    print(f"threads={args.threads}, batch 1, median of {args.repeats} calls")
    print(
        f"P_M module {module_ms * 1000:.1f} us vs fused {fused_ms * 1000:.1f} us "
        f"(median of {args.repeats * 5} interleaved pairs): {module_ms / fused_ms:.1f}x faster"
    )
    t_ms = f" ({tracker[0]}: {tracker[1]:.1f} ms per track step)" if tracker else ""
    print(f"| network | MACs | forward (ms) | share of the tracker step{t_ms} |")
    print("|---|---|---|---|")
    for name, macs, ms in rows:
        share = f"{100 * ms / tracker[1]:.2f} %" if tracker else "no tracker registered"
        print(f"| {name} | {macs / 1e6:.3f} M | {ms:.3f} | {share} |")
    print()
    print(
        f"| shipped network | torch module (ms, {args.threads} threads) | ONNX Runtime (ms, CPU, 1 thread) | ratio |"
    )
    print("|---|---|---|---|")
    for pid, t_ms, o_ms in onnx_rows:
        print(f"| {pid} | {t_ms:.3f} | {o_ms:.3f} | {o_ms / t_ms:.2f} |")
    print()
    print("| predictor step (update + predict 3 offsets) | ms | ratio to tracker step |")
    print("|---|---|---|")
    for pid, ms in steps.items():
        ratio = (
            f"{100 * ms / tracker[1]:.2f} % of {tracker[0]} ({tracker[1]:.1f} ms)"
            if tracker
            else "no tracker registered"
        )
        print(f"| {pid} | {ms:.3f} | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
