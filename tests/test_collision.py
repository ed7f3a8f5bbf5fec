"""Tests for binsim.collision: CoACD in a child process and its fallbacks, the OBJ hull cache, the shipped decompositions and pybullet."""

import hashlib
import logging
from pathlib import Path

import numpy as np
import pybullet
import pytest
import trimesh
import yaml
from scipy.spatial import ConvexHull

from binsim import cad, collision
from binsim.errors import UsageError

CAD_DIR = Path(__file__).resolve().parents[1] / "cad"
MAX_HULLS = {"conrod": 12, "brake_disc": 24, "pipe": 16, "crankshaft": 24}


def box(lo, hi):
    """Axis-aligned box mesh from corner lo to corner hi."""
    mesh = trimesh.creation.box(np.subtract(hi, lo))
    mesh.apply_translation(np.add(lo, hi) / 2)
    return mesh


@pytest.fixture(scope="module")
def ell():
    """L-shaped solid: a 3x1x1 bar and a 1x3x1 bar sharing the unit cube at the origin."""
    return trimesh.boolean.union([box([0, 0, 0], [3, 1, 1]), box([0, 0, 0], [1, 3, 1])], engine="manifold")


def inside_any(points, hulls, tolerance=1e-6):
    """(n,) bool: whether each point lies in (or within tolerance of) some hull."""
    inside = np.zeros(len(points), dtype=bool)
    for hull in hulls:
        equations = ConvexHull(hull).equations  # unit outward normals, offsets
        inside |= (points @ equations[:, :3].T + equations[:, 3] <= tolerance).all(axis=1)
    return inside


def shipped(name):
    """Sidecar, mesh and the key a loader builds for a shipped part."""
    info = yaml.safe_load((CAD_DIR / f"{name}.yaml").read_text())
    data = (CAD_DIR / info["mesh"]).read_bytes()
    mesh = trimesh.load(CAD_DIR / info["mesh"])
    return info, mesh, collision.hull_key(hashlib.sha256(data).hexdigest(), **info["collision"])


def test_decompose_splits_a_concave_shape(ell):
    hulls = collision.decompose(ell.vertices, ell.faces, threshold=0.05, max_hulls=8)
    assert 2 <= len(hulls) <= 8
    for hull in hulls:
        assert hull.dtype == np.float64 and hull.shape[1] == 3
        assert ConvexHull(hull).volume > 0.01
    rng = np.random.default_rng(0)
    solid = np.vstack([rng.uniform([0, 0, 0], [3, 1, 1], (2000, 3)), rng.uniform([0, 0, 0], [1, 3, 1], (2000, 3))])
    assert inside_any(solid, hulls, tolerance=1e-3).all()
    # the notch corner inside the L's convex hull (x, y > 1.1, x + y < 3.8) must stay empty
    notch = rng.uniform([1.1, 1.1, 0], [2.7, 2.7, 1], (4000, 3))
    notch = notch[notch[:, 0] + notch[:, 1] < 3.8]
    assert inside_any(notch, hulls).mean() < 0.05


def test_decompose_copes_with_a_triangle_soup(caplog):
    # unmerged vertices, as in an STL read without merging: not watertight
    mesh = box([0, 0, 0], [1, 2, 0.5])
    soup = mesh.triangles.reshape(-1, 3)
    hulls = collision.decompose(soup, np.arange(len(soup)).reshape(-1, 3))
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    points = np.random.default_rng(0).uniform([0, 0, 0], [1, 2, 0.5], (2000, 3))
    assert inside_any(points, hulls, tolerance=1e-3).all()
    assert np.allclose(np.vstack(hulls).min(axis=0), [0, 0, 0], atol=0.05)
    assert np.allclose(np.vstack(hulls).max(axis=0), [1, 2, 0.5], atol=0.05)


def degenerate_sphere():
    """A unit icosphere (320 triangles) with vertices rounded to a 0.5 grid: duplicate points, zero-area faces.

    Found by trying awkward meshes: CoACD 1.0.14's manifold check (preprocess_mode "auto") throws
    std::logic_error ("unexpected code path was hit") and aborts the process.
    """
    mesh = trimesh.creation.icosphere(subdivisions=2)
    return np.round(mesh.vertices / 0.5) * 0.5, mesh.faces


def warnings_of(caplog):
    """Messages of the WARNING records on the binsim logger."""
    return [r.getMessage() for r in caplog.records if r.name == "binsim" and r.levelno == logging.WARNING]


def assert_valid(hulls, vertices, tolerance):
    """Each hull spans a volume and together they hold every vertex (within tolerance)."""
    assert hulls
    for hull in hulls:
        assert hull.dtype == np.float64 and hull.shape[1] == 3 and ConvexHull(hull).volume > 1e-6
    assert inside_any(np.asarray(vertices, dtype=np.float64), hulls, tolerance=tolerance).all()


def test_a_mesh_that_aborts_coacd_falls_back_and_the_parent_survives(caplog):
    vertices, faces = degenerate_sphere()
    hulls, method = collision.decompose(vertices, faces, max_hulls=8, with_method=True)
    # the child really died of SIGABRT, and this process carries on with CoACD's next mode
    (warning,) = warnings_of(caplog)
    assert "CoACD crashed (SIGABRT: " in warning and "unexpected code path was hit" in warning
    assert warning.endswith("using CoACD without its manifold check (preprocess_mode=off)")
    assert "\n" not in warning
    assert method == "coacd-preprocess-off"
    assert_valid(hulls, vertices, tolerance=0.02)


def test_a_timeout_skips_coacd_and_falls_back_to_the_bodies_hulls(caplog, capsys, monkeypatch):
    # two overlapping cubes, two bodies: CoACD takes over a minute; V-HACD took about ten seconds on a loaded
    # machine but under 2 s on an idle one (2026-12-24), so the timeout is below a child's start-up (about 1 s)
    a, b = box([0, 0, 0], [1, 1, 1]), box([0.5, 0.5, 0.5], [1.5, 1.5, 1.5])
    mesh = trimesh.util.concatenate([a, b])
    monkeypatch.setattr(collision, "LOG_EVERY", 0.1)
    caplog.set_level(logging.INFO, logger="binsim")
    hulls, method = collision.decompose(mesh.vertices, mesh.faces, timeout=0.5, with_method=True)
    assert method == "components" and len(hulls) == 2
    (warning,) = warnings_of(caplog)
    assert warning == ("convex decomposition: CoACD timed out after 0.5 s; V-HACD timed out after 0.5 s; "
                       "using the convex hulls of the mesh's connected bodies")
    for hull, body in zip(sorted(hulls, key=lambda h: h.min()), (a, b)):
        assert np.isclose(ConvexHull(hull).volume, 1.0)
        assert_valid([hull], body.vertices, tolerance=1e-9)
    # progress went to the log, not to a stderr that is no terminal
    assert any(r.getMessage().startswith("convex decomposition (CoACD): ") for r in caplog.records)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("flat", [False, True])
def test_when_every_child_fails_the_single_hull_is_used_or_a_flat_mesh_refused(ell, caplog, monkeypatch, flat):
    # children faked here (the real crash and timeout are tested above): this checks the order of the methods
    calls = []

    def in_child(method, vertices, faces, options, timeout, label):
        calls.append(label)
        return [], "crashed (SIGABRT: fake)"

    monkeypatch.setattr(collision, "_in_child", in_child)
    vertices = ell.vertices * [1, 1, 0] if flat else ell.vertices
    if flat:
        with pytest.raises(UsageError, match="mesh is flat"):
            collision.decompose(vertices, ell.faces)
        return
    hulls, method = collision.decompose(vertices, ell.faces, with_method=True)
    assert calls == ["CoACD", "CoACD preprocess_mode=off", "CoACD preprocess_mode=on", "V-HACD"]
    assert method == "convex-hull" and len(hulls) == 1
    assert np.isclose(ConvexHull(hulls[0]).volume, ConvexHull(ell.vertices).volume)
    (warning,) = warnings_of(caplog)
    assert warning.count("crashed (SIGABRT: fake)") == 4 and warning.endswith("using the single convex hull")


def test_v_hacd_decomposes_in_its_child(ell):
    hulls, failure = collision._in_child("vhacd", ell.vertices, ell.faces, {}, 120, "V-HACD")
    assert failure == "" and len(hulls) >= 2
    assert_valid(hulls, ell.vertices, tolerance=0.05)


def test_a_multi_body_mesh_decomposes_without_a_fallback(caplog):
    a, b = box([0, 0, 0], [1, 1, 1]), box([3, 0, 0], [4, 2, 0.5])
    mesh = trimesh.util.concatenate([a, b])
    hulls, method = collision.decompose(mesh.vertices, mesh.faces, max_hulls=8, with_method=True)
    assert method == "coacd" and not warnings_of(caplog)
    assert_valid(hulls, mesh.vertices, tolerance=1e-3)
    assert all(h[:, 0].max() < 1.01 or h[:, 0].min() > 2.99 for h in hulls)  # no hull bridges the gap


def test_an_open_shell_gets_hulls_holding_it(caplog):
    # a box without its top: CoACD remeshes it into a thin shell (a minute or more), so a short
    # timeout makes this the open-shell path a user with a slow part sees
    mesh = box([0, 0, 0], [2, 1, 1])
    mesh.update_faces(mesh.face_normals[:, 2] < 0.5)
    assert not mesh.is_watertight
    hulls = collision.decompose(mesh.vertices, mesh.faces, max_hulls=8, timeout=3)
    assert_valid(hulls, mesh.vertices, tolerance=1e-3)
    assert len(warnings_of(caplog)) == 1


def test_decompose_is_deterministic(ell):
    first = collision.decompose(ell.vertices, ell.faces, threshold=0.05, max_hulls=8, seed=3)
    again = collision.decompose(ell.vertices, ell.faces, threshold=0.05, max_hulls=8, seed=3)
    assert len(first) == len(again)
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)


def test_hull_key_carries_file_hash_and_settings():
    key = collision.hull_key("ab" * 32, threshold=0.05, max_hulls=12)
    assert key == "ab" * 32 + ":coacd:threshold=0.05:max_hulls=12:seed=0"
    assert collision.hull_key("ab" * 32, 0.050, 12, 0) == key
    assert collision.hull_key("ab" * 32, 0.04, 12) != key
    assert collision.hull_key("ab" * 32, 0.05, 12, seed=1) != key
    # CoACD options are named only when they differ from CoACD's defaults, so shipped keys keep their form
    assert collision.hull_key("ab" * 32, 0.05, 12, resolution=2000, mcts_iterations=150) == key
    assert (collision.hull_key("ab" * 32, 0.05, 12, resolution=1000, mcts_iterations=60, mcts_nodes=20)
            == key + ":mcts_iterations=60:resolution=1000")
    assert collision.hull_key("ab" * 32, 0.05, 12, **collision.USER_OPTIONS) == key + ":mcts_iterations=60"
    with pytest.raises(TypeError, match="unknown CoACD options"):
        collision.hull_key("ab" * 32, 0.05, 12, resolutoin=1000)


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    hulls = []
    for center in ([0, 0, 0], [10, 0, 0], [0, -5, 3]):
        points = rng.normal(center, 1.0, (40, 3))
        hulls.append(points[ConvexHull(points).vertices])
    path = tmp_path / "sub" / "part.convex.obj"
    collision.save_hulls(path, hulls, "k1")
    assert path.read_text().startswith("# binsim-convex key=k1 hulls=3 method=coacd\no hull_0\n")
    assert list(tmp_path.joinpath("sub").iterdir()) == [path]  # no temporary left behind
    loaded = collision.load_hulls(path, "k1")
    assert len(loaded) == 3
    for a, b in zip(hulls, loaded):
        np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-8)
    # viewers (here trimesh) see one closed, outward-wound convex body per hull
    scene = trimesh.load_scene(path, split_objects=True, process=False)
    assert sorted(scene.geometry) == ["hull_0", "hull_1", "hull_2"]
    for i, hull in enumerate(hulls):
        body = scene.geometry[f"hull_{i}"]
        assert body.is_watertight and body.is_convex
        assert np.isclose(body.volume, ConvexHull(hull).volume)


def test_load_misses_on_other_key_or_missing_file(tmp_path):
    path = tmp_path / "part.convex.obj"
    assert collision.load_hulls(path, "k1") is None
    collision.save_hulls(path, [np.eye(4, 3)], "k1")
    assert collision.load_hulls(path, "k2") is None
    assert collision.load_hulls(path, "k") is None  # no prefix match
    assert collision.load_hulls(path, "k1") is not None


def test_cached_hulls_prefers_a_matching_candidate(tmp_path, monkeypatch):
    tetra = [np.eye(4, 3) * 2.0]
    stale, good, cache = tmp_path / "stale.obj", tmp_path / "good.obj", tmp_path / "cache" / "c.obj"
    collision.save_hulls(stale, [np.eye(4, 3)], "old")
    collision.save_hulls(good, tetra, "new")

    def decompose(*args, **kwargs):
        raise AssertionError("recomputed despite a matching candidate")

    monkeypatch.setattr(collision, "decompose", decompose)
    hulls = collision.cached_hulls(None, None, "new", candidates=[stale, good], cache_path=cache)
    np.testing.assert_array_equal(hulls[0], tetra[0])
    assert not cache.exists()


def test_cached_hulls_decomposes_once_and_writes_the_cache(tmp_path, monkeypatch, ell):
    calls = []

    def decompose(vertices, faces, with_method, **kwargs):
        calls.append(kwargs)
        return [np.asarray(vertices)[ConvexHull(vertices).vertices] + 1 / 3], "coacd"  # thirds do not round trip

    monkeypatch.setattr(collision, "decompose", decompose)
    cache = tmp_path / "ell.convex.obj"
    first = collision.cached_hulls(ell.vertices, ell.faces, "k", candidates=[], cache_path=cache, threshold=0.1)
    assert calls == [{"threshold": 0.1}]
    assert collision.load_hulls(cache, "k") is not None
    assert cache.read_text().startswith("# binsim-convex key=k hulls=1 method=coacd\n")
    again = collision.cached_hulls(ell.vertices, ell.faces, "k", candidates=[tmp_path / "none.obj"], cache_path=cache)
    assert len(calls) == 1
    np.testing.assert_array_equal(again[0], first[0])  # fresh and cached calls agree bit for bit
    collision.cached_hulls(ell.vertices, ell.faces, "k2", candidates=[], cache_path=cache)
    assert len(calls) == 2 and collision.load_hulls(cache, "k") is None


@pytest.mark.parametrize("method", ["coacd-preprocess-off", "vhacd", "components", "convex-hull"])
def test_a_cached_fallback_is_marked_and_a_coarse_one_warns_on_every_load(tmp_path, monkeypatch, ell, caplog,
                                                                          method):
    monkeypatch.setattr(collision, "decompose", lambda vertices, faces, with_method, **kwargs: ([ell.vertices], method))
    cache = tmp_path / "ell.convex.obj"
    collision.cached_hulls(ell.vertices, ell.faces, "k", candidates=[], cache_path=cache)
    assert cache.read_text().startswith(f"# binsim-convex key=k hulls=1 method={method}\n")
    assert not warnings_of(caplog)  # (the real decompose warns once when it falls back; this fake does not)
    for _ in range(2):
        collision.load_hulls(cache, "k")
        collision.cached_hulls(ell.vertices, ell.faces, "k", candidates=[], cache_path=cache)
    coarse = method in collision.COARSE
    assert len(warnings_of(caplog)) == (4 if coarse else 0)
    if coarse:
        assert f"convex hulls in {cache} are " in warnings_of(caplog)[0] and "delete the file" in warnings_of(caplog)[0]


@pytest.mark.parametrize("name", list(cad.PARTS))
def test_shipped_decomposition_matches_its_mesh(name):
    info, mesh, key = shipped(name)
    assert info["collision"] == cad.sidecar(name)["collision"]
    hulls = collision.load_hulls(CAD_DIR / f"{name}.convex.obj", key)
    assert hulls is not None, f"cad/{name}.convex.obj was made for another mesh or settings"
    assert 1 <= len(hulls) <= min(MAX_HULLS[name], info["collision"]["max_hulls"])
    # hulls enclose the surface and stay within the part's box (mm)
    assert inside_any(mesh.vertices, hulls, tolerance=0.5).all()
    points = np.vstack(hulls)
    assert (points >= mesh.bounds[0] - 0.5).all() and (points <= mesh.bounds[1] + 0.5).all()


def test_pybullet_rests_the_shipped_hulls_on_a_plane():
    _, mesh, key = shipped("conrod")
    client = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=client)
        pybullet.createMultiBody(0, plane, physicsClientId=client)
        # each `o hull_<i>` of the OBJ becomes one convex child of a compound shape
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_MESH,
            fileName=str(CAD_DIR / "conrod.convex.obj"),
            meshScale=[0.001] * 3,
            physicsClientId=client,
        )
        body = pybullet.createMultiBody(0.7, shape, basePosition=[0, 0, 0.05], physicsClientId=client)
        children = pybullet.getCollisionShapeData(body, -1, physicsClientId=client)
        assert len(children) == len(collision.load_hulls(CAD_DIR / "conrod.convex.obj", key))
        for _ in range(480):
            pybullet.stepSimulation(physicsClientId=client)
        position, orientation = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
        velocity, _ = pybullet.getBaseVelocity(body, physicsClientId=client)
    finally:
        pybullet.disconnect(client)
    rest = -mesh.bounds[0, 2] * 0.001  # lying flat on its face, m
    assert abs(position[2] - rest) < 0.003, (position[2], rest)
    assert np.linalg.norm(velocity) < 1e-3
    up = trimesh.transformations.quaternion_matrix(np.roll(orientation, 1))[:3, 2]
    assert up[2] > 0.999
