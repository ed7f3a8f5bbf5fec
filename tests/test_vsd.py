import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from binsim.camera import render
from binsim.pinhole import Camera
from evaluate import vsd

K = np.array([[400.0, 0.0, 79.5], [0.0, 400.0, 59.5], [0.0, 0.0, 1.0]])
W, H = 160, 120
TAUS = np.array([0.05, 0.2, 0.5])


def test_distance_image_is_the_length_along_the_ray():
    depth = np.full((H, W), 1000.0)
    dist = vsd.distance_image(depth, K)
    assert dist[59, 79] == pytest.approx(1000.0 * np.sqrt(1 + (0.5 / 400) ** 2 * 2))
    assert dist[0, 0] == pytest.approx(1000.0 * np.linalg.norm([79.5 / 400, 59.5 / 400, 1.0]))
    # A window gives the same values as the whole image at its pixels.
    np.testing.assert_array_equal(vsd.distance_image(depth[10:30, 40:90], K, (40, 10, 50, 20)), dist[10:30, 40:90])
    assert vsd.distance_image(np.zeros((3, 4)), K).max() == 0.0


def test_visible_mask_tolerates_delta_and_dropouts():
    test = np.array([[100.0, 100.0, 0.0, 100.0]])
    model = np.array([[110.0, 120.0, 500.0, 0.0]])
    assert vsd.visible_mask(test, model, 15.0).tolist() == [[True, False, True, False]]


def test_vsd_by_hand():
    test = np.full((1, 10), 1000.0)
    gt = test.copy()
    # Identical poses: no discrepancy; nothing visible: 1.
    assert vsd.vsd(test, gt, gt, 15.0, TAUS, 100.0).tolist() == [0.0, 0.0, 0.0]
    assert vsd.vsd(test, np.zeros_like(gt), np.zeros_like(gt), 15.0, TAUS, 100.0).tolist() == [1.0, 1.0, 1.0]
    # The estimate covers half of the ground truth's pixels, 10 mm in front: 5 of 10 pixels only in
    # the ground truth; the other 5 differ by 0.1 diameter, misaligned at tau 0.05 only.
    est = np.where(np.arange(10) < 5, 990.0, 0.0)[None]
    np.testing.assert_allclose(vsd.vsd(test, est, gt, 15.0, TAUS, 100.0), [1.0, 0.5, 0.5])
    # An estimate hidden behind the test surface is visible only where the ground truth is.
    behind = np.full((1, 10), 1200.0)
    np.testing.assert_allclose(vsd.vsd(test, behind, gt, 15.0, TAUS, 100.0), [1.0, 1.0, 1.0])
    np.testing.assert_allclose(vsd.vsd(test, behind, gt, 15.0, [3.0], 100.0), [0.0])


def test_sphere_projections_overlap():
    a = np.array([[0.0, 0.0, 1000.0], [0.0, 0.0, 1000.0], [0.0, 0.0, 0.0]])
    b = np.array([[90.0, 0.0, 1000.0], [110.0, 0.0, 1000.0], [0.0, 0.0, 1000.0]])
    assert vsd.sphere_projections_overlap(a, b, 50.0).tolist() == [True, False, False]


@pytest.fixture
def box():
    return trimesh.creation.box([40.0, 30.0, 20.0])


def test_renderer_equals_binsims_camera(box):
    R, t = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix(), np.array([5.0, -8.0, 600.0])
    renderer = vsd.DepthRenderer(box.vertices, box.faces)
    win = renderer.window(R, t, K, W, H)
    depth = renderer.render(R, t, K, W, H, win)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    frame = render(Camera(K, W, H, np.eye(4)), [box], T[None], normals=False)
    full = np.zeros((H, W), np.float32)
    full[win[1]:win[1] + win[3], win[0]:win[0] + win[2]] = depth
    assert (full > 0).sum() > 500
    np.testing.assert_allclose(full, frame.depth, atol=1e-3)  # the same rays, float32 either way
    assert renderer.window(R, t + [2000.0, 0, 0], K, W, H) is None


def test_vsd_errors_of_exact_shifted_and_distant_poses(box):
    renderer = vsd.DepthRenderer(box.vertices, box.faces)
    R, t = np.eye(3)[None], np.array([[0.0, 0.0, 600.0]])
    T = np.eye(4)
    T[:3, 3] = t[0]
    test = vsd.distance_image(render(Camera(K, W, H, np.eye(4)), [box], T[None], normals=False).depth.astype(float), K)
    d = 54.0  # about the box's diameter
    est_t = np.array([[0.0, 0.0, 600.0], [0.0, 0.0, 615.0], [400.0, 0.0, 600.0]])
    errors = vsd.vsd_errors(test, K, renderer, np.repeat(R, 3, axis=0), est_t, R, t, d, 15.0, TAUS)
    assert errors.shape == (3, 1, 3)
    np.testing.assert_allclose(errors[0, 0], 0.0)
    # 15 mm behind: still visible (delta), misaligned at tau 0.05 d and 0.2 d (10.8 mm); at 0.5 d only
    # the rim of the ground truth's silhouette that the farther, smaller one leaves uncovered counts.
    np.testing.assert_allclose(errors[1, 0, :2], [1.0, 1.0])
    assert 0.0 < errors[1, 0, 2] < 0.15
    np.testing.assert_allclose(errors[2, 0], 1.0)  # spheres apart: not rendered


def test_vsd_errors_render_half_a_pixel_up_and_left_as_bop_toolkit(box):
    # bop_toolkit's pixel (u, v) shows the image point (u + 0.5, v + 0.5): binsim's ray cast with the principal
    # point moved by -0.5 px; its renders become distance images through the camera's own K.
    renderer = vsd.DepthRenderer(box.vertices, box.faces)
    R = np.stack([np.eye(3), Rotation.from_rotvec([0.0, 0.1, 0.05]).as_matrix()])
    t = np.array([[0.0, 0.0, 600.0], [4.0, -3.0, 608.0]])
    T = np.eye(4)
    T[:3, 3] = t[0]
    test = vsd.distance_image(render(Camera(K, W, H, np.eye(4)), [box], T[None], normals=False).depth.astype(float), K)
    shifted = K.copy()
    shifted[:2, 2] -= 0.5

    def dist(R, t, K_render):
        return vsd.distance_image(renderer.render(R, t, K_render, W, H, (0, 0, W, H)).astype(float), K)

    for shift, K_render in ((vsd.BOP_RENDER_SHIFT, shifted), (0.0, K)):
        got = vsd.vsd_errors(test, K, renderer, R[1:], t[1:], R[:1], t[:1], 54.0, 15.0, TAUS, render_shift=shift)
        by_hand = vsd.vsd(test, dist(R[1], t[1], K_render), dist(R[0], t[0], K_render), 15.0, TAUS, 54.0)
        np.testing.assert_array_equal(got[0, 0], by_hand)
    assert not np.array_equal(dist(R[0], t[0], shifted) > 0, dist(R[0], t[0], K) > 0)


def test_the_bounding_sphere_test_is_about_the_centre(box):
    # A box whose mesh origin lies 500 mm from it, and an estimate turned 180 degrees about the box's own axis:
    # the same surface, but the two origins are 1 m apart, so bop_toolkit's test about the origins (radius half
    # a diameter) skips it as VSD 1; about the centre, with the radius that holds the mesh, it is rendered.
    far = box.copy()
    far.apply_translation([500.0, 0.0, 0.0])
    renderer = vsd.DepthRenderer(far.vertices, far.faces)
    centre, d = np.array([500.0, 0.0, 0.0]), 54.0
    radius = np.linalg.norm(far.vertices - centre, axis=1).max()
    R_gt, t_gt = np.eye(3)[None], np.array([[-500.0, 0.0, 600.0]])
    turn = np.diag([-1.0, -1.0, 1.0])
    R_est, t_est = turn[None], (centre + t_gt[0] - turn @ centre)[None]
    T = np.eye(4)
    T[:3, 3] = t_gt[0]
    test = vsd.distance_image(render(Camera(K, W, H, np.eye(4)), [far], T[None], normals=False).depth.astype(float), K)
    about_origin = vsd.vsd_errors(test, K, renderer, R_est, t_est, R_gt, t_gt, d, 15.0, TAUS)
    about_centre = vsd.vsd_errors(test, K, renderer, R_est, t_est, R_gt, t_gt, d, 15.0, TAUS, centre=centre,
                                  radius=radius)
    np.testing.assert_array_equal(about_origin, 1.0)
    assert about_centre.max() < 0.05
