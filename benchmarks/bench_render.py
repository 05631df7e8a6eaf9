"""Render frames per second of the synthetic camera at the scenario's resolution (default 640x480).

Runs a chase camera along each scenario and times, per frame, the full ``World.render`` (image + ground
truth) and its stages, side by side in one run. Prints a table of medians (FPS from the median frame
time) plus FPS_p10, from the fastest tenth of the frames (closer to an uncontended core on a shared
machine) and FPS_cpu, from the process CPU time per frame (all OpenCV threads; with ``--threads 1`` it
is what one idle core would give, and it barely moves when other jobs share the machine). ``*_ms``
columns are wall-clock medians; ground..gt are the stages of the same frames, rendered again one
stage at a time.

    python -m benchmarks.bench_render [--frames 150] [--scenario follow-car-v0 ...]   (from the repository root)
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2

from flight_sim.scene.chase import ChaseCamera
from flight_sim.scene.scenarios import SCENARIOS, get_scenario
from flight_sim.scene.world import World


def _median_ms(samples: list[float]) -> float:
    return statistics.median(samples) * 1e3


def bench(scenario_id: str, frames: int) -> dict[str, float]:
    sc = get_scenario(scenario_id)
    world = World(sc)
    chase = ChaseCamera(world)
    t0 = time.perf_counter()
    world.render(chase.pose(0.0), 0.0)  # builds the ground texture
    build_s = time.perf_counter() - t0
    r = world.renderer
    stages: dict[str, list[float]] = {
        k: [] for k in ("full", "cpu", "ground", "bodies", "shadows", "post", "gt")
    }
    dt = 1.0 / sc.camera.fps
    for i in range(frames):
        t = i * dt
        pose = chase.pose(t)
        start = chase.pose(t - sc.camera.exposure_s)
        a, ca = time.perf_counter(), time.process_time()
        world.render(pose, t, i, start)
        b, cb = time.perf_counter(), time.process_time()
        stages["full"].append(b - a)
        stages["cpu"].append(cb - ca)
        # the same frame again, stage by stage
        target, others = world.bodies(t)
        bodies = [target, *others]
        a = time.perf_counter()
        img = r._draw_ground(pose, t)
        b = time.perf_counter()
        r._shadows(img, pose, bodies)
        c = time.perf_counter()
        r._draw_bodies(img, pose, bodies)
        d = time.perf_counter()
        r.post(img, pose, t, start)
        e = time.perf_counter()
        world.ground_truth(pose, t, i)
        f = time.perf_counter()
        stages["ground"].append(b - a)
        stages["shadows"].append(c - b)
        stages["bodies"].append(d - c)
        stages["post"].append(e - d)
        stages["gt"].append(f - e)
    out = {k: _median_ms(v) for k, v in stages.items()}
    out["fps"] = 1e3 / out["full"]
    # the fastest tenth: what an uncontended core gives (the machine is shared)
    out["fps_p10"] = 1.0 / float(sorted(stages["full"])[len(stages["full"]) // 10])
    # CPU time of the process per frame (all OpenCV threads): what a core spends, whatever else runs
    out["fps_cpu"] = 1e3 / out["cpu"]
    out["build_s"] = build_s
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--scenario", nargs="*", default=None, help="scenario ids (default: all)")
    parser.add_argument("--threads", type=int, default=None, help="OpenCV threads (default: OpenCV's choice)")
    args = parser.parse_args()
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    ids = args.scenario or SCENARIOS.ids()
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads; medians over {args.frames} frames")
    cols = ("full", "cpu", "ground", "shadows", "bodies", "post", "gt")
    head = f"{'scenario':28s} {'FPS':>6s} {'FPS_p10':>8s} {'FPS_cpu':>8s} "
    print(head + " ".join(f"{c + '_ms':>10s}" for c in cols) + f" {'build_s':>8s}")
    for sid in ids:
        r = bench(sid, args.frames)
        line = f"{sid:28s} {r['fps']:6.0f} {r['fps_p10']:8.0f} {r['fps_cpu']:8.0f} "
        print(line + " ".join(f"{r[c]:10.2f}" for c in cols) + f" {r['build_s']:8.2f}")


if __name__ == "__main__":
    main()
