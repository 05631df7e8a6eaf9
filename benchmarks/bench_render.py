"""Render frames per second of the synthetic camera, measured on the frames ``flight-sim serve`` publishes.

Each frame goes through :meth:`flight_sim.scene.world.World.capture`, the call ``serve`` makes for every
camera frame, on serve's time grid: the scenario's camera at its own resolution, the physics rate
``serve`` picks (:func:`flight_sim.serve.choose_rates`), frame ``f`` on physics step
``f * steps_per_frame`` at integer-nanosecond time, the motion-blur start pose
``camera.exposure_steps(physics_hz)`` steps earlier (none before the first step), the world seed the
scenario's. The camera flies a :class:`~flight_sim.scene.chase.ChaseCamera` instead of the
autopilot's gimbal (no JSBSim in the loop), so the target stays in view as it does in a followed
flight.

Prints a table per scenario: FPS from the median wall time of a frame (image and ground truth),
FPS_p10 from the fastest tenth of the frames (closer to an uncontended core on a shared machine),
FPS_cpu from the median process CPU time per frame (all OpenCV threads; with ``--threads 1`` it is
what one idle core would give), cpu_best_ms with ``--passes P > 1`` the mean over frames of each
frame's fastest of P renders' CPU time (what a loaded machine lets through least distorted). The ``*_ms`` columns are wall-clock medians of the stages of the same
calls (``World.render``'s ``lap`` hook: scene = the bodies placed, then the renderer's passes, then
the ground truth); ``build_s`` is the ground-texture build, which serve does before its first tick.

``--half-res-ground`` measures the renderer's optional faster ground (other pixels).
``--overlap`` renders as ``serve --render-overlap`` does: the ground pass of each frame on a second thread while the
bodies and the ground truth are computed (:meth:`World.capture`'s ``pool``, the same pixels).

    python -m benchmarks.bench_render [--frames 150] [--scenario follow-car-v0 ...] [--all] [--overlap]   (from the repository root)
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from concurrent.futures import Executor, ThreadPoolExecutor

import cv2

from flight_sim.scene.chase import ChaseCamera
from flight_sim.scene.render import PASSES
from flight_sim.scene.scenarios import SCENARIOS, get_scenario
from flight_sim.scene.world import World
from flight_sim.serve_config import DEFAULT_SCENARIO
from flight_sim.timebase import choose_rates

STAGES = ("scene", *PASSES, "gt")


def _median_ms(samples: list[float]) -> float:
    return statistics.median(samples) * 1e3


def bench(
    scenario_id: str,
    frames: int,
    passes: int = 1,
    pool: Executor | None = None,
    half_res_ground: bool = False,
) -> dict[str, float]:
    sc = get_scenario(scenario_id)
    world = World(sc, half_res_ground=half_res_ground)
    t0 = time.perf_counter()
    _ = world.renderer  # serve builds the ground texture before its first tick
    build_s = time.perf_counter() - t0
    chase = ChaseCamera(world)
    tb = choose_rates(int(sc.camera.fps))
    blur_steps = sc.camera.exposure_steps(tb.physics_hz)
    samples: dict[str, list[float]] = {k: [] for k in ("full", "cpu", *STAGES)}
    laps: list[tuple[str, float]] = []

    def lap(name: str) -> None:
        laps.append((name, time.perf_counter()))

    best_cpu = [float("inf")] * frames
    for i in [i for _ in range(passes) for i in range(frames)]:
        step = tb.frame_step(i)
        start_step = step - blur_steps
        pose = chase.pose(tb.t_ns(step) / 1e9)
        start = chase.pose(tb.t_ns(start_step) / 1e9) if start_step != step and start_step >= 0 else None
        laps.clear()
        a, ca = time.perf_counter(), time.process_time()
        if pool is None:
            world.capture(tb.t_ns(step), tb.frame_at_step(step), pose, start, lap)
        else:  # as serve renders: the ground pass on the pool's thread (no stage laps)
            world.capture(tb.t_ns(step), tb.frame_at_step(step), pose, start, pool=pool)
        b, cb = time.perf_counter(), time.process_time()
        samples["full"].append(b - a)
        samples["cpu"].append(cb - ca)
        best_cpu[i] = min(best_cpu[i], cb - ca)
        prev = a
        for name, t in laps:
            samples[name].append(t - prev)
            prev = t
    out = {k: _median_ms(v) if v else math.nan for k, v in samples.items()}
    out["fps"] = 1e3 / out["full"]
    # the fastest tenth: what an uncontended core gives (the machine is shared)
    out["fps_p10"] = 1.0 / float(sorted(samples["full"])[len(samples["full"]) // 10])
    # CPU time of the process per frame (all OpenCV threads): what a core spends, whatever else runs
    out["fps_cpu"] = 1e3 / out["cpu"]
    out["cpu_best"] = statistics.fmean(best_cpu) * 1e3
    out["build_s"] = build_s
    out["width_px"], out["height_px"] = sc.camera.width_px, sc.camera.height_px
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument(
        "--scenario", nargs="*", default=None, help=f"scenario ids (default: serve's, {DEFAULT_SCENARIO})"
    )
    parser.add_argument("--all", action="store_true", help="every registered scenario")
    parser.add_argument("--threads", type=int, default=None, help="OpenCV threads (default: OpenCV's choice)")
    parser.add_argument(
        "--passes", type=int, default=1, help="render the frames this many times (cpu_best_ms)"
    )
    parser.add_argument(
        "--overlap",
        action="store_true",
        help="render as serve does: each frame's ground pass on a second thread while the bodies and "
        "the ground truth are computed (the same pixels; the stage columns are then empty)",
    )
    parser.add_argument(
        "--half-res-ground",
        action="store_true",
        help="the renderer's faster ground (detail, clouds and modulation at half resolution: other pixels)",
    )
    args = parser.parse_args()
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    pool = ThreadPoolExecutor(max_workers=1) if args.overlap else None
    ids = SCENARIOS.ids() if args.all else (args.scenario or [DEFAULT_SCENARIO])
    how = ", the ground pass overlapped (serve's way)" if pool is not None else ""
    how += ", half-resolution ground (not the reference pixels)" if args.half_res_ground else ""
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads{how}; medians over {args.frames} frames")
    cols = ("full", "cpu", "cpu_best", *STAGES)
    head = f"{'scenario':28s} {'size':>8s} {'FPS':>6s} {'FPS_p10':>8s} {'FPS_cpu':>8s} "
    print(head + " ".join(f"{c + '_ms':>10s}" for c in cols) + f" {'build_s':>8s}")
    for sid in ids:
        r = bench(sid, args.frames, args.passes, pool, args.half_res_ground)
        size = f"{r['width_px']:.0f}x{r['height_px']:.0f}"
        line = f"{sid:28s} {size:>8s} {r['fps']:6.0f} {r['fps_p10']:8.0f} {r['fps_cpu']:8.0f} "
        print(line + " ".join(f"{r[c]:10.2f}" for c in cols) + f" {r['build_s']:8.2f}")


if __name__ == "__main__":
    main()
