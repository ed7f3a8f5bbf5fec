"""evaluate.recall: per-scene records, top-1 / total recall, curves, histograms and BOP AR_MSSD."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import bop_reference as bop
from evaluate import recall
from evaluate.operating_point import OperatingPoint
from evaluate.symmetry import symmetry_transforms

FLIP_X = [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
PIPE = {"discrete": [FLIP_X], "continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}


def cube(edge=10.0, n=5):
    """Points on a grid over the six faces of an axis-aligned cube centred at the origin [mm]."""
    g = np.linspace(-edge / 2, edge / 2, n)
    u, v = (a.ravel() for a in np.meshgrid(g, g))
    faces = []
    for axis in range(3):
        for side in (-edge / 2, edge / 2):
            f = np.insert(np.c_[u, v], axis, side, axis=1)
            faces.append(f)
    return np.unique(np.concatenate(faces), axis=0)


def pipe_points(rng, n=200, radius=20.0, half_height=40.0):
    a = rng.uniform(0, 2 * np.pi, n)
    return np.c_[radius * np.cos(a), radius * np.sin(a), rng.uniform(-half_height, half_height, n)]


def diameter(pts):
    return float(np.linalg.norm(pts[:, None] - pts[None], axis=2).max())


def identity_poses(x):
    """Unrotated poses at the given x positions, 500 mm in front of the camera."""
    x = np.asarray(x, float)
    return np.tile(np.eye(3), (len(x), 1, 1)), np.c_[x, np.zeros(len(x)), np.full(len(x), 500.0)]


@pytest.fixture
def two_cubes():
    """Instances A (x=0) and B (x=20) of a 10 mm cube; hypothesis 0 (score 0.9) sits between
    them at x=7, hypothesis 1 (score 0.5) exactly on A. Greedy gives A to hypothesis 0 and
    leaves B empty; Hungarian gives A to hypothesis 1 and B to hypothesis 0 (te 13 mm)."""
    pts = cube()
    R_est, t_est = identity_poses([7.0, 0.0])
    R_gt, t_gt = identity_poses([0.0, 20.0])
    return recall.evaluate_scene(R_est, t_est, [0.9, 0.5], R_gt, t_gt, [0.9, 0.9], pts, np.eye(4)[None],
                                 diameter(pts), object_name="cube")


def test_hungarian_beats_greedy_and_both_are_reported(two_cubes):
    rec = two_cubes
    assert rec["cost"][0, 0] < rec["cost"][0, 1] < rec["cost_cap"] == rec["cost"][1, 1]
    assert rec["inst_hyp"].tolist() == [1, 0]
    assert rec["inst_hyp_greedy"].tolist() == [0, -1]
    assert rec["hyp_inst"].tolist() == [1, 0]
    np.testing.assert_allclose(rec["inst_te"], [0.0, 13.0])
    np.testing.assert_allclose(rec["inst_re"], [0.0, 0.0], atol=1e-5)
    assert recall.total_recall([rec]) == 1.0
    assert recall.total_recall([rec], matching="greedy") == 0.5
    # The top hypothesis is compared with its cheapest instance, A: te 7 mm.
    assert rec["hyp_cheapest"].tolist() == [0, 0]
    np.testing.assert_allclose(rec["hyp_te"], [7.0, 0.0])
    assert recall.top1_recall([rec]) == 1.0
    assert recall.top1_recall([rec], OperatingPoint(tau_trans=7.0)) == 0.0  # strict <
    assert recall.total_recall([rec], OperatingPoint(tau_trans=13.0)) == 0.5
    # Both poses are right for the instance Hungarian gave them; at 13 mm (strict <) only hypothesis 1.
    assert recall.precision([rec]) == 1.0
    assert recall.precision([rec], OperatingPoint(tau_trans=13.0)) == 0.5


def test_a_first_call_without_a_pose_is_a_top1_miss(two_cubes):
    # The record's flag (from the results sidecar): the scene's first call of a single-pose estimator
    # returned nothing, so its best-scored hypothesis is a later pick, however right it is.
    missed = {**two_cubes, "top1_miss": True}
    assert recall.top1_recall([two_cubes]) == 1.0 and recall.top1_recall([{**two_cubes, "top1_miss": False}]) == 1.0
    assert recall.top1_recall([missed]) == 0.0 and recall.top1_recall([missed, two_cubes]) == 0.5
    assert recall.recall_curves([missed], kind="top1")["recall_vs_trans"].max() == 0.0
    assert recall.error_histograms([missed], kind="top1")["te"].size == 0
    assert recall.total_recall([missed]) == recall.total_recall([two_cubes])  # only top-1 changes
    # A scene without a counted instance stays out, flagged or not.
    assert np.isnan(recall.top1_recall([{**missed, "visib_fract": np.array([0.05, 0.05])}]))


@pytest.fixture
def pipes():
    """A pipe (continuous + flip symmetry) in three instances; visib 0.8, 0.05, 0.5.

    Hypothesis 0 (score 0.3): instance 0 flipped and turned 100 deg about its axis, 5 mm off.
    Hypothesis 1 (score 0.9): instance 1 exactly. Hypothesis 2 (score 0.6): 400 mm away from all.
    """
    rng = np.random.default_rng(11)
    pts = pipe_points(rng)
    syms = symmetry_transforms(PIPE)
    R_gt = Rotation.random(3, random_state=2).as_matrix()
    t_gt = np.array([[0.0, 0.0, 600.0], [120.0, 0.0, 620.0], [0.0, 130.0, 610.0]])
    turn = Rotation.from_rotvec([0, 0, np.radians(100)]).as_matrix() @ np.reshape(FLIP_X, (4, 4))[:3, :3]
    R_est = np.stack([R_gt[0] @ turn, R_gt[1], R_gt[2]])
    t_est = np.stack([t_gt[0] + [3.0, 4.0, 0.0], t_gt[1], [400.0, 400.0, 600.0]])
    return recall.evaluate_scene(R_est, t_est, [0.3, 0.9, 0.6], R_gt, t_gt, [0.8, 0.05, 0.5], pts, syms,
                                 diameter(pts), object_name="pipe"), pts, syms


def test_precision_counts_every_hypothesis_and_every_instance(pipes):
    """Hypothesis 1 hits instance 1 (5 % visible: it counts all the same), 0 hits instance 0 by symmetry,
    2 is 400 mm from everything."""
    rec, _, _ = pipes
    assert recall.precision([rec]) == pytest.approx(2 / 3)
    assert np.isnan(recall.precision([]))


def test_symmetric_scene_by_hand(pipes):
    rec, pts, syms = pipes
    assert rec["inst_hyp"].tolist() == [0, 1, -1]
    assert rec["hyp_inst"].tolist() == [0, 1, -1]
    assert rec["hyp_cheapest"].tolist() == [0, 1, -1]
    np.testing.assert_allclose(rec["inst_te"][:2], [5.0, 0.0], atol=1e-9)
    # 100 deg is 87.5 steps of 360/315 deg: the nearest discretised rotation is half a step away.
    assert rec["inst_re"][0] == pytest.approx(180 / 315, rel=1e-9) and rec["inst_re"][1] < 1e-5
    assert np.isnan(rec["inst_te"][2]) and np.isnan(rec["inst_cost"][2]) and np.isnan(rec["hyp_mssd"][2])
    assert rec["mssd"][1, 1] == pytest.approx(0.0, abs=1e-9)
    assert np.isinf(rec["mssd"][2]).all() and np.isinf(rec["mssd"][0, 1:]).all()
    # Instance 1 (5 % visible) counts only with min_visib = 0.
    assert recall.total_recall([rec]) == 0.5
    assert recall.total_recall([rec], OperatingPoint(min_visib=0.0)) == pytest.approx(2 / 3)
    assert recall.total_recall([rec], OperatingPoint(min_visib=0.5)) == 0.5  # visib_fract >= min_visib counts
    # The best-scored hypothesis is right, but on an instance that does not count.
    assert recall.top1_recall([rec]) == 0.0
    assert recall.top1_recall([rec], OperatingPoint(min_visib=0.0)) == 1.0


def test_records_agree_with_the_reference_definitions():
    rng = np.random.default_rng(21)
    pts = rng.normal(0, 12, (80, 3)) * [2.0, 1.0, 1.0]
    syms = symmetry_transforms(PIPE, max_sym_disc_step=0.3)
    ref_syms = [{"R": T[:3, :3], "t": T[:3, 3].reshape(3, 1)} for T in syms]
    k, h = 6, 9
    R_gt = Rotation.random(k, random_state=3).as_matrix()
    t_gt = np.c_[rng.uniform(-60, 60, (k, 2)), rng.uniform(500, 560, k)]
    pick = rng.integers(k, size=h)
    R_est = R_gt[pick] @ Rotation.from_rotvec(rng.normal(0, 0.2, (h, 3))).as_matrix()
    t_est = t_gt[pick] + rng.normal(0, 8, (h, 3))
    scores, visib = rng.random(h), rng.random(k)
    d = diameter(pts)
    rec = recall.evaluate_scene(R_est, t_est, scores, R_gt, t_gt, visib, pts, syms, d)
    pairs = [(i, j) for i in range(h) for j in range(k)]
    ref = {name: np.array([f(R_est[i], t_est[i], R_gt[j], t_gt[j]) for i, j in pairs]).reshape(h, k, -1)
           for name, f in {"rete": lambda *p: bop.re_te_sym(*p, ref_syms),
                           "mssd": lambda *p: [bop.mssd(*p, pts, ref_syms)],
                           "cost": lambda *p: [bop.thesis_cost(*p, pts)]}.items()}
    np.testing.assert_allclose(rec["re"], ref["rete"][..., 0], rtol=1e-9)
    np.testing.assert_allclose(rec["te"], ref["rete"][..., 1], rtol=1e-9)
    np.testing.assert_allclose(rec["cost"], np.minimum(ref["cost"][..., 0], d / 2), rtol=1e-9)
    assert rec["cost_cap"] == d / 2
    mssd = ref["mssd"][..., 0]
    near = mssd < rec["mssd_max"]
    assert near.any() and not near.all()
    np.testing.assert_allclose(rec["mssd"][near], mssd[near], rtol=1e-9)
    assert np.isinf(rec["mssd"][~near]).all()
    # AR_MSSD as BOP's scoring computes it, from the reference errors.
    expected = bop.bop_mssd_ar([{"mssd": mssd, "scores": scores, "visib_fract": visib, "diameter": d}],
                               recall.BOP_THRESHOLDS["mssd"], 0.1)
    assert recall.bop_average_recall([rec], "mssd") == pytest.approx(expected, abs=1e-15)


def test_bop_mssd_recall_by_hand():
    # diameter 100 -> thresholds 5, 10, ..., 50 mm; instance 2 is not visible enough; only the
    # two best-scored hypotheses are kept (two valid instances), so hypothesis 2 never plays.
    rec = {"diameter": 100.0, "mssd_max": 50.0, "visib_fract": np.array([0.5, 0.5, 0.01]),
           "scores": np.array([0.9, 0.8, 0.7]),
           "mssd": np.array([[12.0, 30.0, 1.0], [8.0, np.inf, np.inf], [1.0, 1.0, 1.0]])}
    # Greedy: at 5 nothing; at 10 hypothesis 1 takes instance 0; from 15 on hypothesis 0 takes
    # instance 0 first and hypothesis 1 has nothing left below the threshold.
    assert recall.bop_average_recall([rec], "mssd") == pytest.approx(9 / 20)
    assert bop.bop_mssd_ar([rec], recall.BOP_THRESHOLDS["mssd"], 0.1) == pytest.approx(9 / 20)
    assert recall.bop_average_recall([rec], "mssd", thresholds=[0.1]) == 0.5
    with pytest.raises(ValueError, match="mssd_max"):
        recall.bop_average_recall([rec], "mssd", thresholds=[0.6])


def test_curves_and_histograms(two_cubes, pipes):
    records = [two_cubes, pipes[0]]
    curves = recall.recall_curves(records)
    assert curves["tau_trans"].tolist() == list(np.linspace(0, 100, 101))
    assert curves["tau_rot"][-1] == 45.0 and len(curves["tau_rot"]) == 91
    for key in ("recall_vs_trans", "recall_vs_rot"):
        assert curves[key][0] == 0.0 and np.all(np.diff(curves[key]) >= 0)
    assert curves["recall_vs_trans"][40] == recall.total_recall(records)
    # Targets: cube A (te 0), cube B (te 13), pipe 0 (te 5), pipe 2 (unassigned) -> 3/4 above 13 mm.
    assert curves["recall_vs_trans"][[0, 1, 5, 6, 13, 14, 100]].tolist() == [0, 0.25, 0.25, 0.5, 0.5, 0.75, 0.75]
    # Top-1 targets: the cube (te 7 mm, re 0) and the pipe, whose top-1 instance does not count.
    top1 = recall.recall_curves(records, kind="top1", tau_trans=[5.0, 7.5], tau_rot=[0.0, 1.0])
    assert top1["recall_vs_trans"].tolist() == [0.0, 0.5]
    assert top1["recall_vs_rot"].tolist() == [0.0, 0.5]
    hist = recall.error_histograms(records)
    np.testing.assert_allclose(np.sort(hist["te"]), [0.0, 5.0, 13.0], atol=1e-9)
    assert len(hist["re"]) == 3 and hist["re"].max() == pytest.approx(180 / 315)
    assert len(recall.error_histograms(records, te_max=10.0)["te"]) == 2


def test_empty_cases():
    pts = cube()
    none = np.zeros((0, 3, 3)), np.zeros((0, 3))
    R, t = identity_poses([0.0])
    no_hyp = recall.evaluate_scene(*none, [], R, t, [1.0], pts, np.eye(4)[None], 17.0)
    no_inst = recall.evaluate_scene(R, t, [1.0], *none, [], pts, np.eye(4)[None], 17.0)
    assert no_hyp["inst_hyp"].tolist() == [-1] and no_inst["hyp_cheapest"].tolist() == [-1]
    assert recall.top1_recall([no_hyp]) == 0.0 and recall.total_recall([no_hyp]) == 0.0
    assert np.isnan(recall.top1_recall([no_inst])) and np.isnan(recall.total_recall([]))
    assert np.isnan(recall.bop_average_recall([no_inst], "mssd"))
    assert np.isnan(recall.recall_curves([no_inst])["recall_vs_rot"]).all()


def test_group_by_object(two_cubes, pipes):
    groups = recall.group_by_object([two_cubes, pipes[0], two_cubes])
    assert list(groups) == ["cube", "pipe"] and len(groups["cube"]) == 2


@pytest.mark.parametrize("change, match", [
    ({"scores": [1.0]}, r"scores must have shape \(2,\)"),
    ({"visib_fract": [0.5, 1.5]}, r"visib_fract must lie in \[0, 1\]"),
    ({"diameter": -1.0}, "diameter must be a positive scalar"),
    ({"cost_cap": 0.0}, "cost_cap must be a positive scalar"),
    ({"t_est": np.zeros((2, 4))}, r"t_est must have shape \(n, 3\)"),
    ({"R_gt": np.stack([np.eye(3), -np.eye(3)])}, r"R_gt\[1\] must be a rotation matrix"),
    ({"syms": np.eye(4)}, "syms must have shape"),
])
def test_evaluate_scene_rejects_bad_input(change, match):
    R, t = identity_poses([0.0, 20.0])
    args = dict(R_est=R, t_est=t, scores=[1.0, 0.5], R_gt=R, t_gt=t, visib_fract=[0.5, 0.5], pts=cube(),
                syms=np.eye(4)[None], diameter=17.0)
    args.update(change)
    with pytest.raises(ValueError, match=match):
        recall.evaluate_scene(**args)


@pytest.mark.parametrize("call, match", [
    (lambda r: recall.recall_curves(r, kind="top5"), "kind must be"),
    (lambda r: recall.total_recall(r, matching="auction"), "matching must be"),
    (lambda r: recall.total_recall(r, OperatingPoint(min_visib=2.0)), "min_visib"),
    (lambda r: recall.recall_curves(r, tau_trans=np.ones((2, 2))), "1-D"),
    (lambda r: recall.bop_average_recall(r, "mssd", thresholds=[]), "thresholds"),
])
def test_aggregates_reject_bad_arguments(two_cubes, call, match):
    with pytest.raises(ValueError, match=match):
        call([two_cubes])
