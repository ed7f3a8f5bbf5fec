"""Shared cloud preprocessing: bin cropping, camera-facing scene normals and the thesis' normal-aware voxel grid."""

from contextlib import contextmanager
from dataclasses import replace

import numpy as np

# Lef 2019, Algorithm 1: normals further apart than this stay in separate points of a voxel.
MAX_NORMAL_ANGLE = np.radians(30.0)
BIN_MARGIN = 0.005  # m: points this close to the bin floor or walls are the bin, not parts


def crop_to_bin(points, T_world_camera, inner, margin=BIN_MARGIN):
    """
    Mask of the scene points inside the bin, off its floor and walls.

    Parameters
    ----------
    points : (n, 3) float
      Scene points in the camera frame, metres.
    T_world_camera : (4, 4) float
      Camera pose in the world frame (origin at the centre of the bin floor, z up).
    inner : (3,) float
      Inner size of the bin along world x, y, z, metres.
    margin : float
      Points closer than this to the floor or a wall plane are dropped, metres.

    Returns
    -------
    mask : (n,) bool
      True for points to keep. Parts sticking out above the rim are kept.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(T_world_camera, dtype=np.float64)
    # einsum with a contiguous R: OpenBLAS's (n, 3) @ (3, 3) is ~10x slower on a million points
    w = np.einsum("ij,nj->ni", T[:3, :3].copy(), p) + T[:3, 3]
    half_x, half_y = np.asarray(inner, dtype=np.float64)[:2] / 2 - margin
    return (np.abs(w[:, 0]) < half_x) & (np.abs(w[:, 1]) < half_y) & (w[:, 2] > margin)


def bin_margin(models):
    """The crop margin for parts as thin as ``models``: :data:`BIN_MARGIN`, or 40 % of the thinnest part's
    thickness (:attr:`binsim.reader.StoredObject.thickness`, metres) if that is less: a 2 mm disk lying
    flat lies wholly within 5 mm of the floor and would be cropped away.

    Parameters
    ----------
    models : iterable of StoredObject
    """
    return min(BIN_MARGIN, 0.4 * min((m.thickness for m in models), default=np.inf))


def crop_scene(scene, config, margin=BIN_MARGIN):
    """The scene restricted to points inside the bin interior (floor and walls removed), or above the table.

    A dataset without a bin in its config (a BOP dataset not made by binsim) keeps all points.
    ``margin`` is :func:`crop_to_bin`'s (see :func:`bin_margin`).
    """
    if "bin" not in config:
        return scene
    table = config.get("layout", {}).get("type") == "table"  # format-2 configs have no layout: a bin
    keep = crop_to_bin(scene.points, scene.T_world_camera, config["table"]["size"] if table else config["bin"]["inner"],
                       margin)
    return replace(scene, points=scene.points[keep], pixel=scene.pixel[keep])


def scene_normals(points, radius, max_nn):
    """
    Normals of a scene cloud from its neighbourhood, oriented towards the camera.

    Parameters
    ----------
    points : (n, 3) float
      Camera frame, so the camera sits at the origin.
    radius : float
      Neighbourhood radius, metres (Open3D hybrid search).
    max_nn : int
      At most this many nearest neighbours within ``radius``.

    Returns
    -------
    normals : (n, 3) float
      Unit normals with ``normal . point <= 0``; zero where a point has too few neighbours.
    """
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64).reshape(-1, 3)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    pcd.orient_normals_towards_camera_location(np.zeros(3))
    return np.asarray(pcd.normals)


@contextmanager
def single_threaded():
    """
    Run Open3D on one thread inside the block.

    Its parallel RANSAC draws from one shared generator in thread order, and its
    parallel ICP reductions sum in thread order, so only a single thread makes
    their results reproducible bit for bit.
    """
    import open3d as o3d

    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(1)
    try:
        yield
    finally:
        o3d.utility.set_max_threads(threads)


def voxel_ids(points, voxel):
    """Dense voxel index of each point, (n,) int, numbered in the order of the voxel keys."""
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    _, ids = np.unique(flat, return_inverse=True)
    return ids.ravel()


def normal_aware_voxel_grid(points, normals, voxel, max_angle=MAX_NORMAL_ANGLE):
    """
    Subsample a cloud on a voxel grid without merging surfaces of different orientation.

    Lef 2019, Algorithm 1. The points of each voxel are clustered greedily by
    normal, in input order: a point joins the cluster whose mean normal is
    closest to its own if that is within ``max_angle``, else it starts a new
    cluster. Each cluster gives one point (the mean of its points) with the
    normalised mean of its normals, so at an edge or a corner the faces keep
    their own points where a plain voxel grid would average them into one
    point with a meaningless normal.

    Vectorised with numpy: points are sorted by voxel, and the loop runs over
    the rank of a point within its voxel (at most the largest voxel's point
    count), handling that rank of every voxel at once.

    Parameters
    ----------
    points : (n, 3) float
    normals : (n, 3) float
      Need not be unit length; points with a zero or non-finite normal are dropped.
    voxel : float
      Edge of the cubic voxels, same unit as ``points``.
    max_angle : float
      Largest angle between a point's normal and its cluster's mean normal, radians.

    Returns
    -------
    points : (m, 3) float64
    normals : (m, 3) float64
      Unit length. Ordered by voxel, then by cluster within the voxel.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(n, axis=1)
    ok = np.isfinite(length) & (length > 1e-12) & np.isfinite(p).all(axis=1)
    p, n = p[ok], n[ok] / length[ok, None]
    if len(p) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    vox = voxel_ids(p, voxel)
    counts = np.bincount(vox)
    by_voxel = np.argsort(vox, kind="stable")
    rank = np.empty(len(p), dtype=np.int64)
    rank[by_voxel] = np.arange(len(p)) - (np.cumsum(counts) - counts)[vox[by_voxel]]
    by_rank = np.lexsort((vox, rank))  # rank-major: every block holds each voxel at most once
    cos_max = np.cos(max_angle)
    cap = 4
    sums = np.zeros((len(counts), cap, 3))  # running normal sums of each voxel's clusters
    used = np.zeros(len(counts), dtype=np.int64)
    cluster = np.empty(len(p), dtype=np.int64)
    start = 0
    for size in np.bincount(rank):
        idx = by_rank[start:start + size]
        start += size
        v, nv = vox[idx], n[idx]
        s = sums[v]
        cos = np.einsum("kcj,kj->kc", s, nv) / np.maximum(np.linalg.norm(s, axis=2), 1e-300)
        cos[np.arange(cap) >= used[v][:, None]] = -np.inf
        best = cos.argmax(axis=1)
        join = cos[np.arange(size), best] >= cos_max
        c = np.where(join, best, used[v])
        used[v[~join]] += 1
        if used.max() > cap:
            grown = np.zeros((len(counts), 2 * cap, 3))
            grown[:, :cap] = sums
            sums, cap = grown, 2 * cap
        sums[v, c] += nv
        cluster[idx] = c
    _, label = np.unique(vox * cap + cluster, return_inverse=True)
    label = label.ravel()
    size = np.bincount(label).astype(np.float64)
    mean_p = np.stack([np.bincount(label, p[:, k]) for k in range(3)], axis=1) / size[:, None]
    sum_n = np.stack([np.bincount(label, n[:, k]) for k in range(3)], axis=1)
    return mean_p, sum_n / np.linalg.norm(sum_n, axis=1, keepdims=True)


def voxel_centres(points, voxel):
    """
    Plain voxel-grid subsampling: the mean point of each occupied voxel.

    Parameters
    ----------
    points : (n, 3) float
    voxel : float

    Returns
    -------
    (m, 3) float64
      Ordered by voxel key.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros((0, 3))
    ids = voxel_ids(p, voxel)
    count = np.bincount(ids).astype(np.float64)
    return np.stack([np.bincount(ids, p[:, k]) for k in range(3)], axis=1) / count[:, None]


def model_cloud(model, voxel):
    """
    The model's points and outward normals on the normal-aware voxel grid.

    Parameters
    ----------
    model : StoredObject or ObjectModel
      Uses ``model_points`` and ``model_normals`` (object frame, metres).
    voxel : float
      Metres.

    Returns
    -------
    points, normals : (m, 3) float64
    """
    return normal_aware_voxel_grid(model.model_points, model.model_normals, voxel)


def scene_cloud(points, voxel, normal_radius, normal_max_nn):
    """
    Scene normals at full resolution (towards the camera), then the normal-aware voxel grid.

    Parameters
    ----------
    points : (n, 3) float
      Camera frame, metres.
    voxel : float
      Metres.
    normal_radius : float
      Neighbourhood radius of the normals, metres.
    normal_max_nn : int
      Neighbour cap of the normals.

    Returns
    -------
    points, normals : (m, 3) float64
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return normal_aware_voxel_grid(points, scene_normals(points, normal_radius, normal_max_nn), voxel)
