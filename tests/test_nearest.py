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


@pytest.mark.parametrize("name", POINT_SETS)
@pytest.mark.parametrize("defect", [0.0, 1e-4])
def test_means_equal_brute_force_near_and_far(name, defect):
    rng = np.random.default_rng(len(name))
    pts = POINT_SETS[name](rng)
    R_gt, t_gt = nearly_rotation(rng, 3, defect), rng.normal(0, 40, (3, 3))
    gt = np.einsum("kij,mj->kmi", R_gt, pts) + t_gt[:, None]
    # Hypotheses: arbitrary point sets from on the instances' surfaces to far outside the octree's cube.
    scale = max(np.ptp(pts, axis=0).max(), 1.0)
    est = np.concatenate([gt[rng.integers(3, size=6)] + rng.normal(0, s, (6, len(pts), 3))
                          for s in (0.0, 0.5, 0.05 * scale, 0.5 * scale, 3 * scale)])
    rows, cols = (a.ravel() for a in np.indices((len(est), 3)))
    got = nearest.mean_nearest(est, rows, cols, gt, R_gt, t_gt, pts, np.inf, margin=0.5 * scale)
    np.testing.assert_allclose(got, brute_mean(est, gt).ravel(), rtol=1e-12, atol=1e-12)
    # With a cap, a pair stops once it provably reaches it: the capped means are the same.
    ref = np.minimum(brute_mean(est, gt).ravel(), 0.2 * scale)
    capped = nearest.mean_nearest(est, rows, cols, gt, R_gt, t_gt, pts, 0.2 * scale, margin=0.5 * scale)
    np.testing.assert_allclose(capped, ref, rtol=1e-12, atol=1e-12)
    assert 0 < np.count_nonzero(ref < 0.2 * scale) < len(ref) or len(pts) < 3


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
    gt = np.einsum("kij,mj->kmi", R, pts) + t[:, None]
    assert nearest.mean_nearest(gt, [0, 1], [0, 1], gt, R, t, pts, 5.0, margin=10.0).tolist() == [0.0, 0.0]
    assert nearest.mean_nearest(gt, [], [], gt, R, t, pts, 5.0, margin=10.0).shape == (0,)


def test_a_scaled_ground_truth_is_refused():
    pts = np.random.default_rng(2).normal(0, 10, (20, 3))
    R = np.diag([1.0, 1.0, 1.01])[None]
    with pytest.raises(ValueError, match="R_gt must be rotations"):
        nearest.mean_nearest(pts[None], [0], [0], pts[None], R, np.zeros((1, 3)), pts, 5.0, margin=10.0)
