"""binsim's own Point Pair Feature estimator: Drost et al. 2010 with Vidal et al. 2018's extensions and postprocessing.

The method of Lef 2019 (§2.2–2.3, §3.2.2–3.2.3, Algorithms 2–4). Every
extension and postprocessing step is a switch, so one class is plain Drost,
Drost with the voting extensions, or Vidal's full pipeline. Set-up is numpy
and scipy; the pair loops are numba (:mod:`.ppf_kernels`).
"""

import numpy as np
from scipy.spatial import cKDTree

from binsim.errors import UsageError
from binsim.units import MM

from .base import MIN_SCENE_POINTS, Estimator, ranked
from .pose_clustering import cluster_poses
from .preprocess import model_cloud, scene_cloud, single_threaded, voxel_centres, voxel_ids

# The 32- (here 64-) bit vote flags hold one bit per alpha bin.
MAX_ANGLES = 64
# Vidal et al. 2018: a pose is rejected when more of its visible points than these shares are ...
MAX_OCCLUDED = 0.90       # ... behind the scene surface
MAX_INCONSISTENT = 0.15   # ... in front of it
# Ours: a pose is a duplicate when better poses already explain more than this share of its scene points.
MAX_SHARED = 0.5
# Continuous symmetries are tried in steps of about 2 x this many radians in clustering:
# 6 deg, well inside every rotation threshold of the thesis (15-45 deg).
CLUSTER_SYM_STEP = 0.05


def table_size(tau_d, n_angles):
    """
    Bins of the quantised feature: (distance bins, bins per angle).

    The largest model pair distance is at most diam(M) = d_dist / tau_d, and
    angles lie in [0, pi], so pi / d_angle + 1 bins hold them.
    """
    return int(np.floor(1.0 / tau_d)) + 2, n_angles // 2 + 1


def visible(points, normals, T):
    """
    Model points of each pose that face the camera (Algorithm 4: n . (c - p) > 0, camera at the origin).

    Parameters
    ----------
    points, normals : (m, 3) float
      Model cloud in the object frame.
    T : (k, 4, 4) float
      Poses, object to camera.

    Returns
    -------
    posed : (k, m, 3) float
      Model points in the camera frame.
    mask : (k, m) bool
      True where the point faces the camera.
    """
    R, t = T[:, :3, :3], T[:, :3, 3]
    posed = np.einsum("kij,mj->kmi", R, points) + t[:, None, :]
    facing = np.einsum("kij,mj->kmi", R, normals)
    return posed, np.einsum("kmi,kmi->km", facing, -posed) > 0


def scene_support(posed, mask, scene_tree, radius):
    """
    Vidal's re-score and the scene points behind it: visible model points with a scene point closer than ``radius``.

    Parameters
    ----------
    posed : (k, m, 3) float
    mask : (k, m) bool
      From :func:`visible`.
    scene_tree : scipy.spatial.cKDTree
      Of the scene points, camera frame.
    radius : float
      Metres (Vidal et al.: d_dist / 2).

    Returns
    -------
    score : (k,) float
      The number of such model points per pose.
    support : list of k (s,) int arrays
      The distinct scene points they found, per pose.
    """
    dist, idx = scene_tree.query(posed[mask], distance_upper_bound=radius)
    hit = np.zeros(mask.shape, dtype=bool)
    hit[mask] = dist < radius
    nearest = np.full(mask.shape, -1)
    nearest[mask] = idx
    return hit.sum(axis=1).astype(np.float64), [np.unique(nearest[k][hit[k]]) for k in range(len(mask))]


def suppress_shared(support, n_scene, max_shared=MAX_SHARED):
    """
    Keep each pose, best first, unless a kept pose already explains most of its scene points.

    Two parts cannot show the same surface, so a pose whose supporting scene
    points are mostly claimed by a better one is a duplicate of it: the same
    part again, or a look-alike pose of it (a near-symmetric flip).

    Parameters
    ----------
    support : list of (s,) int arrays
      Scene points (or cells of them) supporting each pose, poses best first (:func:`scene_support`).
    n_scene : int
      Number of scene points (or cells).
    max_shared : float
      Largest share of a kept pose's support that better poses may claim.

    Returns
    -------
    keep : (c,) int
      Indices of the kept poses, in order.
    """
    claimed = np.zeros(n_scene, dtype=bool)
    keep = []
    for k, s in enumerate(support):
        if len(s) and claimed[s].mean() <= max_shared:
            keep.append(k)
            claimed[s] = True
    return np.array(keep, dtype=np.int64)


def depth_classes(posed, mask, depth, K, threshold, slack=0.0):
    """
    Shares of each pose's visible points that fit, hide behind or float in front of the scene.

    Each visible model point is projected into the depth image and its z
    compared with the scene's z at that pixel (Algorithm 4's filter). A point
    counts as in front of the scene only if it is in front of every scene
    point within ``slack`` of its pixel (ours): a pose a few millimetres off
    puts the points along the part's outline onto the background's pixels.

    Parameters
    ----------
    posed : (k, m, 3) float
    mask : (k, m) bool
      From :func:`visible`.
    depth : (H, W) float
      Scene Z-depth, metres; 0 or non-finite = no return.
    K : (3, 3) float
      Pinhole intrinsics, OpenCV pixel convention.
    threshold : float
      Largest |z_model - z_scene| of an inlier, metres.
    slack : float
      Lateral tolerance of the "in front" test, metres, turned into a square
      window of pixels at the median depth of the points.

    Returns
    -------
    occluded : (k,) float
      Share behind the scene surface, outside the image or on pixels without
      a return (nothing there contradicts the pose).
    inconsistent : (k,) float
      Share in front of the scene surface: the sensor would have seen them.
      Poses without visible points get 1 for both.
    """
    from scipy.ndimage import minimum_filter

    H, W = depth.shape
    p = posed[mask]
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(K[0, 0] * p[:, 0] / z + K[0, 2])
        v = np.rint(K[1, 1] * p[:, 1] / z + K[1, 2])
    inside = (z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    rows, cols = v[inside].astype(np.int64), u[inside].astype(np.int64)
    valid = np.isfinite(depth) & (depth > 0)
    scene_z = np.zeros(len(p))
    scene_z[inside] = np.where(valid, depth, 0.0)[rows, cols]
    radius = int(np.ceil(K[0, 0] * slack / np.median(z[inside]))) if slack > 0 and inside.any() else 0
    nearest = np.zeros(len(p))
    nearest[inside] = minimum_filter(np.where(valid, depth, np.inf), size=2 * radius + 1)[rows, cols]
    seen = scene_z > 0
    behind = ~seen | (z > scene_z + threshold)
    front = seen & (z < nearest - threshold)
    n = np.maximum(mask.sum(axis=1), 1)
    occluded, inconsistent = np.ones(mask.shape[0]), np.ones(mask.shape[0])
    for out, cls in ((occluded, behind), (inconsistent, front)):
        per = np.zeros(mask.shape)
        per[mask] = cls
        out[:] = np.where(mask.any(axis=1), per.sum(axis=1) / n, 1.0)
    return occluded, inconsistent


class PPF(Estimator):
    """
    Point Pair Feature voting with Vidal et al. 2018's extensions and postprocessing.

    Lengths are relative to d_dist = tau_d x diam(M), where diam(M) is the
    model's bounding-box diagonal (Lef 2019, eq. 2.6), not BOP's diameter.

    Parameters
    ----------
    sampling_rate : float
      tau_d (eq. 2.6): d_dist is the voxel of the normal-aware grid of model
      and scene (Algorithm 1) and the pair-distance step.
    n_angles : int
      d_angle = 2 pi / n_angles (eq. 2.7) quantises the feature angles and alpha; at most 64.
    scene_ref_interval : int
      Every this many-th subsampled scene point is a reference point.
    max_reference_points : int or None
      At most this many reference points: the interval grows beyond
      ``scene_ref_interval`` on larger clouds. A small part in a large bin makes
      many d_dist cells, and the voting time grows with the reference points.
    cluster_translation : float
      Poses closer than this many d_dist ...
    cluster_rotation_deg : float
      ... and within this angle join a cluster.
    n_poses : int
      Hypotheses returned, best first.
    diameter_pairing : bool
      Vidal's first extension: pair a reference only with scene points closer than diam(M).
    neighbour_bins : bool
      Vidal's second extension: also vote from the neighbouring bins of features near a bin edge (eq. 2.9).
    vote_flags : bool
      Vidal's third extension: one vote per (feature bin, alpha_s bin) and reference point (§2.3.4).
    icp : bool
      Algorithm 4: refine each clustered pose by point-to-point ICP of its visible model points.
    rescore : bool
      Algorithm 4: score = visible model points within d_dist / 2 of the scene.
    filter : bool
      Algorithm 4: drop poses with more than 90 % occluded or 15 % non-consistent visible points
      (a point is non-consistent when in front of the scene everywhere within d_dist / 2 of its pixel).
    filter_threshold_mm : float
      Inlier band of the filter's z comparison, millimetres (tables 4.2's "filter threshold").
    symmetric_clustering : bool
      Ours: poses equal up to a symmetry of the part count as one pose in
      clustering (and are averaged as one); the thesis' clustering compares
      raw rotations, so each symmetric variant of an object forms a cluster of its own.
    suppress_duplicates : bool
      Ours: after postprocessing, drop every pose whose supporting scene
      points (those within d_dist / 2 of its visible points) are mostly
      explained by better-scored poses already. ICP pulls neighbouring
      clusters onto the same object, and near-symmetric parts give flipped
      look-alikes; the thesis' oracle assignment ignores such duplicates,
      a reader of the ranked list (BOP's greedy matching, a robot) does not.
    normal_radius : float
      Radius of the scene normal estimation, x d_dist.
    normal_max_nn : int
      At most this many neighbours per scene normal.
    icp_iterations : int
      Point-to-point ICP iterations per pose.
    icp_distance : float
      Largest ICP correspondence distance, x d_dist.
    scene_voxel : float
      The scene is first brought to about the model cloud's density on a
      plain voxel grid of this size (x d_dist); its normals are estimated
      there, and re-scoring and ICP compare with it.
    seed : int
      Unused: every step is deterministic.
    """

    def __init__(self, sampling_rate=0.05, n_angles=30, scene_ref_interval=5, cluster_translation=5.0,
                 cluster_rotation_deg=15.0, n_poses=15, diameter_pairing=True, neighbour_bins=True,
                 vote_flags=True, icp=False, rescore=True, filter=False, filter_threshold_mm=10.0,
                 symmetric_clustering=True, suppress_duplicates=True, normal_radius=0.5, normal_max_nn=30,
                 icp_iterations=10, icp_distance=1.0, scene_voxel=0.33, max_reference_points=4000, seed=0):
        self.sampling_rate = sampling_rate
        self.n_angles = n_angles
        self.scene_ref_interval = scene_ref_interval
        self.cluster_translation = cluster_translation
        self.cluster_rotation_deg = cluster_rotation_deg
        self.n_poses = n_poses
        self.diameter_pairing = diameter_pairing
        self.neighbour_bins = neighbour_bins
        self.vote_flags = vote_flags
        self.icp = icp
        self.rescore = rescore
        self.filter = filter
        self.filter_threshold_mm = filter_threshold_mm
        self.symmetric_clustering = symmetric_clustering
        self.suppress_duplicates = suppress_duplicates
        self.normal_radius = normal_radius
        self.normal_max_nn = normal_max_nn
        self.icp_iterations = icp_iterations
        self.icp_distance = icp_distance
        self.scene_voxel = scene_voxel
        self.max_reference_points = max_reference_points
        self.seed = seed

    def _check_params(self):
        if not 0 < self.sampling_rate < 1:
            raise UsageError(f"ppf: sampling_rate {self.sampling_rate}: must be in (0, 1)")
        if not 2 <= int(self.n_angles) <= MAX_ANGLES:
            raise UsageError(f"ppf: n_angles {self.n_angles}: must be an integer in 2..{MAX_ANGLES}")
        if int(self.scene_ref_interval) < 1:
            raise UsageError(f"ppf: scene_ref_interval {self.scene_ref_interval}: must be an integer >= 1")
        if self.max_reference_points is not None and int(self.max_reference_points) < 1:
            raise UsageError(f"ppf: max_reference_points {self.max_reference_points}: must be an integer >= 1 "
                             "or null")

    def fit(self, model):
        """
        Build the global model description: the hash table of all model pair features (§2.2.1).

        Parameters
        ----------
        model : StoredObject
          Uses ``model_points``, ``model_normals`` and ``bbox_diagonal``.

        Returns
        -------
        self
        """
        from ..symmetry import symmetry_transforms
        from .ppf_kernels import model_pairs

        self._check_params()
        self.symmetries_ = symmetry_transforms(model.symmetries if self.symmetric_clustering else None,
                                               CLUSTER_SYM_STEP)
        self.centre_ = np.asarray(model.model_points, dtype=np.float64).mean(axis=0)
        self.bbox_diagonal_ = float(model.bbox_diagonal)
        self.d_dist_ = self.sampling_rate * self.bbox_diagonal_
        self.d_angle_ = 2 * np.pi / int(self.n_angles)
        self.model_points_, self.model_normals_ = model_cloud(model, self.d_dist_)
        n_dist, n_ang = table_size(self.sampling_rate, int(self.n_angles))
        keys, reference, alpha, self.model_R_ = model_pairs(self.model_points_, self.model_normals_, self.d_dist_,
                                                            self.d_angle_, n_dist, n_ang)
        keep = np.flatnonzero(keys >= 0)
        order = keep[np.argsort(keys[keep], kind="stable")]
        self.offsets_ = np.concatenate([[0], np.cumsum(np.bincount(keys[order], minlength=n_dist * n_ang ** 3))])
        self.pair_reference_, self.pair_alpha_ = reference[order], alpha[order]
        return self

    def _vote(self, points, normals):
        """Raw poses and votes, one per scene reference point (Algorithms 2 and 3)."""
        from .ppf_kernels import vote

        step = int(self.scene_ref_interval)
        if self.max_reference_points is not None:
            step = max(step, -(-len(points) // int(self.max_reference_points)))
        refs = np.arange(0, len(points), step)
        if self.diameter_pairing:
            lists = cKDTree(points).query_ball_point(points[refs], self.bbox_diagonal_)
            nb_ptr = np.concatenate([[0], np.cumsum([len(x) for x in lists])]).astype(np.int64)
            nb_idx = np.concatenate(lists).astype(np.int64)
        else:
            nb_ptr, nb_idx = np.zeros(1, np.int64), np.zeros(0, np.int64)
        n_dist, n_ang = table_size(self.sampling_rate, int(self.n_angles))
        T, votes = vote(points, normals, refs, nb_ptr, nb_idx, not self.diameter_pairing, self.offsets_,
                        self.pair_reference_, self.pair_alpha_, self.model_points_, self.model_R_, self.d_dist_,
                        int(self.n_angles), n_dist, n_ang, bool(self.neighbour_bins), bool(self.vote_flags))
        found = votes > 0
        return T[found], votes[found]

    def _refine(self, T, posed, mask, scene_points, tree):
        """Point-to-point ICP (Open3D) of each pose's visible model points onto the nearby scene (``tree`` of it)."""
        import open3d as o3d

        reg = o3d.pipelines.registration
        distance = self.icp_distance * self.d_dist_
        reach = np.linalg.norm(self.model_points_ - self.model_points_.mean(axis=0), axis=1).max() + distance
        criteria = reg.ICPConvergenceCriteria(max_iteration=int(self.icp_iterations))
        out = T.copy()
        for k in range(len(T)):
            near = tree.query_ball_point(posed[k][mask[k]].mean(axis=0), reach) if mask[k].sum() >= 3 else []
            if len(near) < 3:
                continue
            source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.model_points_[mask[k]]))
            target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scene_points[np.sort(near)]))
            with single_threaded():
                result = reg.registration_icp(source, target, distance, T[k], reg.TransformationEstimationPointToPoint(),
                                              criteria)
            if result.fitness > 0:
                out[k] = np.asarray(result.transformation)
        return out

    def estimate(self, scene):
        """
        Ranked pose hypotheses of the part in a scene.

        Parameters
        ----------
        scene : Scene
          Uses ``points`` (n, 3) (camera frame, cropped to the bin); the
          filter also uses ``depth`` (H, W) and ``K`` (3, 3).

        Returns
        -------
        list of Hypothesis
          At most ``n_poses``, best first; [] for a cloud too small to match.
        """
        self._check_fitted()
        raw = np.asarray(scene.points, dtype=np.float64).reshape(-1, 3)
        if len(raw) < MIN_SCENE_POINTS:
            return []
        fine = voxel_centres(raw, self.scene_voxel * self.d_dist_)
        points, normals = scene_cloud(fine, self.d_dist_, self.normal_radius * self.d_dist_, self.normal_max_nn)
        if len(points) < MIN_SCENE_POINTS:
            return []
        T, votes = self._vote(points, normals)
        if len(T) == 0:
            return []
        T, score = cluster_poses(T, votes, self.cluster_translation * self.d_dist_,
                                 np.radians(self.cluster_rotation_deg), self.symmetries_, self.centre_)
        if self.icp or self.rescore or self.filter or self.suppress_duplicates:
            T, score = self._postprocess(T, score, fine, scene)
        return ranked(T[:self.n_poses], score[:self.n_poses])

    def _postprocess(self, T, score, fine, scene):
        """Algorithm 4 on every clustered pose: render, ICP, re-score, filter, sort; then drop duplicates."""
        tree = cKDTree(fine)
        posed, mask = visible(self.model_points_, self.model_normals_, T)
        if self.icp:
            T = self._refine(T, posed, mask, fine, tree)
            posed, mask = visible(self.model_points_, self.model_normals_, T)
        support_score, support = scene_support(posed, mask, tree, self.d_dist_ / 2)
        if self.rescore:
            score = support_score
        keep = np.ones(len(T), dtype=bool)
        if self.filter:
            occluded, inconsistent = depth_classes(posed, mask, np.asarray(scene.depth, dtype=np.float64),
                                                   np.asarray(scene.K, dtype=np.float64),
                                                   self.filter_threshold_mm / MM, self.d_dist_ / 2)
            keep = (occluded <= MAX_OCCLUDED) & (inconsistent <= MAX_INCONSISTENT)
        order = np.flatnonzero(keep)[np.argsort(-score[keep], kind="stable")]
        if self.suppress_duplicates:
            # compare supports on d_dist cells: two poses of one part find neighbouring, not equal, scene points
            cells = voxel_ids(fine, self.d_dist_)
            order = order[suppress_shared([np.unique(cells[support[k]]) for k in order], cells.max() + 1)]
        return T[order], score[order]
