"""Seconds of a first-time convex decomposition against the hulls' quality and the physics time, per CoACD setting.

Usage: python benchmarks/bench_collision.py [--meshes conrod crankshaft torus30k] [--configs baseline user]
                                            [--samples 200000] [--copies 8] [--timeout 900]

Meshes are built-in parts (``cad/<name>.stl``, mm, decomposed with their
sidecar's ``threshold`` and ``max_hulls``) and ``torus30k``, a dense torus
of 30,000 triangles (R 40 mm, r 12 mm, threshold 0.05, 16 hulls). Each
configuration of `CONFIGS` runs `binsim.collision.decompose` as binsim does
(a child process; the seconds include its start, about a second), then:

- ``excess %``: volume inside the hulls but outside the mesh (concavities
  the hulls fill), per cent of the mesh volume, by Monte Carlo over the
  bounding box;
- ``missed %``: volume of the mesh outside every hull, same units;
- ``p99 mm``, ``max mm``: 99th percentile and maximum distance outside the
  mesh of points sampled on the hulls' surfaces (how far a hull sticks out);
- ``phys s``: seconds of pybullet stepping `--copies` copies dropped in a
  pile onto a plane for 2 simulated seconds (240 Hz).

Prints a table and each configuration's time divided by the baseline's
(CoACD's defaults, which made the shipped decompositions).
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import pybullet
import trimesh
import yaml
from scipy.spatial import ConvexHull

from binsim import collision

CAD = Path(__file__).resolve().parents[1] / "cad"
# Name -> CoACD options besides threshold, max_hulls and seed; baseline = CoACD's defaults.
CONFIGS = {
    "baseline": {},
    "user": collision.USER_OPTIONS,  # binsim's choice for meshes without a shipped decomposition
    "iter60-nodes10": {"mcts_iterations": 60, "mcts_nodes": 10},
    "res1000": {"resolution": 1000},
    "depth2": {"mcts_max_depth": 2},
    "fast": {"mcts_iterations": 60, "mcts_nodes": 10, "resolution": 1000},
}


def load(name):
    """(trimesh.Trimesh in mm, threshold, max_hulls) of a benchmark mesh."""
    if name == "torus30k":
        return trimesh.creation.torus(40, 12, major_sections=150, minor_sections=100), 0.05, 16
    info = yaml.safe_load((CAD / f"{name}.yaml").read_text())
    return trimesh.load(CAD / info["mesh"]), info["collision"]["threshold"], info["collision"]["max_hulls"]


def quality(mesh, hulls, samples, rng):
    """(excess %, missed %, p99 and max outward distance) of hulls against a mesh, in the mesh's units."""
    lo, hi = mesh.bounds
    points = rng.uniform(lo, hi, (samples, 3))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    in_mesh = scene.compute_occupancy(o3d.core.Tensor(points.astype(np.float32))).numpy() > 0
    in_hulls = np.zeros(samples, dtype=bool)
    surface = []
    for hull in hulls:
        qhull = ConvexHull(hull)
        in_hulls |= (points @ qhull.equations[:, :3].T + qhull.equations[:, 3] <= 0).all(axis=1)
        body = trimesh.Trimesh(hull, qhull.simplices)
        surface.append(body.sample(max(200, int(20000 * body.area / mesh.area)), seed=int(rng.integers(1 << 31))))
    box = np.prod(hi - lo) / samples * 100 / mesh.volume  # per cent of the mesh volume per sample
    surface = np.vstack(surface).astype(np.float32)
    # outward only: hull faces inside the part (between neighbouring hulls) are not an error
    dist = np.maximum(scene.compute_signed_distance(o3d.core.Tensor(surface)).numpy(), 0)
    return (in_hulls & ~in_mesh).sum() * box, (in_mesh & ~in_hulls).sum() * box, np.percentile(dist, 99), dist.max()


def physics_seconds(path, mesh, copies):
    """Seconds pybullet takes to step `copies` copies of a hull file (mm) dropped in a pile, 480 steps."""
    client = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
        pybullet.createMultiBody(0, pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=client),
                                 physicsClientId=client)
        shape = pybullet.createCollisionShape(pybullet.GEOM_MESH, fileName=str(path), meshScale=[1e-3] * 3,
                                              physicsClientId=client)
        size = mesh.extents.max() * 1e-3
        for i in range(copies):
            # a loose column, each copy tilted differently, so they collide on the way down
            position = [0.2 * size * (i % 2), 0.2 * size * (i // 2 % 2), size * (0.6 + 0.8 * i)]
            orientation = pybullet.getQuaternionFromEuler([0.7 * i, 0.4 * i, 0.3 * i])
            pybullet.createMultiBody(0.2, shape, basePosition=position, baseOrientation=orientation,
                                     physicsClientId=client)
        start = time.perf_counter()
        for _ in range(480):
            pybullet.stepSimulation(physicsClientId=client)
        return time.perf_counter() - start
    finally:
        pybullet.disconnect(client)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--meshes", nargs="+", default=["conrod", "crankshaft", "torus30k"])
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--samples", type=int, default=200000, help="Monte Carlo points per volume estimate")
    parser.add_argument("--copies", type=int, default=8, help="copies dropped in the physics timing")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per decomposition")
    args = parser.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="bench_collision-"))  # hull files for pybullet
    header = (f"{'mesh':<11} {'tris':>6} {'config':<15} {'s':>7} {'x base':>6} {'hulls':>5} {'verts':>5} "
              f"{'excess %':>8} {'missed %':>8} {'p99 mm':>6} {'max mm':>6} {'phys s':>6}")
    print(header, flush=True)
    for name in args.meshes:
        mesh, threshold, max_hulls = load(name)
        base = None
        for config in args.configs:
            start = time.perf_counter()
            hulls, method = collision.decompose(mesh.vertices, mesh.faces, threshold=threshold, max_hulls=max_hulls,
                                                timeout=args.timeout, with_method=True, **CONFIGS[config])
            seconds = time.perf_counter() - start
            base = seconds if config == "baseline" else base
            path = out / f"{name}.{config}.convex.obj"
            collision.save_hulls(path, hulls, f"bench:{config}", method)
            excess, missed, p99, worst = quality(mesh, hulls, args.samples, np.random.default_rng(0))
            phys = physics_seconds(path, mesh, args.copies)
            ratio = f"{seconds / base:6.2f}" if base else f"{'-':>6}"
            note = "" if method == "coacd" else f"  ({method})"
            print(f"{name:<11} {len(mesh.faces):>6} {config:<15} {seconds:7.1f} {ratio} {len(hulls):>5} "
                  f"{sum(map(len, hulls)):>5} {excess:8.1f} {missed:8.2f} {p99:6.2f} {worst:6.2f} {phys:6.2f}{note}",
                  flush=True)


if __name__ == "__main__":
    main()
