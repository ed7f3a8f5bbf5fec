import re
import tempfile

import numpy as np
import pytest
import trimesh

from binsim import simulate
from binsim.errors import UsageError
from binsim.objects import load_object, parse_symmetries
from conftest import tiny_config


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


def test_bare_mesh_needs_units_and_is_scaled_to_metres(bracket_stl):
    with pytest.raises(UsageError, match="--units"):
        load_object(bracket_stl)
    m = load_object(bracket_stl, units="mm", n_points=500)
    raw = trimesh.load(bracket_stl)
    assert np.allclose(m.mesh.bounds, raw.bounds * 1e-3)  # own frame kept, only scaled
    assert np.isclose(m.diameter, np.linalg.norm([120, 80, 12]) * 1e-3, rtol=0.05)
    assert m.model_points.shape == (500, 3) and m.model_normals.dtype == np.float32
    # Normals point outwards: moving along them leaves the solid.
    outside = m.mesh.contains(m.model_points + 1e-4 * m.model_normals)
    assert not outside.any()
    assert m.symmetries == {"discrete": [], "continuous": []}
    assert m.collision_file.exists()


def test_sidecar_next_to_the_mesh_is_used_and_symmetries_go_to_metres(tmp_path, caplog):
    # A cylinder about z through (5, 0, 0) mm: turning about its axis, and a flip about y through its centre.
    cylinder = trimesh.creation.cylinder(radius=20, height=10, sections=128)
    cylinder.apply_translation([5, 0, 0])
    cylinder.export(tmp_path / "disk.stl")
    (tmp_path / "disk.yaml").write_text(
        "name: disk\nmesh: disk.stl\nunits: mm\ndensity: 2700\nmax_count: 7\n"
        "symmetries:\n  discrete:\n    - [-1,0,0,10, 0,1,0,0, 0,0,-1,0, 0,0,0,1]\n"
        "  continuous:\n    - {axis: [0,0,2], offset: [5,0,0]}\n")
    m = load_object(tmp_path / "disk.stl")
    assert (m.name, m.density, m.max_count) == ("disk", 2700, 7)
    assert np.isclose(m.symmetries["discrete"][0][3], 0.010)
    assert m.symmetries["continuous"][0] == {"axis": [0.0, 0.0, 1.0], "offset": [0.005, 0.0, 0.0]}
    # --units beside the sidecar keeps the sidecar, overriding only its units, with a notice.
    m = load_object(tmp_path / "disk.stl", units="cm")
    assert (m.name, m.max_count, m.units_in) == ("disk", 7, "cm") and "overrides the sidecar's units mm" in caplog.text


def test_a_declared_symmetry_the_mesh_does_not_have_is_refused_with_its_deviation(bracket_stl):
    bracket_stl.with_suffix(".yaml").write_text(
        "mesh: bracket.stl\nunits: mm\nsymmetries:\n  discrete:\n    - [1,0,0,0, 0,-1,0,0, 0,0,-1,0, 0,0,0,1]\n")
    with pytest.raises(UsageError, match=r"symmetries.discrete\[0\] maps the mesh [\d.]+ mm off itself"):
        load_object(bracket_stl)


@pytest.mark.parametrize("content", [b"", b"solid nothing\nendsolid nothing\n", bytes(range(256)) * 2])
def test_unusable_files_say_why(tmp_path, content):
    path = tmp_path / "part.stl"
    path.write_bytes(content)
    with pytest.raises(UsageError, match="no triangles|cannot be read"):
        load_object(path, units="mm")


def test_point_cloud_is_not_a_mesh(tmp_path):
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((50, 3))).export(path)
    with pytest.raises(UsageError, match="no triangles"):
        load_object(path, units="m")


def test_wrong_unit_is_caught_by_size(bracket_stl):
    with pytest.raises(UsageError, match="implausible"):
        load_object(bracket_stl, units="m")


def test_unknown_name_suggests_a_builtin():
    with pytest.raises(UsageError, match="did you mean 'conrod'"):
        load_object("conrd")


def test_bad_symmetry_is_rejected():
    with pytest.raises(UsageError, match="must be a rigid motion"):
        parse_symmetries({"discrete": [[-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]}, "x.yaml")
    with pytest.raises(UsageError, match="16 numbers"):
        parse_symmetries({"discrete": [[1, 0, 0]]}, "x.yaml")


def test_open_scan_still_simulates(tmp_path, bracket_stl):
    mesh = trimesh.load(bracket_stl)
    mesh.update_faces(np.arange(len(mesh.faces)) % 9 != 0)  # punch many holes
    path = tmp_path / "scan.stl"
    mesh.export(path)
    m = load_object(path, units="mm")
    assert m.notes  # told what was repaired or left open
    cfg = tiny_config()
    result = simulate.drop([m, m], cfg["bin"], cfg["physics"], np.random.default_rng(0))
    assert result.settled and len(result.T_world_object) == 2
    assert all(T[2, 3] < 0.1 for T in result.T_world_object)  # it fell and lies in the bin


def test_hull_cache_is_under_xdg_cache_home_and_reused(tmp_path, bracket_stl, caplog):
    caplog.set_level("INFO", logger="binsim")
    first = load_object(bracket_stl, units="mm", n_points=16)
    assert first.collision_file.parent == tmp_path / "cache" / "binsim" / "convex"
    assert "decomposing" in caplog.text
    caplog.clear()
    again = load_object(bracket_stl, units="mm", n_points=16)
    assert again.collision_file == first.collision_file and "decomposing" not in caplog.text


def test_unwritable_home_caches_in_the_temporary_directory_and_warns(tmp_path, bracket_stl, caplog,
                                                                    monkeypatch):
    # HOME under a plain file cannot hold ~/.cache, whoever runs the test (root writes read-only folders).
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("HOME", str(tmp_path / "file" / "home"))
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    caplog.set_level("WARNING", logger="binsim")
    m = load_object(bracket_stl, units="mm", n_points=16)
    (warning,) = [r for r in caplog.records if r.levelname == "WARNING"]
    assert "cannot write the hull cache" in warning.getMessage() and "\n" not in warning.getMessage()
    assert m.collision_file.is_relative_to(tmp_path / "tmp") and m.collision_file.exists()
    cfg = tiny_config()
    result = simulate.drop([m], cfg["bin"], cfg["physics"], np.random.default_rng(0))  # pybullet reads it
    assert len(result.T_world_object) == 1
    caplog.clear()
    assert load_object(bracket_stl, units="mm", n_points=16).collision_file == m.collision_file
    assert not caplog.records  # found in the fallback: neither decomposed nor warned again


def test_diameter_is_the_farthest_vertex_pair_in_bounded_memory():
    import tracemalloc

    from scipy.spatial.distance import pdist

    from binsim.objects import _diameter, builtin_names

    for name in builtin_names():  # the hull search gives the all-pairs value, to the bit
        m = load_object(name, n_points=10)
        assert m.diameter == float(pdist(m.mesh.vertices).max())
    cloud = np.random.default_rng(0).random((2_000_000, 3))  # all pairs: 16 TB
    cloud[:2] = [[0, 0, 0], [1, 1, 1]]
    tracemalloc.start()
    try:
        assert _diameter(cloud, "cloud") == np.sqrt(3)
        assert tracemalloc.get_traced_memory()[1] < 200e6
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("vertices, words", [
    ([[0, 0, 0], [50, 0, 0], [0, 50, 0]], "flat (all vertices in one plane)"),
    ([[0, 0, 0], [50, 0, 0], [0, 50, np.nan]], "'vertex 2' = [0.0, 50.0, nan]"),
])
def test_a_mesh_without_volume_or_with_nan_vertices_is_refused(tmp_path, vertices, words):
    path = tmp_path / "bad.stl"
    trimesh.Trimesh(vertices, [[0, 1, 2]], process=False).export(path)
    with pytest.raises(UsageError, match=re.escape(words)):
        load_object(path, units="mm")


def test_a_fine_sphere_gets_its_diameter_through_directions_within_the_stated_bound(caplog):
    from binsim.objects import _EXACT_HULL_VERTICES, _diameter, _diameter_by_directions

    # Every point is a hull vertex (all-pairs on the hull: minutes); two poles fix the diameter at 2.
    n = _EXACT_HULL_VERTICES + 10_000
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = i * np.pi * (3 - np.sqrt(5))
    sphere = 0.999 * np.column_stack([np.sqrt(1 - z ** 2) * np.cos(phi), np.sqrt(1 - z ** 2) * np.sin(phi), z])
    pts = np.r_[sphere, [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]]
    d, rel = _diameter_by_directions(pts)
    assert d <= 2.0 <= d * (1 + rel) and rel < 0.002
    caplog.set_level("INFO", logger="binsim")
    assert _diameter(pts, "ball.stl") == d
    assert "found through" in caplog.text


def test_a_mesh_with_more_triangles_than_binsim_needs_is_noted_and_simplify_writes_a_lighter_copy(
        tmp_path, monkeypatch, capsys):
    from binsim import objects
    from binsim.cli import main

    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=3, radius=30.0).export(path)  # 1280 triangles
    monkeypatch.setattr(objects, "HUGE_TRIANGLES", 1000)
    monkeypatch.setattr(objects, "DECOMPOSE_TRIANGLES", 300)  # the convex decomposition gets a lighter copy
    m = load_object(path, units="mm", n_points=16)
    assert any("1,280 triangles" in n and "--simplify 100000" in n for n in m.notes)
    assert m.collision_file.exists()
    assert main(["objects", "--object", str(path), "--units", "mm", "--simplify", "200"]) == 0
    small = trimesh.load(tmp_path / "ball-200.stl")
    assert 150 <= len(small.faces) <= 200 and small.is_watertight
    assert "wrote" in capsys.readouterr().out
