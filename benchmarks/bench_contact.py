"""Contact accuracy of settled piles per built-in part: gaps, penetration and settle time.

Usage: python benchmarks/bench_contact.py [--parts conrod pipe ...] [--count 6] [--seeds 2]
                                          [--baseline REV] [--set physics.KEY=VALUE ...]

Each part is dropped ``--count`` times into a bin sized to it (2 x 1.5 diameters, so the parts
touch each other and the walls), for ``--seeds`` seeds, by binsim.simulate of the work tree with
the physics section of its configs/scene/default.yaml (changed by ``--set``) and, with
``--baseline``, by binsim/simulate.py and the physics section of configs/scene/default.yaml of
that git revision. Measured on the exact meshes, not the collision hulls:

- floor gap: the lowest vertex's height above the floor, of parts whose hulls touch the floor
  (pybullet's closest points of the padded hulls within 0.1 mm, the contact normal vertical);
- neighbour gap: the least distance between two parts whose hulls touch (closest points within
  0.1 mm; frozen parts have no contact points, so closest points stand in for them), from dense
  surface samples of each within 10 mm of where the hulls touch to the other mesh;
- penetration: below the floor, into a wall (depth inside a wall's box, simulate.wall_depth), and
  between parts (depth of surface samples inside another part, by a 7-ray vote, as the pile
  sanity tests of tests/test_simulate.py measure it).

Gaps print as median / p95 / max over all contacts in millimetres, penetrations as the maximum,
and the settle time as wall seconds per pile; ratio = this tree / baseline.
"""

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
TOUCH = 1e-4  # m: hulls this close (padded by Bullet's margin) touch, as tests/test_simulate.py counts them
SAMPLES = 20000  # surface points per part for penetration, besides its vertices
# Surface points per part for a neighbour gap, of which those within NEAR (m) of where the hulls
# touch are used: 20000 over a whole crankshaft missed its contact by up to 1 mm.
DENSE, NEAR = 200_000, 0.01


def baseline_module(rev):
    """binsim/simulate.py and the default physics section of git revision ``rev``."""
    source = subprocess.run(["git", "show", f"{rev}:binsim/simulate.py"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout
    cfg = subprocess.run(["git", "show", f"{rev}:configs/scene/default.yaml"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "simulate_baseline.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("simulate_baseline", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, yaml.safe_load(cfg)["physics"]


def _scene(meshes):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(m.vertices.astype(np.float32)), o3d.core.Tensor(m.faces.astype(np.uint32)))
    return scene


def _points(mesh, seed):
    """(SAMPLES + V, 3) float32: surface samples and the vertices (corners touch first)."""
    return np.vstack([mesh.sample(SAMPLES, seed=seed), mesh.vertices]).astype(np.float32)


def world_depth(points, bin_cfg):
    """Depth (m) of points inside the box bin's walls (simulate.wall_depth of the work tree: a
    baseline's simulate may not have it)."""
    from binsim.simulate import wall_depth

    return wall_depth(points, bin_cfg["inner"], bin_cfg["wall"])


def _gap(points, mesh, near):
    """Least distance (m) from ``points`` within NEAR of ``near`` to ``mesh``."""
    import open3d as o3d

    points = points[np.linalg.norm(points - near, axis=1) < NEAR].astype(np.float32)
    return float(_scene([mesh]).compute_distance(o3d.core.Tensor(points)).numpy().min())


def measure(pile, model, bin_cfg):
    """Gaps (m) and penetrations (m) of a settled pile of one model.

    Returns
    -------
    dict
        ``floor`` (F,) and ``pair`` (P,) gaps, and the worst penetration ``below_floor``,
        ``into_wall`` and ``between`` (0 when none).
    """
    import open3d as o3d

    world = pile._world
    p, bodies = world.p, [pile._bodies[i] for i in pile.ids]
    meshes = []
    for T in pile.poses():
        mesh = model.mesh.copy()
        mesh.apply_transform(T)
        meshes.append(mesh)
    pts = [_points(m, k) for k, m in enumerate(meshes)]
    dense = np.vstack([model.mesh.vertices, model.mesh.sample(DENSE, seed=0)])
    dense = [dense @ T[:3, :3].T + T[:3, 3] for T in pile.poses()]
    scale = getattr(world, "k", 1.0)  # physics units per metre (1 before the world was scaled)
    floor, pair, between, below, wall = [], [], 0.0, 0.0, 0.0
    for k, (body, mesh) in enumerate(zip(bodies, meshes)):
        v = mesh.vertices
        below = max(below, -v[:, 2].min())
        wall = max(wall, world_depth(pts[k], bin_cfg).max())
        if any(abs(c[7][2]) > 0.9 and abs(c[6][2]) < TOUCH * scale
               for c in p.getClosestPoints(body, world.static, TOUCH * scale)):
            floor.append(v[:, 2].min())
        for j in range(k + 1, len(bodies)):
            touch = p.getClosestPoints(body, bodies[j], TOUCH * scale)
            if touch:
                near = np.divide(min(touch, key=lambda c: c[8])[5], scale)
                pair.append(min(_gap(dense[a], meshes[b], near) for a, b in ((k, j), (j, k))))
        others = [m for j, m in enumerate(meshes) if j != k]
        if others:
            sd = _scene(others).compute_signed_distance(o3d.core.Tensor(pts[k]), nsamples=7).numpy()
            between = max(between, -sd.min())
    return dict(floor=np.array(floor), pair=np.array(pair), below_floor=below, into_wall=wall, between=between)


def run(simulate, physics, name, count, seeds):
    """Measurements (see :func:`measure`, gaps pooled over seeds) and wall seconds per pile."""
    from conftest import tiny_config
    from binsim.objects import load_object

    model = load_object(name, n_points=64)
    d = model.diameter
    cfg = tiny_config(f"bin.inner=[{2 * d:.4f}, {1.5 * d:.4f}, {d:.4f}]")
    physics = dict(cfg["physics"], **physics)
    out, seconds = [], []
    for seed in range(seeds):
        t0 = time.perf_counter()
        with simulate.Pile.drop([model] * count, "bin", cfg["bin"], None, physics, np.random.default_rng(seed)) as pile:
            seconds.append(time.perf_counter() - t0)
            out.append(measure(pile, model, cfg["bin"]))
    pooled = {k: np.concatenate([o[k] for o in out]) for k in ("floor", "pair")}
    pooled.update({k: max(o[k] for o in out) for k in ("below_floor", "into_wall", "between")})
    return pooled, float(np.mean(seconds))


def _stats(gaps):
    if not len(gaps):
        return "-"
    return "/".join(f"{x * 1000:.2f}" for x in (np.median(gaps), np.percentile(gaps, 95), gaps.max()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="+", default=["conrod", "brake_disc", "pipe", "crankshaft", "bar", "double_gear",
                                                   "hollow_gear", "l_support", "large_gear", "shaft", "small_gear"])
    ap.add_argument("--count", type=int, default=6)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--baseline", help="git revision to compare with")
    ap.add_argument("--set", nargs="+", default=[], metavar="physics.KEY=VALUE",
                    help="change the work tree's physics section (values parsed as YAML)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "tests"))  # conftest.tiny_config
    from binsim import simulate
    from binsim.config import parse_set

    runs = [("tree", simulate, parse_set(args.set).get("physics", {}))]
    if args.baseline:
        runs.insert(0, ("base", *baseline_module(args.baseline)))
    print(f"{args.count} parts a pile, {args.seeds} seeds; gaps median/p95/max mm, penetration max mm")
    print(f"{'part':<12} {'run':<5} {'floor gap':>17} {'n':>3} {'neighbour gap':>17} {'n':>3} "
          f"{'floor':>6} {'wall':>6} {'parts':>6} {'s/pile':>7} {'ratio':>6}")
    for name in args.parts:
        base = None
        for label, module, physics in runs:
            m, s = run(module, physics, name, args.count, args.seeds)
            ratio = f"{s / base:.2f}" if base else ""
            base = base or s
            print(f"{name:<12} {label:<5} {_stats(m['floor']):>17} {len(m['floor']):>3} {_stats(m['pair']):>17} "
                  f"{len(m['pair']):>3} {m['below_floor'] * 1000:>6.2f} {m['into_wall'] * 1000:>6.2f} "
                  f"{m['between'] * 1000:>6.2f} {s:>7.2f} {ratio:>6}", flush=True)


if __name__ == "__main__":
    main()
