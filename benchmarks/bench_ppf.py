"""Seconds per scene and per training of the native PPF against OpenCV's, side by side on the same scenes, one core.

Usage: python benchmarks/bench_ppf.py [--parts conrod brake_disc pipe crankshaft] [--scenes 10]
                                      [--data-dir datasets]

For each part, three estimators run one after the other on the same cropped
scenes, in one process with Open3D and OpenCV on one thread:

- ``ppf``: the native PPF at the part's thesis settings (tables 4.1 and 4.2, ICP = False),
- ``ppf (Drost)``: the same with every extension and postprocessing step off,
  the algorithm ``ppf-opencv`` implements, at equal settings,
- ``ppf-opencv``: OpenCV's Drost PPF at the same settings (the baseline).

Times include each estimator's preprocessing (normals, subsampling) and
postprocessing. Datasets are ``<data-dir>/<part>.h5`` (the reference study's,
made by ``./dev.sh study``); a missing one is generated with 50 scenes, seed 0.
Prints min/median/max seconds per scene, training seconds, and the baseline's
median divided by each native variant's.
"""

import argparse
import time
from pathlib import Path

import numpy as np

DROST = dict(diameter_pairing=False, neighbour_bins=False, vote_flags=False, icp=False, rescore=False,
             filter=False, symmetric_clustering=False, suppress_duplicates=False)


def _dataset(part, data_dir):
    from binsim import config
    from binsim.generate import generate, make_setup
    from binsim.objects import load_object

    path = Path(data_dir) / f"{part}.h5"
    if not path.exists():
        cfg = config.resolve(None, [])
        setup = make_setup(cfg, [load_object(part, n_points=cfg["model_points"])])
        path.parent.mkdir(parents=True, exist_ok=True)
        generate(setup, path, 50, workers=1)
    return path


def _variants(part):
    from evaluate.estimators import estimator_params

    thesis = estimator_params("ppf", part)
    return [("ppf", "ppf", thesis), ("ppf (Drost)", "ppf", {**thesis, **DROST}),
            ("ppf-opencv", "ppf-opencv", estimator_params("ppf-opencv", part))]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="+", default=["conrod", "brake_disc", "pipe", "crankshaft"])
    ap.add_argument("--scenes", type=int, default=10, help="first N scenes of each dataset")
    ap.add_argument("--data-dir", default="datasets")
    args = ap.parse_args(argv)

    import cv2
    import open3d as o3d

    from binsim import dataset
    from evaluate.estimators import make
    from evaluate.estimators.preprocess import crop_scene

    o3d.utility.set_max_threads(1)
    cv2.setNumThreads(1)
    rows = []
    for part in args.parts:
        with dataset.open(_dataset(part, args.data_dir)) as ds:
            scenes = [crop_scene(ds[i], ds.config) for i in range(min(args.scenes, len(ds)))]
            model = ds.objects[part]
        fitted = []
        for label, name, params in _variants(part):
            make(name, **params).fit(model)  # the first fit compiles (or loads) the numba kernels
            t0 = time.perf_counter()
            est = make(name, **params).fit(model)
            fitted.append((label, est, time.perf_counter() - t0))
        times = {label: [] for label, _, _ in fitted}
        for scene in scenes:  # estimators alternate per scene, so a slow spell of the machine hits all alike
            for label, est, _ in fitted:
                t0 = time.perf_counter()
                est.estimate(scene)
                times[label].append(time.perf_counter() - t0)
        base = np.median(times["ppf-opencv"])
        for label, _, fit in fitted:
            t = np.array(times[label])
            rows.append((part, label, fit, t.min(), np.median(t), t.max(), base / np.median(t)))
            print(f"{part:11s} {label:12s} train {fit:6.2f} s | per scene min {t.min():6.2f} median "
                  f"{np.median(t):6.2f} max {t.max():6.2f} s | opencv / this {base / np.median(t):5.2f}x",
                  flush=True)
    print("\n| part | estimator | training s | s/scene min | median | max | ppf-opencv median / this |")
    print("|---|---|---|---|---|---|---|")
    for part, label, fit, lo, med, hi, ratio in rows:
        print(f"| {part} | {label} | {fit:.2f} | {lo:.2f} | {med:.2f} | {hi:.2f} | {ratio:.1f}x |")


if __name__ == "__main__":
    main()
