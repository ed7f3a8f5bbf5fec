"""evaluate.nearest: the octree's means equal a brute-force search, on ordinary and degenerate point sets."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from evaluate import nearest


def brute_mean(est, gt):
    """(h, k) mean over est's points of the distance to the nearest of gt's, by every pair of points."""
    d = np.linalg.norm(est[:, None, :, None] - gt[None, :, None], axis=-1)  # (h, k, m, m)
    return d.min(axis=3).mean(axis=2)


def ring(n):
    a = np.arange(n) * 2 * np.pi / n
    return np.c_[30 * np.cos(a), 30 * np.sin(a), np.zeros(n)]


def plate(n):
    # Two faces of a 40 x 40 x 4 plate on the same grid: every point has a twin across the middle.
    g = np.stack(np.meshgrid(np.linspace(-20, 20, n), np.linspace(-20, 20, n)), -1).reshape(-1, 2)
    return np.r_[np.c_[g, np.full(len(g), 2.0)], np.c_[g, np.full(len(g), -2.0)]]


POINT_SETS = {
    "gaussian blob": lambda rng: rng.normal(0, 15, (300, 3)) * [2.0, 1.0, 0.5],
    "cocircular ring (a bore)": lambda rng: ring(64),
    "plate, mirrored grids": lambda rng: plate(12),
    "duplicated points": lambda rng: np.repeat(rng.normal(0, 10, (40, 3)), 3, axis=0),
    "collinear": lambda rng: np.c_[np.linspace(-50, 50, 80), np.zeros(80), np.zeros(80)],
    "one point": lambda rng: np.array([[1.0, 2.0, 3.0]]),
    "two points": lambda rng: np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0]]),
}


def nearly_rotation(rng, k, defect):
    """Rotations perturbed by up to ``defect`` per entry, as validation lets through (text-parsed poses)."""
    R = Rotation.random(k, random_state=rng.integers(1 << 31)).as_matrix()
    return R + rng.uniform(-defect, defect, R.shape) / 3


def posed(pts, R, t):
    return np.einsum("kij,mj->kmi", R, pts) + t[:, None]


@pytest.mark.parametrize("name", POINT_SETS)
@pytest.mark.parametrize("defect", [0.0, 1e-4])
def test_means_equal_brute_force_near_and_far(name, defect):
    rng = np.random.default_rng(len(name))
    pts = POINT_SETS[name](rng)
    R_gt, t_gt = nearly_rotation(rng, 3, defect), rng.normal(0, 40, (3, 3))
    # Hypotheses from on the instances to far outside the octree's cube: turned by up to ~1 rad and
    # moved by up to three model sizes from a random instance.
    scale = max(np.ptp(pts, axis=0).max(), 1.0)
    near = rng.integers(3, size=30)
    turn = Rotation.from_rotvec(rng.normal(0, 1, (30, 3)) * np.repeat([0.0, 0.01, 0.1, 0.5, 1.0], 6)[:, None])
    R_est = R_gt[near] @ turn.as_matrix()
    t_est = t_gt[near] + rng.normal(0, 1, (30, 3)) * np.repeat([0.0, 0.5, 0.05, 0.5, 3.0], 6)[:, None] * scale
    rows, cols = (a.ravel() for a in np.indices((30, 3)))
    ref = brute_mean(posed(pts, R_est, t_est), posed(pts, R_gt, t_gt)).ravel()
    got = nearest.mean_nearest(pts, R_est, t_est, rows, cols, R_gt, t_gt, np.inf, margin=0.5 * scale)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    # With a cap, a pair stops once it provably reaches it: the capped means are the same.
    cap = 0.2 * scale
    capped = nearest.mean_nearest(pts, R_est, t_est, rows, cols, R_gt, t_gt, cap, margin=0.5 * scale)
    np.testing.assert_allclose(capped, np.minimum(ref, cap), rtol=1e-12, atol=1e-12)
    assert 0 < np.count_nonzero(ref < cap) < len(ref)


@pytest.mark.parametrize("name", POINT_SETS)
def test_every_leaf_lists_a_point_and_degenerate_sets_stay_small(name):
    pts = POINT_SETS[name](np.random.default_rng(0))
    lo, size, top, child, start, cand = nearest.voronoi_octree(pts, margin=20.0)
    leaves = child[:, 0] < 0
    counts = np.diff(start)
    assert (counts[leaves] > 0).all() and (counts[~leaves] == 0).all()
    assert len(child) < 200_000  # a ring or a mirrored plate must not split down to MAX_DEPTH everywhere
    assert ((0 <= cand) & (cand < len(pts))).all()


def test_the_true_pose_costs_exactly_zero_and_no_pairs_cost_nothing():
    rng = np.random.default_rng(1)
    pts = rng.normal(0, 10, (200, 3))
    R, t = Rotation.random(2, random_state=2).as_matrix(), rng.normal(0, 50, (2, 3))
    assert nearest.mean_nearest(pts, R, t, [0, 1], [0, 1], R, t, 5.0, margin=10.0).tolist() == [0.0, 0.0]
    assert nearest.mean_nearest(pts, R, t, [], [], R, t, 5.0, margin=10.0).shape == (0,)


def test_a_scaled_ground_truth_is_refused():
    pts = np.random.default_rng(2).normal(0, 10, (20, 3))
    R = np.diag([1.0, 1.0, 1.01])[None]
    with pytest.raises(ValueError, match="R_gt must be rotations"):
        nearest.mean_nearest(pts, np.eye(3)[None], np.zeros((1, 3)), [0], [0], R, np.zeros((1, 3)), 5.0, margin=10.0)
