"""evaluate.metrics: hand-checked values, agreement with the bop_toolkit definitions, and input validation."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import bop_reference as bop
from evaluate import centre, metrics
from evaluate.symmetry import symmetry_transforms

FLIP_X = [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]
K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])


def rot(axis, deg):
    return Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float) / np.linalg.norm(axis)).as_matrix()


def cylinder(rng, n=300, radius=20.0, half_height=35.0, centre=(0.0, 0.0, 0.0)):
    """Points on a cylinder about z through ``centre`` [mm]: max distance from the axis is ``radius``."""
    a = rng.uniform(0, 2 * np.pi, n)
    r = np.where(np.arange(n) % 3 == 0, radius, rng.uniform(0, radius, n))  # rim and caps
    z = np.where(np.arange(n) % 3 == 0, rng.uniform(-half_height, half_height, n),
                 rng.choice([-half_height, half_height], n))
    return np.c_[r * np.cos(a), r * np.sin(a), z] + centre


def to_bop(S):
    return [{"R": T[:3, :3], "t": T[:3, 3].reshape(3, 1)} for T in S]


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_identity_gives_zero(rng):
    pts = rng.normal(0, 30, (200, 3))
    R, t = rot([1, 2, 3], 40), np.array([10.0, -20.0, 900.0])
    syms = symmetry_transforms({"discrete": [FLIP_X], "continuous": [{"axis": [0, 0, 1]}]})
    assert metrics.re(R, R) == 0.0
    assert metrics.te(t, t) == 0.0
    assert metrics.add(R, t, R, t, pts) == 0.0
    assert metrics.adi(R, t, R, t, pts) == 0.0
    assert metrics.mssd(R, t, R, t, pts, syms) == 0.0
    assert metrics.mspd(R, t, R, t, K, pts, syms) == 0.0
    assert metrics.re_te_sym(R, t, R, t, syms) == (0.0, 0.0)


def test_hand_values():
    assert metrics.re(rot([0, 0, 1], 90), np.eye(3)) == pytest.approx(90.0, abs=1e-12)
    assert metrics.re(np.diag([1.0, -1.0, -1.0]), np.eye(3)) == 180.0
    assert metrics.te([3.0, 4.0, 0.0], [0.0, 0.0, 0.0]) == 5.0
    assert metrics.te(np.array([[3.0], [4.0], [12.0]]), np.zeros((3, 1))) == 13.0
    pts = np.array([[10.0, 0, 0], [-10.0, 0, 0]])
    # A 180 deg turn about z swaps the two points: ADD sees 20 mm, ADI sees nothing.
    assert metrics.add(rot([0, 0, 1], 180), np.zeros(3), np.eye(3), np.zeros(3), pts) == pytest.approx(20.0)
    assert metrics.adi(rot([0, 0, 1], 180), np.zeros(3), np.eye(3), np.zeros(3), pts) == pytest.approx(0.0, abs=1e-12)
    # Translating by (0, 0, 5) moves both points 5 mm.
    assert metrics.mssd(np.eye(3), [0, 0, 5.0], np.eye(3), [0, 0, 0.0], pts, np.eye(4)[None]) == 5.0


def test_flip_about_declared_two_fold_axis(rng):
    pts = cylinder(rng)
    syms = symmetry_transforms({"discrete": [FLIP_X]})
    R_gt, t_gt = rot([0.3, -1, 0.5], 70), np.array([40.0, 15.0, 800.0])
    R_est = R_gt @ np.reshape(FLIP_X, (4, 4))[:3, :3]
    assert metrics.re(R_est, R_gt) == pytest.approx(180.0, abs=1e-5)  # arccos: ~1e-6 deg rounding at 0 and 180
    r, t = metrics.re_te_sym(R_est, t_gt, R_gt, t_gt, syms)
    assert r == pytest.approx(0.0, abs=1e-5) and t == pytest.approx(0.0, abs=1e-9)
    assert metrics.mssd(R_est, t_gt, R_gt, t_gt, pts, syms) == pytest.approx(0.0, abs=1e-9)
    assert metrics.mssd(R_est, t_gt, R_gt, t_gt, pts, np.eye(4)[None]) > 30.0  # not symmetric without it


@pytest.mark.parametrize("turn", [0.3, 0.5, 0.77, 3.0, 211.4])
def test_rotation_about_continuous_axis_is_within_the_discretisation_bound(rng, turn):
    step, radius = 0.05, 20.0
    pts = cylinder(rng, radius=radius)
    diameter = np.linalg.norm(pts[:, None] - pts[None], axis=2).max()
    syms = symmetry_transforms({"continuous": [{"axis": [0, 0, 1]}]}, max_sym_disc_step=step)
    n = len(syms)
    R_gt, t_gt = rot([1, 1, 0], 35), np.array([0.0, 0.0, 700.0])
    R_est = R_gt @ rot([0, 0, 1], turn)
    # Nearest discretised rotation is delta away; the rim points then move 2 r sin(delta / 2).
    delta = abs((math.radians(turn) + math.pi / n) % (2 * math.pi / n) - math.pi / n)
    value = metrics.mssd(R_est, t_gt, R_gt, t_gt, pts, syms)
    assert value == pytest.approx(2 * radius * math.sin(delta / 2), rel=1e-9, abs=1e-9)
    # BOP's bound: n >= pi / step, so delta <= pi / n <= step, and the rim is <= diameter / 2 from the axis.
    assert value <= 2 * radius * math.sin(math.pi / (2 * n)) <= radius * step <= step * diameter / 2


def test_offset_axis_behaves_as_bop(rng):
    offset = np.array([25.0, -10.0, 0.0])
    pts = cylinder(rng, centre=offset)  # symmetric about the z axis through offset, not the origin
    step = 0.1
    syms = symmetry_transforms({"continuous": [{"axis": [0, 0, 1], "offset": offset.tolist()}]}, step)
    wrong = symmetry_transforms({"continuous": [{"axis": [0, 0, 1]}]}, step)
    R_gt, t_gt = rot([0, 1, 1], 50), np.array([5.0, 5.0, 650.0])
    i = 7
    S = syms[i]
    R_est, t_est = R_gt @ S[:3, :3], R_gt @ S[:3, 3] + t_gt  # the GT pose composed with one symmetry
    r, t = metrics.re_te_sym(R_est, t_est, R_gt, t_gt, syms)
    assert r == pytest.approx(0.0, abs=1e-5) and t == pytest.approx(0.0, abs=1e-9)
    assert metrics.mssd(R_est, t_est, R_gt, t_gt, pts, syms) == pytest.approx(0.0, abs=1e-9)
    # Ignoring the offset, the same rotation leaves the centre displaced by 2 |offset| sin(angle / 2).
    angle = 2 * np.pi * i / len(syms)
    _, t_wrong = metrics.re_te_sym(R_est, t_est, R_gt, t_gt, wrong)
    assert t_wrong == pytest.approx(2 * np.linalg.norm(offset) * np.sin(angle / 2), rel=1e-9)
    assert bop.re_te_sym(R_est, t_est, R_gt, t_gt, to_bop(syms)) == pytest.approx((r, t), abs=1e-5)


SYMMETRY_CASES = {
    "asymmetric": None,
    "discrete": {"discrete": [FLIP_X, [-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]},
    "continuous": {"continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]},
    "continuous+flip": {"discrete": [FLIP_X], "continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]},
    "offset-axis": {"discrete": [[-1, 0, 0, 40, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]],
                    "continuous": [{"axis": [0, 1, 0], "offset": [20, 0, 0]}]},
}


def random_pairs(rng, syms, n):
    """Pose pairs in mm: half random, half near the GT composed with a random symmetry."""
    R_gt = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    t_gt = np.c_[rng.uniform(-100, 100, (n, 2)), rng.uniform(600, 1000, n)]
    R_est = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    t_est = t_gt + rng.normal(0, 60, (n, 3))
    near = np.arange(n) % 2 == 0
    S = syms[rng.integers(len(syms), size=n)]
    jitter = Rotation.from_rotvec(rng.normal(0, 0.05, (n, 3))).as_matrix()
    R_est[near] = (R_gt @ S[:, :3, :3] @ jitter)[near]
    t_est[near] = (np.einsum("nij,nj->ni", R_gt, S[:, :3, 3]) + t_gt + rng.normal(0, 3, (n, 3)))[near]
    return R_est, t_est, R_gt, t_gt


@pytest.mark.parametrize("case", SYMMETRY_CASES)
def test_agrees_with_bop_toolkit_definitions(rng, case):
    info = SYMMETRY_CASES[case]
    step = 0.01 if case == "continuous+flip" else 0.05
    syms = symmetry_transforms(info, step)
    ref_syms = to_bop(syms)
    pts = rng.normal(0, 25, (150, 3)) * [1.0, 0.6, 1.8]
    R_est, t_est, R_gt, t_gt = random_pairs(rng, syms, 6)
    for Re, ts, Rg, tg in zip(R_est, t_est, R_gt, t_gt):
        ts, tg = ts.reshape(3, 1), tg.reshape(3, 1)  # BOP's column vectors are accepted
        assert metrics.re(Re, Rg) == pytest.approx(bop.re(Re, Rg), rel=1e-9)
        assert metrics.te(ts, tg) == pytest.approx(bop.te(ts, tg), rel=1e-9)
        assert metrics.add(Re, ts, Rg, tg, pts) == pytest.approx(bop.add(Re, ts, Rg, tg, pts), rel=1e-9)
        assert metrics.adi(Re, ts, Rg, tg, pts) == pytest.approx(bop.adi(Re, ts, Rg, tg, pts), rel=1e-9)
        assert metrics.mssd(Re, ts, Rg, tg, pts, syms) == pytest.approx(
            bop.mssd(Re, ts, Rg, tg, pts, ref_syms), rel=1e-9)
        assert metrics.mspd(Re, ts, Rg, tg, K, pts, syms) == pytest.approx(
            bop.mspd(Re, ts, Rg, tg, K, pts, ref_syms), rel=1e-9)
        assert metrics.re_te_sym(Re, ts, Rg, tg, syms) == pytest.approx(
            bop.re_te_sym(Re, ts, Rg, tg, ref_syms), rel=1e-9)
    # The batch functions give the same, pair by pair; a BOP list of dicts works as syms.
    batch = metrics.mssd_batch(R_est, t_est, R_gt, t_gt, pts, ref_syms)
    np.testing.assert_allclose(batch, [bop.mssd(*p, pts, ref_syms) for p in zip(R_est, t_est, R_gt, t_gt)],
                               rtol=1e-9)
    re_b, te_b = metrics.re_te_sym_batch(R_est, t_est, R_gt, t_gt, syms)
    ref = [bop.re_te_sym(*p, ref_syms) for p in zip(R_est, t_est, R_gt, t_gt)]
    np.testing.assert_allclose(np.c_[re_b, te_b], ref, rtol=1e-9)


@pytest.mark.parametrize("case", SYMMETRY_CASES)
def test_te_at_a_centre_is_bops_te_in_the_frame_whose_origin_is_there(rng, case):
    # Model frame moved to c: p' = p - c, so T' = T F with F = (I, c) and S' = F^-1 S F.
    syms = symmetry_transforms(SYMMETRY_CASES[case], 0.05)
    c = np.array([30.0, -12.0, 55.0])
    moved = syms.copy()
    moved[:, :3, 3] = syms[:, :3, :3] @ c + syms[:, :3, 3] - c
    R_est, t_est, R_gt, t_gt = random_pairs(rng, syms, 12)
    re_c, te_c = metrics.re_te_sym_batch(R_est, t_est, R_gt, t_gt, syms, centre=c)
    ref = [bop.re_te_sym(Re, Re @ c + ts, Rg, Rg @ c + tg, to_bop(moved))
           for Re, ts, Rg, tg in zip(R_est, t_est, R_gt, t_gt)]
    np.testing.assert_allclose(np.c_[re_c, te_c], ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(re_c, metrics.re_te_sym_batch(R_est, t_est, R_gt, t_gt, syms)[0])  # same pairs
    one = metrics.re_te_sym(R_est[0], t_est[0], R_gt[0], t_gt[0], syms, c)
    assert one == pytest.approx((re_c[0], te_c[0]), rel=1e-9)
    # The default is the origin: bop_toolkit's te, bit for bit.
    np.testing.assert_array_equal(metrics.re_te_sym_batch(R_est, t_est, R_gt, t_gt, syms, centre=np.zeros(3))[1],
                                  metrics.re_te_sym_batch(R_est, t_est, R_gt, t_gt, syms)[1])


def test_surface_centroid_follows_the_surface_not_the_frame_nor_the_tessellation():
    import trimesh

    box = trimesh.creation.box([40.0, 30.0, 20.0])
    box.apply_translation([100.0, -50.0, 7.0])
    np.testing.assert_allclose(centre.surface_centroid(box.vertices, box.faces), [100.0, -50.0, 7.0], atol=1e-12)
    # One face split into many triangles: the vertices' mean moves, the centroid does not.
    fine = box.subdivide(face_index=[0, 1]).subdivide(face_index=[0, 1])
    assert np.linalg.norm(fine.vertices.mean(axis=0) - [100.0, -50.0, 7.0]) > 1.0
    np.testing.assert_allclose(centre.surface_centroid(fine.vertices, fine.faces), [100.0, -50.0, 7.0], atol=1e-12)
    # Covariant under a rigid transform; an open shell (no volume) has one too, on its axis.
    R, t = rot([1, -2, 0.5], 77), np.array([1000.0, 20.0, -300.0])
    np.testing.assert_allclose(centre.surface_centroid(fine.vertices @ R.T + t, fine.faces),
                               R @ [100.0, -50.0, 7.0] + t, atol=1e-9)
    tube = trimesh.creation.cylinder(radius=20, height=60, sections=48)
    tube = trimesh.Trimesh(tube.vertices + [5.0, 0.0, 30.0], tube.faces[np.abs(tube.face_normals[:, 2]) < 0.5])
    np.testing.assert_allclose(centre.surface_centroid(tube.vertices, tube.faces), [5.0, 0.0, 30.0], atol=1e-12)
    with pytest.raises(ValueError, match="positive area"):
        centre.surface_centroid(np.zeros((3, 3)), [[0, 1, 2]])


def test_mssd_batch_max_error_only_hides_values_at_or_above_it(rng):
    syms = symmetry_transforms(SYMMETRY_CASES["continuous+flip"], 0.05)
    pts = cylinder(rng)
    R_est, t_est, R_gt, t_gt = random_pairs(rng, syms, 40)
    exact = metrics.mssd_batch(R_est, t_est, R_gt, t_gt, pts, syms)
    limit = float(np.median(exact))
    cut = metrics.mssd_batch(R_est, t_est, R_gt, t_gt, pts, syms, max_error=limit)
    below = exact < limit
    assert 0 < below.sum() < len(exact)
    np.testing.assert_array_equal(cut[below], exact[below])
    assert np.all(np.isinf(cut[~below]))
    # Pure translations by 0 .. 1.2 x max_error: MSSD is the shift, right up to the limit.
    shift = np.arange(25) / 20.5 * limit  # none exactly at the limit
    R = np.tile(R_gt[0], (25, 1, 1))
    t = t_gt[0] + shift[:, None] * np.array([0.6, 0.0, 0.8])
    got = metrics.mssd_batch(R, t, R, np.tile(t_gt[0], (25, 1)), pts, syms, max_error=limit)
    np.testing.assert_allclose(got[shift < limit], shift[shift < limit], rtol=1e-9, atol=1e-9)
    assert np.all(np.isinf(got[shift >= limit]))


@pytest.mark.parametrize("case", SYMMETRY_CASES)
def test_mspd_batch_equals_the_reference_and_hides_only_values_at_or_above_max_error(rng, case):
    syms = symmetry_transforms(SYMMETRY_CASES[case], 0.1)
    pts = cylinder(rng, centre=(5.0, -3.0, 2.0))
    R_est, t_est, R_gt, t_gt = random_pairs(rng, syms, 30)
    exact = metrics.mspd_batch(R_est, t_est, R_gt, t_gt, K, pts, syms)
    ref = [bop.mspd(*p, K, pts, to_bop(syms)) for p in zip(R_est, t_est, R_gt, t_gt)]
    np.testing.assert_allclose(exact, ref, rtol=1e-9)
    limit = float(np.median(exact))
    cut = metrics.mspd_batch(R_est, t_est, R_gt, t_gt, K, pts, syms, max_error=limit)
    below = exact < limit
    assert 0 < below.sum() < len(exact)
    np.testing.assert_array_equal(cut[below], exact[below])
    assert np.all(np.isinf(cut[~below]))
    with pytest.raises(ValueError, match="max_error"):
        metrics.mspd_batch(R_est, t_est, R_gt, t_gt, K, pts, syms, max_error=0.0)


def test_mssd_when_the_anchor_bound_ranks_symmetries_wrongly(rng):
    # Every point of an ellipsoid is a hull vertex, so the 32 anchors miss most of them and
    # the symmetry with the lowest anchor bound is often not the best one.
    d = rng.normal(size=(600, 3))
    pts = d / np.linalg.norm(d, axis=1)[:, None] * [30.0, 24.0, 45.0]
    syms = symmetry_transforms({"discrete": [FLIP_X], "continuous": [{"axis": [0, 0, 1]}]}, 0.1)
    R_est, t_est, R_gt, t_gt = random_pairs(rng, syms, 30)
    ref = [bop.mssd(*p, pts, to_bop(syms)) for p in zip(R_est, t_est, R_gt, t_gt)]
    np.testing.assert_allclose(metrics.mssd_batch(R_est, t_est, R_gt, t_gt, pts, syms), ref, rtol=1e-9)


def test_hull_points_keep_the_extremes(rng):
    pts = rng.normal(0, 10, (500, 3))
    hull = metrics.hull_points(pts)
    assert 4 <= len(hull) < len(pts)
    assert np.array_equal(hull.max(axis=0), pts.max(axis=0)) and np.array_equal(hull.min(axis=0), pts.min(axis=0))
    flat = np.c_[pts[:, :2], np.zeros(len(pts))]  # coplanar: no 3-D hull, all points are kept
    assert len(metrics.hull_points(flat)) == len(flat)


R_OK, T_OK, PTS = np.eye(3), np.zeros(3), np.ones((4, 3))


@pytest.mark.parametrize("call, match", [
    (lambda: metrics.re(np.eye(4), R_OK), r"R_est must have shape \(3, 3\)"),
    (lambda: metrics.re(R_OK, 1.01 * np.eye(3)), "R_gt must be a rotation matrix"),
    (lambda: metrics.re(np.diag([1.0, 1.0, -1.0]), R_OK), r"R_est must be a rotation matrix .*det=-1"),
    (lambda: metrics.re(np.array([[1, 0, 0], [0, 1, 0], [0, 0, np.nan]]), R_OK), "R_est must be finite"),
    (lambda: metrics.te(np.zeros(4), T_OK), r"t_est must have shape \(3,\) or \(3, 1\)"),
    (lambda: metrics.te(T_OK, np.zeros((1, 1, 3))), r"t_gt must have shape \(3,\) or \(3, 1\)"),
    (lambda: metrics.te(T_OK, [0, np.nan, 0]), "t_gt must be finite"),
    (lambda: metrics.add(R_OK, T_OK, R_OK, T_OK, np.ones((4, 2))), r"pts must have shape \(n, 3\)"),
    (lambda: metrics.adi(R_OK, T_OK, R_OK, T_OK, np.full((4, 3), np.inf)), "pts must be finite"),
    (lambda: metrics.mssd(R_OK, T_OK, R_OK, T_OK, PTS, np.eye(3)[None]), r"syms must have shape \(S, 4, 4\)"),
    (lambda: metrics.mssd(R_OK, T_OK, R_OK, T_OK, PTS, 2 * np.eye(4)[None]), "syms rotation blocks"),
    (lambda: metrics.mspd(R_OK, T_OK, R_OK, T_OK, np.eye(2), PTS, np.eye(4)[None]), r"K must have shape"),
    (lambda: metrics.re_te_sym(R_OK, "abc", R_OK, T_OK, np.eye(4)[None]), "t_est must be a numeric array"),
    (lambda: metrics.mssd_batch(np.stack([R_OK, 1.1 * R_OK]), np.zeros((2, 3)), np.stack([R_OK] * 2),
                                np.zeros((2, 3)), PTS, np.eye(4)[None]), r"R_est\[1\] must be a rotation"),
    (lambda: metrics.re_te_sym_batch(R_OK[None], np.zeros((2, 3)), R_OK[None], np.zeros((1, 3)),
                                     np.eye(4)[None]), "same length"),
    (lambda: metrics.mssd_batch(R_OK[None], T_OK[None], R_OK[None], T_OK[None], PTS, np.eye(4)[None],
                                max_error=0), "max_error"),
])
def test_bad_input_raises_value_error_naming_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
