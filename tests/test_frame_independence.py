"""Scores do not depend on where a mesh's origin lies (issue 25): the same scenes and poses, expressed in a
mesh frame whose origin is 1 m away from the part and turned, score the same through
``score.object_tables``, ``score.scene_records`` and ``score.summarize``.

A frame F (the new mesh frame in the old one) maps everything consistently: points p' = F^-1 p (mesh
vertices, model points, symmetry offsets), poses T' = T F (ground truth and estimates) and symmetries
S' = F^-1 S F, so every posed point T' p' = T p is where it was.
"""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from binsim.generate import make_scene, make_setup
from binsim.objects import load_object
from conftest import stored, tiny_config
from evaluate import recall, score
from evaluate.centre import surface_centroid
from evaluate.operating_point import OperatingPoint

# conrod: a flip, its centre 15 mm from its origin; pipe: continuous + flip, centred on its origin.
PARTS = ("conrod", "pipe")
F = np.eye(4)
F[:3, :3] = Rotation.from_rotvec([0.4, -0.9, 0.3]).as_matrix()
F[:3, 3] = [0.6, -0.48, 0.64]  # 1 m
# Rotation [deg] and translation [mm] of the perturbed estimates, about and at the part's centre: from nearly
# exact to beyond the 40 mm / 30 deg operating point and BOP's thresholds, none on a threshold of the curves
# (whole mm, half degrees). None is exactly on its ground truth: re there is arccos's rounding (about 1e-6 deg).
PERTURBATIONS = ((0.7, 0.6), (2.3, 3.3), (6.2, 9.4), (12.3, 18.3), (20.3, 30.4), (27.3, 38.3), (35.3, 45.4),
                 (50.3, 80.3))


def _moved_points(p):
    """(n, 3) points p' = F^-1 p."""
    return (np.asarray(p, dtype=np.float64) - F[:3, 3]) @ F[:3, :3]


def _moved_object(o):
    """A StoredObject (metres) expressed in the frame F."""
    Finv = np.linalg.inv(F)
    sym = {"discrete": [(Finv @ np.reshape(m, (4, 4)) @ F).ravel().tolist() for m in o.symmetries["discrete"]],
           "continuous": [{"axis": (np.asarray(c["axis"], float) @ F[:3, :3]).tolist(),
                           "offset": _moved_points([c["offset"]])[0].tolist()} for c in o.symmetries["continuous"]]}
    return dataclasses.replace(o, mesh_vertices=_moved_points(o.mesh_vertices),
                               model_points=_moved_points(o.model_points), symmetries=sym,
                               model_normals=np.asarray(o.model_normals, np.float64) @ F[:3, :3])


def _perturbed(T, centre, angle, shift, rng):
    """``T`` turned by ``angle`` [deg] about its posed ``centre`` and moved by ``shift`` [mm], random directions."""
    axis, direction = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    E = T.copy()
    D = Rotation.from_rotvec(np.radians(angle) * axis).as_matrix()
    pivot = T[:3, :3] @ centre + T[:3, 3]
    E[:3, :3] = D @ T[:3, :3]
    E[:3, 3] = D @ (T[:3, 3] - pivot) + pivot + direction * shift * 1e-3
    return E


def _hypotheses(scene, objects, rng):
    """Per instance perturbed estimates (from a random one of PERTURBATIONS on, so some instances have no right
    one), a pipe at a symmetric pose, and false positives (random rotations near the pile, some under the other
    part's name); scores fall with the error, noisily, so BOP's best-scored hypotheses are mostly near ones."""
    centres = {n: surface_centroid(o.mesh_vertices, o.mesh_faces) for n, o in objects.items()}
    hyps = []
    for name, T in zip(scene.gt_object, scene.gt_T_camera_object):
        for level in range(rng.integers(len(PERTURBATIONS)), len(PERTURBATIONS)):
            hyps.append((name, _perturbed(T, centres[name], *PERTURBATIONS[level], rng), np.exp(-level / 3)))
        if name == "pipe":  # flipped end over end: its symmetry makes it nearly exact
            flip = T @ np.reshape(objects[name].symmetries["discrete"][0], (4, 4))
            hyps.append((name, _perturbed(flip, centres[name], 1.3, 1.3, rng), 0.8))
    for _ in range(4):
        E = scene.gt_T_camera_object[rng.integers(len(scene.gt_object))].copy()
        E[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        E[:3, 3] += rng.uniform(-0.05, 0.05, 3)
        hyps.append((PARTS[rng.integers(2)], E, 0.3))
    return [(name, E, float(score * rng.uniform(0.5, 1.0))) for name, E, score in hyps]


@pytest.fixture(scope="module")
def frames():
    """Two tiny scenes of conrods and pipes with their hypotheses, in the mesh frame and in F: {frame: (objects,
    scenes, hypotheses)}."""
    models = [load_object(p, n_points=500) for p in PARTS]
    setup = make_setup(tiny_config("seed=3", "bin.inner=[0.3, 0.25, 0.2]", count=(6, 6)), models)
    scenes = [make_scene(setup, i)[0] for i in range(2)]
    objects = {m.name: stored(m) for m in models}
    rng = np.random.default_rng(0)
    hyps = [_hypotheses(s, objects, rng) for s in scenes]
    moved = {n: _moved_object(o) for n, o in objects.items()}
    moved_scenes = [dataclasses.replace(s, gt_T_camera_object=s.gt_T_camera_object @ F,
                                        gt_T_world_object=s.gt_T_world_object @ F) for s in scenes]
    moved_hyps = [[(n, E @ F, p) for n, E, p in h] for h in hyps]
    return {"mesh": (objects, scenes, hyps), "F": (moved, moved_scenes, moved_hyps)}


def _records(objects, scenes, hyps, tables=None):
    tables = score.object_tables(objects) if tables is None else tables
    return [r for s, h in zip(scenes, hyps) for r in score.scene_records(s, h, tables)]


def _assert_close(a, b, where="summary"):
    """Nested dicts of numbers and arrays equal to 1e-9 (inf and NaN in the same places)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_close(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (str, type(None))):
        assert a == b, where
    else:
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9, err_msg=where)


def test_the_centre_moves_with_the_mesh(frames):
    for name, o in frames["mesh"][0].items():
        moved = frames["F"][0][name]
        c = surface_centroid(o.mesh_vertices, o.mesh_faces)
        assert np.linalg.norm(surface_centroid(moved.mesh_vertices, moved.mesh_faces) - c) > 0.9  # the origin moved
        np.testing.assert_allclose(surface_centroid(moved.mesh_vertices, moved.mesh_faces), _moved_points([c])[0],
                                   atol=1e-12)


def test_scores_are_the_same_in_a_mesh_frame_1_m_off_and_turned(frames):
    a, b = _records(*frames["mesh"]), _records(*frames["F"])
    assert len(a) == len(b) == 4
    for ra, rb in zip(a, b):
        for key in ("cost", "te", "re", "mssd", "mspd", "vsd", "inst_hyp", "inst_hyp_greedy", "hyp_cheapest",
                    "bop_top"):
            _assert_close(ra[key], rb[key], f"{ra['object']} scene {ra['scene']}: {key}")
    op = OperatingPoint()
    summary = score.summarize(a, op)
    _assert_close(summary, score.summarize(b, op))
    # The hypotheses span the thresholds: over both parts, neither all right nor all wrong.
    pooled = [recall.total_recall(a, op), recall.total_recall(a, op, matching="greedy"),
              *recall.bop19_scores(a, op).values()]
    assert all(0.1 < x < 0.9 for x in pooled), pooled


def test_about_the_origin_the_same_poses_would_score_otherwise(frames):
    # The pre-fix scoring in the frame whose origin is 1 m off: te at the mesh origin and the pre-checks
    # about it (a centre at the origin; VSD's bounding sphere of half a diameter there).
    objects, scenes, hyps = frames["F"]
    tables = {n: {**t, "centre": np.zeros(3), "radius": 0.5 * t["diameter"]}
              for n, t in score.object_tables(objects).items()}
    before, after = _records(objects, scenes, hyps, tables), _records(*frames["F"])
    assert max(np.nanmax(np.abs(a["te"] - b["te"])) for a, b in zip(before, after)) > 100.0
    assert recall.total_recall(before) < recall.total_recall(after)
    old, new = recall.bop19_scores(before), recall.bop19_scores(after)
    assert old["ar_mssd"] < new["ar_mssd"] and old["ar_vsd"] < new["ar_vsd"]
