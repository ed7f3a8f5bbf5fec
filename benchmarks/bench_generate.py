"""Seconds per scene of `binsim generate`, split into physics, rendering and writing.

Usage: python benchmarks/bench_generate.py [--scenes 5] [--part conrod] [--count 30] [--cores 1]

Runs the real pipeline (pybullet drop, Open3D ray cast, HDF5 shards + final file)
at the default 1280x1024 camera, pinned to ``--cores`` CPUs. As a baseline it
also times the per-part "alone" pixel counts done the straightforward way (a
full-image ray cast per part) against the windowed casts binsim uses.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=5)
    ap.add_argument("--part", default="conrod")
    ap.add_argument("--count", type=int, default=30, help="parts per scene")
    ap.add_argument("--cores", type=int, default=1, help="CPUs to pin to (0 = no pinning)")
    ap.add_argument("--sets", nargs="*", default=[], help="extra config overrides key=value")
    args = ap.parse_args(argv)
    if args.cores:
        os.sched_setaffinity(0, set(range(args.cores)))

    import open3d as o3d

    from binsim import camera as cam
    from binsim import config
    from binsim.dataset import DatasetWriter
    from binsim.generate import make_scene, make_setup
    from binsim.objects import load_object

    cfg = config.resolve(None, [f"count=[{args.count}, {args.count}]", *args.sets])
    model = load_object(args.part, n_points=cfg["model_points"])
    setup = make_setup(cfg, [model])
    totals = {"physics": 0.0, "render": 0.0, "write": 0.0}
    poses = []  # of each scene's parts, for the sensor timings
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.h5"
        with DatasetWriter(out, cfg, [model], args.scenes) as writer:
            for i in range(args.scenes):
                scene, t = make_scene(setup, i)
                poses.append(scene.gt_T_world_object)
                t0 = time.perf_counter()
                writer.write(scene)
                totals["write"] += time.perf_counter() - t0
                for k in ("physics", "render"):
                    totals[k] += t[k]
            t0 = time.perf_counter()
            writer.finish()
            totals["write"] += time.perf_counter() - t0
        size = out.stat().st_size / args.scenes / 1e6
    n = args.scenes
    total = sum(totals.values()) / n
    print(f"{args.part} x{args.count}, {cfg['camera']['width']}x{cfg['camera']['height']}, "
          f"{n} scenes, {args.cores or os.cpu_count()} core(s)")
    for k, v in totals.items():
        print(f"  {k:<8} {v / n:6.3f} s/scene")
    print(f"  {'total':<8} {total:6.3f} s/scene   (target 1.0; {size:.1f} MB/scene)")

    # Baseline vs binsim for px_all: a full-image cast per part vs casts only where it may hide.
    T_cw = np.linalg.inv(setup.camera.T_world_camera)
    parts = [cam._in_camera(model.mesh, T_cw @ T) for T in scene.gt_T_world_object]
    clean = cam.render(setup.camera, [model.mesh] * len(parts), scene.gt_T_world_object, setup.static)
    t0 = time.perf_counter()
    fast = cam.alone_pixel_counts(setup.camera, parts, clean.depth, clean.instance, clean.px_visib)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    rays = o3d.core.Tensor(cam.pixel_rays(setup.camera))
    full = np.array([cam._tensor_scene([p]).test_occlusions(rays).numpy().sum() for p in parts])
    t_full = time.perf_counter() - t0
    assert np.array_equal(full, fast), "the fast px_all disagrees with full-image casts"
    print(f"  px_all   full-image casts {t_full:.3f} s, binsim {t_fast:.3f} s, speed-up {t_full / t_fast:.1f}x")

    # Extra render time of each sensor preset over `ideal`: the clean cast of every scene, then each preset.
    from binsim import presets, sensors

    sensor_cost = {name: 0.0 for name in presets.builtin_names()}
    t_cast = 0.0
    for i, T in enumerate(poses):
        t0 = time.perf_counter()
        frame = cam.render(setup.camera, [model.mesh] * len(T), T, setup.static)
        t_cast += time.perf_counter() - t0
        for name in sensor_cost:
            preset = presets.resolve(name)
            t0 = time.perf_counter()
            sensors.apply(preset, frame, setup.camera, np.random.default_rng(i))
            sensor_cost[name] += time.perf_counter() - t0
    base = (t_cast + sensor_cost["ideal"]) / n
    print(f"  sensor   clean render {base:.3f} s/scene; extra per preset (s/scene, render time ratio):")
    for name, t in sensor_cost.items():
        extra = (t - sensor_cost["ideal"]) / n
        print(f"           {name:<15} +{extra:6.3f}  x{(base + extra) / base:.2f}")

if __name__ == "__main__":
    main()
