"""Native PPF: it finds every part of a clean scene, and each of Vidal's extensions does what it is for."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import stored, tiny_config

from binsim.dataset import StoredObject
from binsim.generate import make_scene, make_setup
from binsim.objects import load_object
from evaluate.estimators import estimator_params, make
from evaluate.estimators.pose_clustering import cluster_poses
from evaluate.estimators.ppf import (MAX_INCONSISTENT, MAX_OCCLUDED, PPF, depth_classes, scene_support,
                                     suppress_shared, visible)
from evaluate.estimators.preprocess import crop_to_bin
from evaluate.metrics import re_te_sym_batch
from evaluate.symmetry import symmetry_transforms
from scipy.spatial import cKDTree

# 640 x 512 at twice the tiny focal length, exact depth: a conrod is ~1700 points
CAMERA = ["camera.width=640", "camera.height=512", "camera.fx=825.0", "camera.fy=825.0",
          "camera.cx=319.5", "camera.cy=255.5", "sensor=ideal"]


@pytest.fixture(scope="module")
def conrod():
    return stored(load_object("conrod"))


@pytest.fixture(scope="module")
def scene():
    """Three conrods on the floor of a bin, cropped as the runner hands them over."""
    setup = make_setup(tiny_config(*CAMERA, count=(3, 3)), [load_object("conrod")])
    s, _ = make_scene(setup, 1)
    keep = crop_to_bin(s.points, s.T_world_camera, setup.config["bin"]["inner"], margin=0.005)
    return replace(s, points=s.points[keep], pixel=s.pixel[keep])


def _errors(T, scene, obj):
    """(n, k) symmetry-aware translation [m] and rotation [deg] errors of n poses against k instances."""
    G, n, k = scene.gt_T_camera_object, len(T), len(scene.gt_T_camera_object)
    re, te = re_te_sym_batch(np.repeat(T[:, :3, :3], k, 0), np.repeat(T[:, :3, 3], k, 0),
                             np.tile(G[:, :3, :3], (n, 1, 1)), np.tile(G[:, :3, 3], (n, 1)),
                             symmetry_transforms(obj.symmetries))
    return te.reshape(n, k), re.reshape(n, k)


@pytest.mark.parametrize("variant", ["vidal", "drost"])
def test_every_part_of_a_clean_scene_is_found_within_one_step_and_one_bin(conrod, scene, variant):
    params = estimator_params("ppf", "conrod")
    if variant == "drost":
        params.update(diameter_pairing=False, neighbour_bins=False, vote_flags=False, rescore=False,
                      symmetric_clustering=False, suppress_duplicates=False)
    est = make("ppf", **params).fit(conrod)
    T = np.array([h.T_camera_object for h in est.estimate(scene)])
    te, re = _errors(T, scene, conrod)
    seen = scene.visib_fract > 0.5
    assert seen.sum() >= 2
    ok = (te < est.d_dist_) & (re < 360.0 / est.n_angles)
    assert ok[:, seen].any(axis=0).all(), (te.min(axis=0), re.min(axis=0))
    if variant == "vidal":  # re-scoring and duplicate suppression rank one pose per part first
        first = ok[:seen.sum()]
        assert first.any(axis=1).all() and len(set(first.argmax(axis=1))) == seen.sum()


def test_max_reference_points_caps_the_voting(conrod, scene, monkeypatch):
    from evaluate.estimators import ppf_kernels

    used = []
    real = ppf_kernels.vote
    monkeypatch.setattr(ppf_kernels, "vote", lambda points, normals, refs, *a: used.append(len(refs)) or
                        real(points, normals, refs, *a))
    params = estimator_params("ppf", "conrod")
    make("ppf", **params).fit(conrod).estimate(scene)
    make("ppf", **{**params, "max_reference_points": 40}).fit(conrod).estimate(scene)
    assert used[0] > 40 >= used[1] > 0  # the thesis' interval alone, then the cap


def test_same_input_same_hypotheses(conrod, scene):
    params = {**estimator_params("ppf+icp", "crankshaft"), "n_poses": 5}
    a = make("ppf", **params).fit(conrod).estimate(scene)
    b = make("ppf", **params).fit(conrod).estimate(scene)
    assert len(a) == len(b) > 0
    assert all(np.array_equal(x.T_camera_object, y.T_camera_object) and x.score == y.score for x, y in zip(a, b))


def test_fit_stores_the_thesis_diameter_and_rejects_bad_parameters(conrod):
    est = make("ppf", sampling_rate=0.05).fit(conrod)
    assert est.bbox_diagonal_ == pytest.approx(np.linalg.norm(np.ptp(conrod.mesh_vertices, axis=0)))
    assert est.bbox_diagonal_ > conrod.diameter  # eq. 2.6's diam(M) is not BOP's diameter
    assert est.d_dist_ == pytest.approx(0.05 * est.bbox_diagonal_)
    # the hash table holds every ordered pair of model points once
    m = len(est.model_points_)
    assert est.offsets_[-1] == len(est.pair_alpha_) == m * (m - 1)
    for bad in ({"n_angles": 65}, {"sampling_rate": 0.0}, {"scene_ref_interval": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            make("ppf", **bad).fit(conrod)


# -- the extensions, one by one, on hand-made clouds ---------------------------------------------

def _segment_model(length, d_dist, tau=0.05):
    """Two points ``length`` apart with parallel normals, in a model whose bbox diagonal gives d_dist."""
    diagonal = d_dist / tau
    corners = np.array([[0, 0, 0], [diagonal, 0, 0]], dtype=np.float64)
    return StoredObject(name="segment", mesh_vertices=corners, mesh_faces=np.zeros((0, 3), int),
                        model_points=np.array([[0, 0, 0], [length, 0, 0]]), model_normals=np.array([[0, 0, 1.0]] * 2),
                        diameter=diagonal, symmetries={}, units_in="m", source_sha256="")


def _votes(model, scene_points, scene_normals, **switches):
    est = PPF(sampling_rate=0.05, scene_ref_interval=1, **switches).fit(model)
    return est._vote(np.asarray(scene_points, float), np.asarray(scene_normals, float))[1]


def test_neighbour_bins_recover_a_feature_moved_across_a_bin_edge():
    d = 0.01
    model = _segment_model(2.95 * d, d)           # distance bin 2, near its upper edge
    scene = np.array([[0, 0, 0], [3.05 * d, 0, 0]])  # noise moved it into bin 3
    normals = [[0, 0, 1.0]] * 2
    assert len(_votes(model, scene, normals, neighbour_bins=False)) == 0
    votes = _votes(model, scene, normals, neighbour_bins=True)
    assert votes.tolist() == [1.0, 1.0]  # each reference point finds its model pair through bin 2
    far = np.array([[0, 0, 0], [3.5 * d, 0, 0]])     # mid-bin: no neighbour is looked up
    assert len(_votes(model, far, normals, neighbour_bins=True)) == 0


def test_diameter_pairing_keeps_pairs_longer_than_the_model_out():
    d = 0.01
    model = _segment_model(19.5 * d, d)               # diam(M) = 20 d
    scene = np.array([[0, 0, 0], [20.1 * d, 0, 0]])   # just longer than diam(M): its bin's left neighbour
    normals = [[0, 0, 1.0]] * 2                       # (19) holds the model pair
    assert _votes(model, scene, normals, diameter_pairing=False).tolist() == [1.0, 1.0]
    assert len(_votes(model, scene, normals, diameter_pairing=True)) == 0


def test_vote_flags_stop_a_repeated_feature_from_voting_twice():
    rng = np.random.default_rng(3)
    d = 0.01
    points = rng.uniform(0, 8 * d, size=(12, 3))
    normals = rng.normal(size=(12, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    model = StoredObject(name="blob", mesh_vertices=np.array([[0, 0, 0], [20 * d, 0, 0]]),
                         mesh_faces=np.zeros((0, 3), int), model_points=points, model_normals=normals,
                         diameter=20 * d, symmetries={}, units_in="m", source_sha256="")
    # the scene is the model, turned (at the identity every right vote sits on the alpha = 0 bin edge),
    # plus a copy of one point nudged by a micrometre: same feature bin, same alpha_s bin
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    points_s, normals_s = points @ R.T, normals @ R.T
    scene = np.vstack([points_s, points_s[5] + 1e-6])
    scene_n = np.vstack([normals_s, normals_s[5]])
    switches = dict(neighbour_bins=False, diameter_pairing=False)
    plain = _votes(model, points_s, normals_s, vote_flags=True, **switches)
    assert plain[0] == len(points) - 1  # every pair of reference 0 votes for the right pose
    flagged = _votes(model, scene, scene_n, vote_flags=True, **switches)
    unflagged = _votes(model, scene, scene_n, vote_flags=False, **switches)
    assert flagged[0] == plain[0]          # the copy's pair with reference 0 casts no second vote
    assert unflagged[0] == plain[0] + 1    # without flags it does


def test_scene_support_counts_visible_points_near_the_scene():
    scene = np.array([[0, 0, 1.0], [0.01, 0, 1.0]])
    posed = np.array([[[0, 0, 1.001], [0.01, 0, 1.02], [0.5, 0, 1.0]]])
    mask = np.array([[True, True, False]])
    score, support = scene_support(posed, mask, cKDTree(scene), radius=0.005)
    assert score.tolist() == [1.0] and [s.tolist() for s in support] == [[0]]


def test_a_pose_explaining_the_same_surface_as_a_better_one_is_suppressed():
    support = [np.arange(0, 10), np.arange(2, 10), np.arange(6, 16), np.array([], int)]
    # the second shares all of its points with the first; the third 4 of 10, under the 0.5 limit
    assert suppress_shared(support, 20).tolist() == [0, 2]
    assert suppress_shared(support, 20, max_shared=1.0).tolist() == [0, 1, 2]


def test_visible_keeps_points_facing_the_camera():
    points = np.array([[0, 0, 0.0], [0, 0, 0.0]])
    normals = np.array([[0, 0, -1.0], [0, 0, 1.0]])  # towards and away from a camera on -z of the part
    T = np.eye(4)[None].copy()
    T[0, 2, 3] = 1.0
    posed, mask = visible(points, normals, T)
    assert mask.tolist() == [[True, False]] and np.allclose(posed[0, :, 2], 1.0)


def test_filter_classes_by_depth_against_the_scene():
    K = np.array([[100.0, 0, 15.5], [0, 100.0, 15.5], [0, 0, 1]])
    depth = np.full((32, 32), 1.0)
    depth[:, :4] = 0.0  # no return
    grid = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 5), np.linspace(-0.05, 0.05, 5)), -1).reshape(-1, 2)
    def at(z):
        return np.hstack([grid * z, np.full((25, 1), z)])[None]
    mask = np.ones((1, 25), bool)
    for z, occ, inc in [(1.0, 0.0, 0.0), (1.05, 1.0, 0.0), (0.95, 0.0, 1.0)]:  # on, behind, floating in front
        o, i = depth_classes(at(z), mask, depth, K, threshold=0.01)
        assert (o[0], i[0]) == (occ, inc), z
    o, i = depth_classes(at(1.0) - [0.2, 0, 0], mask, depth, K, threshold=0.01)  # on pixels without return
    assert o[0] > 0 and i[0] == 0
    assert MAX_OCCLUDED == 0.90 and MAX_INCONSISTENT == 0.15  # Vidal et al., as the thesis quotes them


def test_the_filter_rejects_a_pose_floating_in_front_of_the_surface(conrod, scene):
    est = make("ppf", **{**estimator_params("ppf", "conrod"), "filter": True, "rescore": True,
                         "filter_threshold_mm": 5.0}).fit(conrod)
    k = int(np.argmax(scene.visib_fract))
    true = scene.gt_T_camera_object[k]
    lifted = true.copy()
    lifted[:3, 3] *= 0.95  # 5 % nearer the camera, along the ray
    fine = np.asarray(scene.points, float)
    T, score = est._postprocess(np.array([lifted, true]), np.array([2.0, 1.0]), fine, scene)
    assert len(T) == 1 and np.array_equal(T[0], true)


# -- clustering --------------------------------------------------------------------------------------

def test_poses_equal_up_to_a_symmetry_form_one_cluster(conrod):
    syms = symmetry_transforms(conrod.symmetries)
    assert len(syms) > 1
    centre = conrod.model_points.mean(axis=0)
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 1.0]
    poses = np.array([T, T @ syms[1]])
    _, plain = cluster_poses(poses, [2.0, 1.0], 0.01, np.radians(15))
    assert plain.tolist() == [2.0, 1.0]  # raw rotations: 180 deg apart
    merged_T, merged = cluster_poses(poses, [2.0, 1.0], 0.01, np.radians(15), syms, centre)
    assert merged.tolist() == [3.0] and np.allclose(merged_T[0], T, atol=1e-9)
