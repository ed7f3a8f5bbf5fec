"""evaluate.matching: the thesis cost against a point-by-point loop, Hungarian vs greedy, and the cap."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import bop_reference as bop
from evaluate.matching import cost_matrix, match_greedy, match_hungarian


def scene(rng, h, k, spread=150.0):
    R_gt = Rotation.random(k, random_state=rng.integers(1 << 31)).as_matrix()
    t_gt = np.c_[rng.uniform(-spread, spread, (k, 2)), rng.uniform(700, 800, k)]
    R_est = Rotation.random(h, random_state=rng.integers(1 << 31)).as_matrix()
    t_est = t_gt[rng.integers(k, size=h)] + rng.normal(0, 25, (h, 3))
    return R_est, t_est, R_gt, t_gt


@pytest.mark.parametrize("cap", [np.inf, 60.0, 25.0])
def test_cost_matrix_matches_point_by_point_definition(cap):
    rng = np.random.default_rng(3)
    pts = rng.normal(0, 15, (120, 3)) * [2.0, 1.0, 0.7]
    R_est, t_est, R_gt, t_gt = scene(rng, 12, 9)
    ref = np.array([[bop.thesis_cost(Re, te, Rg, tg, pts) for Rg, tg in zip(R_gt, t_gt)]
                    for Re, te in zip(R_est, t_est)])
    cost = cost_matrix(R_est, t_est, R_gt, t_gt, pts, cap=cap)
    np.testing.assert_allclose(cost, np.minimum(ref, cap), rtol=1e-12)
    if np.isfinite(cap):
        assert 0 < np.count_nonzero(cost < cap) < cost.size  # both regimes exercised


def test_cost_of_the_true_pose_is_zero_and_empty_inputs_give_empty_matrices():
    rng = np.random.default_rng(4)
    pts = rng.normal(0, 10, (80, 3))
    R, t = Rotation.random(random_state=1).as_matrix(), np.array([0.0, 0.0, 500.0])
    assert cost_matrix(R[None], t[None], R[None], t[None], pts)[0, 0] == 0.0
    assert cost_matrix(np.zeros((0, 3, 3)), np.zeros((0, 3)), R[None], t[None], pts).shape == (0, 1)
    assert cost_matrix(R[None], t[None], np.zeros((0, 3, 3)), np.zeros((0, 3)), pts).shape == (1, 0)


HAND_COST = np.array([[5.0, 6.0],     # hypothesis 0, score 0.9: cheapest on instance 0
                      [6.0, 100.0]])  # hypothesis 1, score 0.8: only instance 0 is plausible
HAND_SCORES = np.array([0.9, 0.8])


def test_hungarian_beats_greedy_on_a_constructed_case():
    hungarian = match_hungarian(HAND_COST, cap=10.0)
    greedy = match_greedy(HAND_COST, HAND_SCORES, threshold=10.0)
    assert hungarian.tolist() == [1, 0]  # both hypotheses matched, total cost 12
    assert greedy.tolist() == [0, -1]    # the first takes instance 0; the second is left over
    assert np.count_nonzero(hungarian >= 0) == 2 > np.count_nonzero(greedy >= 0) == 1


def test_cap_keeps_an_estimate_without_partner_off_other_instances():
    # Hypothesis 0 is right on instance A; hypothesis 1 is a false positive near A only.
    cost = np.array([[1.0, 400.0],
                     [5.0, 500.0]])
    assert match_hungarian(cost).tolist() == [1, 0]  # uncapped: the good estimate is pushed onto B
    assert match_hungarian(cost, cap=100.0).tolist() == [0, -1]
    assert match_hungarian(np.full((2, 3), 7.0), cap=7.0).tolist() == [-1, -1]
    assert match_hungarian(np.zeros((0, 3))).shape == (0,)


def test_greedy_matches_bop_match_poses_literally():
    rng = np.random.default_rng(5)
    for _ in range(200):
        h, k = rng.integers(0, 7, size=2)
        errors = rng.choice([0.5, 1.0, 2.0, 3.0, np.inf], size=(h, k))  # many ties
        scores = rng.choice([0.1, 0.5, 0.9], size=h)
        valid = rng.random(k) < 0.8
        got = match_greedy(errors, scores, 2.5, valid)
        ref = bop.match_poses(errors.tolist(), scores.tolist(), 2.5, valid.tolist())
        assert {i: int(j) for i, j in enumerate(got) if j >= 0} == ref


def test_greedy_is_strict_and_score_ordered():
    errors = np.array([[1.0, 2.0], [1.0, 2.0]])
    assert match_greedy(errors, [0.2, 0.7], 2.0).tolist() == [-1, 0]  # 2.0 is not < 2.0
    assert match_greedy(errors, [0.5, 0.5], 3.0).tolist() == [0, 1]   # ties keep input order
    assert match_greedy(errors, [0.5, 0.5], 3.0, valid=[False, True]).tolist() == [1, -1]


@pytest.mark.parametrize("call, match", [
    (lambda: match_hungarian(np.array([[1.0, np.nan]])), "cost must be"),
    (lambda: match_hungarian(np.array([[1.0, np.inf]])), "finite cap"),
    (lambda: match_hungarian(np.ones(3)), r"cost must be an \(h, k\)"),
    (lambda: match_hungarian(np.ones((2, 2)), cap=0), "cap must be > 0"),
    (lambda: match_greedy(np.ones((2, 2)), [1.0], 1.0), r"scores must have shape \(2,\)"),
    (lambda: match_greedy(np.ones((2, 2)), [1.0, np.nan], 1.0), "scores must be finite"),
    (lambda: match_greedy(np.ones((2, 2)), [1.0, 2.0], 1.0, valid=[True]), r"valid must have shape \(2,\)"),
    (lambda: match_greedy(np.ones((2, 2)), [1.0, 2.0], np.nan), "threshold must not be NaN"),
    (lambda: cost_matrix(np.eye(3)[None], np.zeros((1, 3)), np.eye(3)[None], np.zeros((2, 3)), np.ones((3, 3))),
     "R_gt and t_gt must have the same length"),
    (lambda: cost_matrix(np.eye(3)[None], np.zeros((1, 3)), 2 * np.eye(3)[None], np.zeros((1, 3)), np.ones((3, 3))),
     r"R_gt\[0\] must be a rotation matrix"),
    (lambda: cost_matrix(np.eye(3), np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)), np.ones((3, 3))),
     r"R_est must have shape \(n, 3, 3\)"),
])
def test_bad_input_raises_value_error_naming_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
