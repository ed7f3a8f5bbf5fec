"""The awkward-mesh corpus (issue 16): real-CAD troubles made by code, run through ``binsim objects`` and
``binsim generate --scenes 2``, which must never abort and never write a silently empty dataset.

Each mesh is a class of defect seen on users' files: an origin far from the geometry, parts
thinner than a millimetre, tiny parts, open and multi-body shells, inverted or duplicated faces,
a dense 30k-triangle part, long needles. The hull cache is shared by the module (one decomposition
per mesh), so ``objects`` pays for it and ``generate`` reuses it.
"""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from binsim import dataset
from binsim.cli import main as binsim_main
from binsim.objects import load_object
from binsim.paths import CAD_DIR
from conftest import TINY_CAMERA, stored
from evaluate import metrics, recall, score
from evaluate.centre import surface_centroid
from evaluate.operating_point import OperatingPoint
from evaluate.symmetry import symmetry_transforms


def _off_origin():
    m = trimesh.load(CAD_DIR / "conrod.stl")
    m.apply_translation([730.0, -250.0, 90.0])  # a bar's origin 0.73 m from its geometry
    return m


def _open_shell():
    tube = trimesh.creation.cylinder(radius=20, height=60, sections=48)
    keep = np.abs(tube.face_normals[:, 2]) < 0.5  # both caps left out: holes too large to fill
    return trimesh.Trimesh(tube.vertices, tube.faces[keep])


def _multi_body():
    a, b = trimesh.creation.box([40, 20, 10]), trimesh.creation.cylinder(radius=8, height=30, sections=32)
    b.apply_translation([50, 0, 0])  # two bodies, apart, in one file
    return trimesh.util.concatenate([a, b])


def _intersecting_bodies():
    a, b = trimesh.creation.box([60, 12, 12]), trimesh.creation.box([12, 60, 12])
    return trimesh.util.concatenate([a, b])  # a cross of two un-joined boxes: self-intersecting soup


def _inverted():
    box = trimesh.creation.box([50, 30, 20])
    return trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)


def _duplicated_and_degenerate():
    box = trimesh.creation.box([50, 30, 20])
    faces = np.vstack([box.faces, box.faces[:4], [[0, 0, 1], [2, 2, 2]]])
    return trimesh.Trimesh(box.vertices, faces, process=False)


def _bracket():
    a = trimesh.creation.box([120, 30, 12])
    b = trimesh.creation.box([30, 80, 12])
    b.apply_translation([45, 25, 0])
    hole = trimesh.creation.cylinder(radius=6, height=20, sections=32)
    hole.apply_translation([-30, 0, 0])
    return trimesh.boolean.difference([trimesh.boolean.union([a, b], engine="manifold"), hole], engine="manifold")


def _dense_torus():
    return trimesh.creation.torus(major_radius=40, minor_radius=10, major_sections=250, minor_sections=60)


def _needle():
    return trimesh.creation.cylinder(radius=1.5, height=120, sections=24)


# name -> (mesh in mm, what a user would expect of it)
CORPUS = {
    "off-origin": _off_origin,
    "thin-disk": lambda: trimesh.creation.cylinder(radius=30, height=0.4, sections=96),
    "thin-ring": lambda: trimesh.creation.annulus(r_min=40, r_max=48, height=0.8, sections=96),
    "thin-plate": lambda: trimesh.creation.box([100, 70, 0.5]),
    "tiny": lambda: trimesh.creation.box([3, 2, 1.5]),
    "open-shell": _open_shell,
    "multi-body": _multi_body,
    "intersecting": _intersecting_bodies,
    "inverted": _inverted,
    "duplicated": _duplicated_and_degenerate,
    "bracket": _bracket,
    "dense-torus": _dense_torus,
    "needle": _needle,
}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("awkward")
    paths = {}
    for name, make in CORPUS.items():
        paths[name] = d / f"{name}.stl"
        make().export(paths[name])
    return paths


@pytest.fixture(scope="module", autouse=True)
def hull_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


def test_the_corpus_is_at_least_ten_meshes_of_the_kinds_the_issue_names(corpus):
    assert len(corpus) >= 10
    sizes = {name: len(trimesh.load(p).faces) for name, p in corpus.items()}
    assert sizes["dense-torus"] >= 30_000
    assert not trimesh.load(corpus["open-shell"]).is_watertight
    assert len(trimesh.load(corpus["multi-body"]).split(only_watertight=False)) == 2


@pytest.mark.parametrize("name", CORPUS)
def test_objects_then_generate_never_abort_nor_write_a_silently_empty_dataset(name, corpus, tmp_path, capsys,
                                                                              caplog):
    mesh = str(corpus[name])
    assert binsim_main(["objects", "--object", mesh, "--units", "mm"]) == 0
    listed = capsys.readouterr().out
    assert name in listed and "size m" in listed
    out = tmp_path / "d.h5"
    code = binsim_main(["generate", "--object", mesh, "--units", "mm", "--scenes", "2", "--out", str(out),
                        "--quiet", "--workers", "1", "--set", "count=[3, 3]",
                        *[a for s in TINY_CAMERA for a in ("--set", s)]])
    err = capsys.readouterr().err
    assert code == 0 and "Traceback" not in err, err
    with dataset.open(out) as ds:
        visible = [bool(np.any(s.visib_fract >= 0.1)) for s in ds]
    assert len(visible) == 2
    assert all(visible) or "no part is at least 10% visible" in caplog.text  # never silently empty


def test_an_off_centre_origin_lands_in_the_bin_and_scores_by_its_geometry(corpus):
    # Spawned by its geometry, not its origin 0.77 m away: every part stays in the bin.
    from binsim.generate import make_scene, prepare

    setup = prepare([str(corpus["off-origin"])], sets=TINY_CAMERA + ["count=[6, 6]"], units="mm")
    scene, _ = make_scene(setup, 0)
    assert scene.attrs["n_dropped"] == 0 and len(scene.gt_object) == 6
    # Scored as a scene: each instance's estimate is turned 3 degrees about the part's centre and moved
    # 10 mm. At the origin, 0.77 m away, the turn alone moves it 40 mm (te was 40-50 mm there: wrong at the
    # 40 mm operating point); te is measured at the centre, and MSSD and VSD are computed.
    (obj,) = (stored(m) for m in setup.models)
    tables = score.object_tables({obj.name: obj})
    centre = tables[obj.name]["centre"] / 1000
    assert np.linalg.norm(centre) > 0.75
    hyps = []
    for T in scene.gt_T_camera_object:
        D = Rotation.from_rotvec(np.radians(3.0) * np.array([0.0, 0.6, 0.8])).as_matrix()
        E, pivot = T.copy(), T[:3, :3] @ centre + T[:3, 3]
        E[:3, :3], E[:3, 3] = D @ T[:3, :3], D @ (T[:3, 3] - pivot) + pivot + [0.0, 0.01, 0.0]
        hyps.append((obj.name, E, 1.0))
    (rec,) = score.scene_records(scene, hyps, tables)
    np.testing.assert_allclose(rec["inst_te"], 10.0, atol=1e-6)
    assert np.allclose(rec["inst_re"], 3.0) and recall.total_recall([rec], OperatingPoint(min_visib=0.0)) == 1.0
    assert np.isfinite(rec["inst_mssd"]).all() and (rec["vsd"].min(axis=(1, 2)) < 1.0).all()  # rendered


def test_generate_shows_what_objects_notes(corpus, tmp_path, caplog):
    assert binsim_main(["generate", "--object", str(corpus["open-shell"]), "--units", "mm", "--scenes", "1",
                        "--out", str(tmp_path / "d.h5"), "--quiet", "--workers", "1", "--set", "count=[1, 1]",
                        *[a for s in TINY_CAMERA for a in ("--set", s)]]) == 0
    err = caplog.text  # the CLI's notices are log records (one "binsim: ..." line each on a terminal)
    assert "open-shell: not watertight (holes left open)" in err
    assert "open-shell: no symmetries declared; detected" in err


def test_a_symmetric_part_with_its_origin_100_mm_off_scores_zero_for_a_symmetric_pose(tmp_path):
    # A ring whose origin is 100 mm from its axis: its detected symmetries carry the offset, so a
    # pose turned about the ring's own axis (or flipped about its centre) is an exact estimate.
    ring = trimesh.creation.annulus(r_min=30, r_max=40, height=6, sections=128)
    ring.apply_translation([100.0, 0.0, 0.0])
    ring.export(tmp_path / "ring.stl")
    m = load_object(tmp_path / "ring.stl", units="mm", n_points=512)
    assert m.symmetries["continuous"] and np.allclose(m.symmetries["continuous"][0]["offset"][:2], [0.1, 0.0],
                                                      atol=1e-4)
    syms = symmetry_transforms(m.symmetries)
    R_gt, t_gt = np.eye(3), np.array([0.0, 0.0, 1.0])
    pts = m.mesh.vertices
    half_turn = syms[np.argmin(np.linalg.norm(syms[:, :3, :3] - np.diag([-1.0, -1.0, 1.0]), axis=(1, 2)))]
    flipped = syms[np.argmin(syms[:, 2, 2])]
    for S in (half_turn, flipped):
        R_est, t_est = R_gt @ S[:3, :3], R_gt @ S[:3, 3] + t_gt
        re, te = metrics.re_te_sym(R_est, t_est, R_gt, t_gt, syms)
        assert re < 1e-6 and te < 1e-9
        assert metrics.mssd(R_est, t_est, R_gt, t_gt, pts, syms) < 1e-9
    # Scored about the mesh origin instead (the offset dropped), the half turn would be 200 mm off.
    assert np.isclose(np.linalg.norm(half_turn[:3, 3]), 0.2, atol=1e-4)
    # Through a scene's scoring: the half turn's origin is 200 mm (2.5 diameters) from the ground truth's, so
    # MSSD's pre-check about the origins (bop_toolkit's) skips it; about the ring's centre it stays exact.
    poses = np.stack([R_gt @ S[:3, :3] for S in (half_turn, flipped)]), np.stack([R_gt @ S[:3, 3] + t_gt
                                                                                  for S in (half_turn, flipped)])
    centre = surface_centroid(m.mesh.vertices, m.mesh.faces)
    assert np.allclose(centre, [0.1, 0.0, 0.0], atol=1e-6)
    args = (*poses, [0.9, 0.8], R_gt[None], t_gt[None], [1.0], pts, syms, m.diameter)
    rec = recall.evaluate_scene(*args, centre=centre)
    assert rec["mssd"].max() < 1e-9 and rec["te"].max() < 1e-9
    assert np.isinf(recall.evaluate_scene(*args)["mssd"][0, 0])


@pytest.mark.parametrize("part, outcome, code", [
    ("conrod", "conrod (0.24 x 0.7 x 2 m) is longer than the 0.8x0.6 m bin opening", 0),
    ("brake_disc", "brake_disc (0.42 x 2.4 x 2.4 m) does not fit the 0.8x0.6 m bin opening", 2)])
def test_a_unit_ten_times_too_large_is_warned_or_refused(part, outcome, code, tmp_path, capsys, caplog):
    # mm files read as cm: a 2 m conrod can only stand in the bin, a 2.4 m disc cannot enter it.
    got = binsim_main(["generate", "--object", str(CAD_DIR / f"{part}.stl"), "--units", "cm", "--scenes", "1",
                       "--out", str(tmp_path / "d.h5"), "--quiet", "--workers", "1", "--set", "count=[1, 1]",
                       *[a for s in TINY_CAMERA for a in ("--set", s)]])
    err = capsys.readouterr().err + caplog.text
    assert outcome in err and "--units cm overrides the sidecar's units mm" in err
    assert got == code
