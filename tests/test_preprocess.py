"""Shared estimator preprocessing: bin cropping, normals, the normal-aware voxel grid and FPFH."""

import numpy as np
import pytest
import trimesh

from binsim.paths import CAD_DIR

from evaluate.estimators.features import fpfh, open3d_fpfh
from evaluate.estimators.preprocess import (bin_margin, crop_to_bin, normal_aware_voxel_grid, scene_cloud,
                                           scene_normals)


def _look_down(height):
    """T_world_camera of a camera at (0, 0, height) looking down (OpenCV axes)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0, 0, height]
    return T


def test_a_part_thinner_than_the_bin_margin_is_not_cropped_away_with_the_floor():
    from binsim.reader import StoredObject

    def stored(mesh):
        return StoredObject(name="part", mesh_vertices=mesh.vertices, mesh_faces=mesh.faces,
                            model_points=mesh.vertices, model_normals=mesh.vertex_normals, diameter=0.0,
                            symmetries={}, units_in="m", source_sha256="")

    disk = trimesh.creation.cylinder(radius=0.03, height=0.002, sections=64)  # 2 mm, lying flat
    conrod = trimesh.load(CAD_DIR / "conrod.stl")
    conrod.apply_scale(1e-3)
    margin = bin_margin([stored(disk)])
    assert np.isclose(margin, 0.0008) and bin_margin([stored(conrod)]) == 0.005
    T = _look_down(1.5)
    world = np.array([[0.0, 0.0, 0.0002], [0.0, 0.0, 0.0019]])  # the floor (noise), the disk's top face
    camera = (world - T[:3, 3]) @ T[:3, :3]
    assert crop_to_bin(camera, T, [0.8, 0.6, 0.3], margin=margin).tolist() == [False, True]
    assert crop_to_bin(camera, T, [0.8, 0.6, 0.3]).tolist() == [False, False]  # the fixed 5 mm took it all


def test_crop_to_bin_drops_floor_and_walls_keeps_parts_above_the_rim():
    T = _look_down(1.5)
    world = np.array([[0.0, 0.0, 0.0005],    # floor
                      [0.0, 0.0, 0.02],      # part on the floor
                      [0.399, 0.0, 0.1],     # on the +x wall (inner half length 0.4)
                      [0.0, -0.299, 0.1],    # on the -y wall
                      [0.3, 0.2, 0.35],      # part sticking out above the rim (height 0.3)
                      [0.5, 0.0, 0.1]])      # outside the bin
    camera = (world - T[:3, 3]) @ T[:3, :3]  # world -> camera, T is a rotation + translation
    mask = crop_to_bin(camera.astype(np.float32), T, [0.8, 0.6, 0.3], margin=0.005)
    assert mask.tolist() == [False, True, False, False, True, False]
    assert crop_to_bin(np.zeros((0, 3)), T, [0.8, 0.6, 0.3]).shape == (0,)


def _cube_samples(edge=0.09, n=20000):
    mesh = trimesh.creation.box([edge] * 3)
    points, face = trimesh.sample.sample_surface_even(mesh, n, seed=0)
    return points, mesh.face_normals[face]


def test_cube_corner_voxels_keep_their_three_faces_apart():
    points, normals = _cube_samples()
    voxel = 0.025  # faces at +-0.045 fall inside the 4 x 4 x 4 voxels of [-0.05, 0.05)^3
    out_p, out_n = normal_aware_voxel_grid(points, normals, voxel)
    corner = np.all(out_p > 0.025, axis=1)  # the voxel at the (+, +, +) corner
    assert sorted(map(tuple, np.round(out_n[corner], 6))) == [(0, 0, 1), (0, 1, 0), (1, 0, 0)]
    assert len(out_p) == 6 * 16  # each face keeps its own point in each of its 16 voxels
    assert np.allclose(np.linalg.norm(out_n, axis=1), 1.0)
    # a plain voxel grid (every angle joins) averages the corner into one point with a diagonal normal
    plain_p, plain_n = normal_aware_voxel_grid(points, normals, voxel, max_angle=np.pi)
    corner = np.all(plain_p > 0.025, axis=1)
    assert corner.sum() == 1 and np.allclose(plain_n[corner], np.ones(3) / np.sqrt(3), atol=0.05)
    assert len(plain_p) == 4 ** 3 - 2 ** 3  # the voxels the surface passes through


def test_flat_plane_gives_one_point_per_voxel_with_unit_normals():
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(0, 0.1, 5000), rng.uniform(0, 0.05, 5000), np.full(5000, 0.3)])
    normals = np.tile([0.0, 0.0, -2.0], (5000, 1)) + rng.normal(0, 0.05, (5000, 3))  # noisy, not unit
    out_p, out_n = normal_aware_voxel_grid(points, normals, 0.01)
    assert len(out_p) == 10 * 5
    assert np.allclose(np.linalg.norm(out_n, axis=1), 1.0)
    assert np.all(out_n[:, 2] < -0.99)
    cells = np.floor(out_p[:, :2] / 0.01).astype(int)
    assert len(np.unique(cells, axis=0)) == 50


def test_voxel_grid_separates_opposite_faces_of_a_thin_plate_and_drops_bad_normals():
    x, y = np.meshgrid(np.linspace(0, 0.02, 11), np.linspace(0, 0.02, 11))
    top = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.004)])
    bottom = top - [0, 0, 0.002]
    points = np.vstack([top, bottom, [[0.01, 0.01, 0.003]]])
    normals = np.vstack([np.tile([0, 0, 1.0], (len(top), 1)), np.tile([0, 0, -1.0], (len(top), 1)),
                         [[0.0, 0.0, 0.0]]])
    out_p, out_n = normal_aware_voxel_grid(points, normals, 0.05)
    assert len(out_p) == 2
    assert sorted(out_n[:, 2].tolist()) == [-1.0, 1.0]
    empty_p, empty_n = normal_aware_voxel_grid(np.zeros((0, 3)), np.zeros((0, 3)), 0.01)
    assert empty_p.shape == empty_n.shape == (0, 3)


def test_voxel_grid_is_a_pure_function_of_its_input():
    points, normals = _cube_samples(n=5000)
    a = normal_aware_voxel_grid(points, normals, 0.013)
    b = normal_aware_voxel_grid(points.copy(), normals.copy(), 0.013)
    assert all(np.array_equal(u, v) for u, v in zip(a, b))


def test_scene_normals_face_the_camera():
    rng = np.random.default_rng(1)
    # a tilted plane 1 m in front of the camera
    uv = rng.uniform(-0.1, 0.1, (3000, 2))
    points = np.column_stack([uv, 1.0 + 0.5 * uv[:, 0]])
    normals = scene_normals(points, 0.02, 30)
    expected = np.array([0.5, 0.0, -1.0]) / np.linalg.norm([0.5, 0.0, -1.0])
    assert np.all(np.einsum("ij,ij->i", normals, points) < 0)
    assert np.allclose(normals, expected, atol=1e-6)
    out_p, out_n = scene_cloud(points, 0.02, 0.02, 30)
    assert 0 < len(out_p) < len(points) and np.all(np.einsum("ij,ij->i", out_n, out_p) < 0)


def _curved_patch(n=1500, seed=2):
    """A camera-facing bumpy surface with normals towards the camera."""
    rng = np.random.default_rng(seed)
    uv = rng.uniform(-0.1, 0.1, (n, 2))
    z = 1.0 + 0.03 * np.sin(30 * uv[:, 0]) * np.cos(20 * uv[:, 1])
    points = np.column_stack([uv, z])
    return points, scene_normals(points, 0.015, 30)


def test_fpfh_without_filter_matches_open3d():
    points, normals = _curved_patch()
    ours = fpfh(points, normals, 0.03, 100)
    theirs = open3d_fpfh(points, normals, 0.03, 100)
    assert ours.shape == theirs.shape == (len(points), 33)
    assert np.allclose(ours, theirs, atol=1e-8)
    assert np.allclose(ours.reshape(-1, 3, 11).sum(axis=2), 200.0)  # each block: 100 + own SPFH's 100


def test_fpfh_matches_open3d_on_a_thin_solid_but_for_the_theta_wrap():
    # Across a thin wall normals are exactly opposite: theta is +-pi and float rounding
    # picks bin 0 or bin 10. All other bins agree.
    mesh = trimesh.creation.box([0.1, 0.06, 0.01])
    points, face = trimesh.sample.sample_surface_even(mesh, 4000, seed=0)
    points, normals = normal_aware_voxel_grid(points, mesh.face_normals[face], 0.008)
    ours = fpfh(points, normals, 0.03, 100)
    theirs = open3d_fpfh(points, normals, 0.03, 100)
    assert np.allclose(np.delete(ours, [0, 10], axis=1), np.delete(theirs, [0, 10], axis=1), atol=1e-8)
    assert np.allclose(ours[:, [0, 10]].sum(axis=1), theirs[:, [0, 10]].sum(axis=1), atol=1e-8)


def test_same_side_fpfh_ignores_the_back_face_of_a_thin_plate():
    points, normals = _curved_patch(n=1200)
    back = points + [0, 0, 0.003]  # 3 mm behind, facing away
    both_p = np.vstack([points, back])
    both_n = np.vstack([normals, -normals])
    filtered = fpfh(both_p, both_n, 0.03, 2000, same_side=True)[:len(points)]
    alone = fpfh(points, normals, 0.03, 2000)
    assert np.allclose(filtered, alone, atol=1e-8)
    assert not np.allclose(fpfh(both_p, both_n, 0.03, 2000)[:len(points)], alone, atol=1e-3)


@pytest.mark.parametrize("n", [0, 1])
def test_fpfh_of_a_cloud_without_neighbours_is_zero(n):
    out = fpfh(np.zeros((n, 3)), np.tile([0, 0, -1.0], (n, 1)), 0.01, 30)
    assert out.shape == (n, 33) and not out.any()
