"""Benchmark: scoring bin-picking scenes, vectorised vs a per-symmetry loop, and ``bench score`` vs an older revision.

Each scene has 30 instances of a pipe (continuous rotational symmetry plus a flip:
630 transforms at the default step) in a 480 x 400 mm bin and 45 hypotheses (30 near
instances, 15 false positives). The baseline computes the symmetry-aware errors the
straightforward way, one pair and one symmetry at a time (the loops of
tests/bop_reference.py, which follow bop_toolkit), with the same pair pruning for
MSSD; the thesis cost matrix is the same code in both. Run from the
repository root:

    python benchmarks/bench_evaluate.py [--scenes 50] [--points 1000] [--baseline-scenes 5]

The loop baseline takes seconds per scene, so by default it runs on 5 scenes and is
scaled to --scenes; the vectorised timings are the best of --repeat runs. The cost
matrix is the same code on both sides; it is timed on its own in each.

With ``--csv-rows N --baseline REV`` it times instead what ``bench score`` does with a
results CSV of N rows (reading it, scoring every scene, summarising) on a generated
dataset of --csv-scenes conrod scenes, with this tree and with git revision REV (its
evaluate/ and binsim/ from ``git archive``), each in a fresh process, side by side:

    python benchmarks/bench_evaluate.py --csv-rows 100000 --baseline 006e3b0
"""

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from evaluate.matching import cost_matrix
from evaluate.metrics import mssd_batch, re_te_sym_batch
from evaluate.recall import evaluate_scene
from evaluate.symmetry import symmetry_transforms

PIPE = {"discrete": [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]],
        "continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}


def pipe_points(rng, n, radius=20.0, half_height=40.0):
    """Points on the side and the end caps of a closed cylinder about z [mm]."""
    side = rng.random(n) < 0.8
    a = rng.uniform(0, 2 * np.pi, n)
    r = np.where(side, radius, radius * np.sqrt(rng.random(n)))
    z = np.where(side, rng.uniform(-half_height, half_height, n), rng.choice([-half_height, half_height], n))
    return np.c_[r * np.cos(a), r * np.sin(a), z]


def make_scene(rng, n_inst=30, n_hyp=45):
    """GT on a jittered 6 x 5 grid (80 mm pitch), hypotheses near instances or anywhere in the bin."""
    gx, gy = np.meshgrid(np.arange(6) * 80.0 - 200, np.arange(5) * 80.0 - 160)
    t_gt = np.c_[gx.ravel(), gy.ravel(), rng.uniform(700, 780, n_inst)] + rng.normal(0, 8, (n_inst, 3)) * [1, 1, 0]
    R_gt = Rotation.random(n_inst, random_state=rng.integers(1 << 31)).as_matrix()
    near = 30
    pick = rng.permutation(n_inst)[:near]
    spread = np.where(rng.random(near) < 0.7, 0.05, 0.4)  # most good, some rough
    jitter = Rotation.from_rotvec(rng.normal(size=(near, 3)) * spread[:, None]).as_matrix()
    R_est = np.concatenate([R_gt[pick] @ jitter,
                            Rotation.random(n_hyp - near, random_state=rng.integers(1 << 31)).as_matrix()])
    t_est = np.concatenate([t_gt[pick] + rng.normal(size=(near, 3)) * 100 * spread[:, None],
                            np.c_[rng.uniform(-240, 240, (n_hyp - near, 2)), rng.uniform(700, 780, n_hyp - near)]])
    return R_est, t_est, rng.random(n_hyp), R_gt, t_gt, rng.uniform(0, 1, n_inst)


def loop_errors(bop, R_est, t_est, R_gt, t_gt, pts, syms, mssd_max):
    """te, re, mssd (h, k) by loops over pairs and symmetries; MSSD only where the posed centroids are close."""
    ref_syms = [{"R": T[:3, :3], "t": T[:3, 3].reshape(3, 1)} for T in syms]
    centre = pts.mean(axis=0)
    drift = np.linalg.norm(syms[:, :3, :3] @ centre + syms[:, :3, 3] - centre, axis=1).max()
    h, k = len(R_est), len(R_gt)
    te, re, mssd = np.empty((h, k)), np.empty((h, k)), np.full((h, k), np.inf)
    for i in range(h):
        for j in range(k):
            re[i, j], te[i, j] = bop.re_te_sym(R_est[i], t_est[i], R_gt[j], t_gt[j], ref_syms)
            gap = np.linalg.norm(R_est[i] @ centre + t_est[i] - R_gt[j] @ centre - t_gt[j])
            if gap - drift < mssd_max:
                value = bop.mssd(R_est[i], t_est[i], R_gt[j], t_gt[j], pts, ref_syms)
                mssd[i, j] = value if value < mssd_max else np.inf
    return te, re, mssd


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "unknown CPU"


ROOT = Path(__file__).resolve().parents[1]
# Run in a fresh process by csv_benchmark: the CPU time of reading a CSV and of scoring it, as bench
# score does (imports excluded; the scoring reads the CSV again). CPU time, not wall time: the
# machine is shared, and one process is timed at a time.
_SCORE = """
import sys, time
from evaluate import bench
from evaluate.results import read_hypotheses
t0 = time.process_time()
hyps = read_hypotheses(sys.argv[2], {"conrod": 1}, None)
t1 = time.process_time()
s = bench.score_results(sys.argv[1], {"x": sys.argv[2]})["variants"]["x"]["objects"]["conrod"]
t2 = time.process_time()
print(t1 - t0, t2 - t1, s["total"], s["ar_mssd"], s.get("ar", float("nan")))
"""


def make_csv_case(folder, n_scenes, n_rows, seed=0):
    """A dataset of conrod piles and a CSV of ``n_rows`` hypotheses spread over its scenes: a tenth near
    the instances (up to 0.3 rad, 20 mm off), the rest anywhere in the bin."""
    from binsim import dataset
    from binsim.generate import generate, prepare
    from evaluate import results

    data = Path(folder) / "conrod.h5"
    generate(prepare(["conrod"], sets=["camera.width=640", "camera.height=512", "camera.fx=825", "camera.fy=825",
                                       "camera.cx=319.5", "camera.cy=255.5", "count=[12, 12]"], seed=seed),
             data, n_scenes)
    rng = np.random.default_rng(seed)
    rows = []
    with dataset.open(data) as d:
        per = n_rows // len(d)
        for i in range(len(d)):
            gt = d[i].gt_T_camera_object
            for j in range(per):
                T = gt[j % len(gt)].copy()
                if j % 10:
                    T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
                    T[:3, 3] += np.r_[rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.05, 0.05)]
                else:
                    T[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(rng.normal(size=3) * 0.1).as_matrix()
                    T[:3, 3] += rng.normal(size=3) * 0.007
                rows.append({"scene_id": i, "im_id": 0, "obj_id": 1, "score": float(rng.random()), "T": T,
                             "time": 1.0})
    csv = Path(folder) / "x_conrod-test.csv"
    results.write_bop_csv(csv, rows)
    return data, csv


def csv_benchmark(args):
    """``bench score``'s work on one CSV with this tree and with ``args.baseline``, in fresh processes."""
    with tempfile.TemporaryDirectory() as tmp:
        data, csv = make_csv_case(tmp, args.csv_scenes, args.csv_rows)
        base = Path(tmp) / "baseline"
        base.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline, "evaluate", "binsim"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
        figures = {}
        for label, tree in (("this tree", ROOT), (f"baseline {args.baseline}", base)):
            env = {**os.environ, "PYTHONPATH": str(tree)}
            out = subprocess.run([sys.executable, "-c", _SCORE, str(data), str(csv)], env=env, cwd=tmp,
                                 capture_output=True, text=True, check=True).stdout.split()
            figures[label] = [float(x) for x in out]
    print(f"bench score: {args.csv_rows} rows on {args.csv_scenes} scenes of 12 conrods (640 x 512), "
          f"one process; machine: {cpu_name()}, {os.cpu_count()} cores")
    (new, a), (old, b) = figures.items()
    print(f"{'':28s}{new:>14s}{old:>22s}{'ratio':>9s}")
    for label, i in (("read the CSV [CPU s]", 0), ("read and score it [CPU s]", 1)):
        print(f"{label:28s}{a[i]:14.1f}{b[i]:22.1f}{b[i] / a[i]:8.1f}x")
    print(f"total recall {a[2]:.4f} / {b[2]:.4f}, AR_MSSD {a[3]:.4f} / {b[3]:.4f} (vertices / sampled points), "
          f"BOP AR {a[4]:.4f}")
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--points", type=int, default=1000, help="model points")
    parser.add_argument("--baseline-scenes", type=int, default=5,
                        help="scenes for the (slow) loop baseline, scaled to --scenes")
    parser.add_argument("--repeat", type=int, default=3, help="vectorised runs; the best is reported")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--csv-rows", type=int, default=0, help="time bench score on a CSV of this many rows")
    parser.add_argument("--csv-scenes", type=int, default=20, help="scenes of that CSV's dataset")
    parser.add_argument("--baseline", help="git revision to time bench score against (with --csv-rows)")
    args = parser.parse_args(argv)
    if args.csv_rows:
        if not args.baseline:
            parser.error("--csv-rows needs --baseline REV")
        return csv_benchmark(args)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import bop_reference as bop

    rng = np.random.default_rng(args.seed)
    pts = pipe_points(rng, args.points)
    diameter = float(np.linalg.norm(pts[:, None] - pts[None], axis=2).max())
    syms = symmetry_transforms(PIPE)
    scenes = [make_scene(rng) for _ in range(args.scenes)]
    n_base = max(1, min(args.baseline_scenes, args.scenes))

    def best_of(run):
        """Seconds of the fastest of --repeat runs, and the output of that run."""
        runs = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = run()
            runs.append((time.perf_counter() - t0, out))
        return min(runs, key=lambda r: r[0])

    def sym_errors(R_est, t_est, R_gt, t_gt):
        """What evaluate_scene computes per symmetry: te, re of all pairs and their MSSD below 0.5 d."""
        h, k = len(R_est), len(R_gt)
        pair = (np.repeat(R_est, k, axis=0), np.repeat(t_est, k, axis=0),
                np.tile(R_gt, (h, 1, 1)), np.tile(t_gt, (h, 1)))
        return re_te_sym_batch(*pair, syms), mssd_batch(*pair, pts, syms, max_error=0.5 * diameter)

    t_vec, records = best_of(lambda: [evaluate_scene(*s, pts, syms, diameter) for s in scenes])
    t_sym, _ = best_of(lambda: [sym_errors(s[0], s[1], s[3], s[4]) for s in scenes])
    t_cost, _ = best_of(lambda: [cost_matrix(s[0], s[1], s[3], s[4], pts, cap=0.5 * diameter) for s in scenes])

    diff, loop_cost, loop_sym = np.zeros(3), 0.0, 0.0
    for (R_est, t_est, _, R_gt, t_gt, _), rec in zip(scenes[:n_base], records):
        t0 = time.perf_counter()
        cost_matrix(R_est, t_est, R_gt, t_gt, pts, cap=0.5 * diameter)
        t1 = time.perf_counter()
        te, re, mssd = loop_errors(bop, R_est, t_est, R_gt, t_gt, pts, syms, rec["mssd_max"])
        loop_cost, loop_sym = loop_cost + t1 - t0, loop_sym + time.perf_counter() - t1
        finite = np.isfinite(mssd)
        if not np.array_equal(finite, np.isfinite(rec["mssd"])):
            raise SystemExit("vectorised and loop MSSD disagree on which pairs are below mssd_max")
        diff = np.maximum(diff, [np.abs(te - rec["te"]).max(), np.abs(re - rec["re"]).max(),
                                 np.abs(mssd[finite] - rec["mssd"][finite]).max(initial=0.0)])
    scale = args.scenes / n_base
    loop_cost, loop_sym = loop_cost * scale, loop_sym * scale
    loop_total = loop_cost + loop_sym

    scaled = f"; loop measured on {n_base} scenes, scaled" if n_base < args.scenes else ""
    print(f"evaluate_scene: {args.scenes} scenes x 45 hypotheses x 30 instances, {args.points} model points, "
          f"continuous+flip symmetry ({len(syms)} transforms)")
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores; Python {platform.python_version()}, "
          f"numpy {np.__version__}; best of {args.repeat}{scaled}")
    print(f"{'':30s}{'vectorised':>11s}{'loop':>11s}{'ratio':>9s}")
    for label, a, b in [("symmetry-aware errors [s]", t_sym, loop_sym),
                        ("cost matrix [s]", t_cost, loop_cost),
                        ("whole evaluation [s]", t_vec, loop_total)]:
        print(f"{label:30s}{a:11.2f}{b:11.2f}{b / a:8.1f}x")
    print(f"{'per scene [ms]':30s}{1e3 * t_vec / args.scenes:11.0f}{1e3 * loop_total / args.scenes:11.0f}")
    print(f"max |vectorised - loop|: te {diff[0]:.1e} mm, re {diff[1]:.1e} deg, mssd {diff[2]:.1e} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
