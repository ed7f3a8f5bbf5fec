"""A colour-free change baseline: the table plane, Euclidean clusters above it, Hungarian matching.

Per state (the first capture only): the table plane by RANSAC (Open3D ``segment_plane``), the
points more than ``height_margin`` above it, clustered by DBSCAN (Open3D ``cluster_dbscan``) on a
voxel grid; each cluster is a segment with its centroid and principal extents. The two states'
segments are matched one-to-one by Hungarian assignment (scipy ``linear_sum_assignment``) on
centroid distance plus a volume term; the removed segment is the unmatched one of ``before`` (or
the worst match when the counts agree), the onto-segment the matched one that grew most.
Not a method of the IAOD report: a baseline that does without its colour contours and Gaussians.
"""

import numpy as np

from binsim.errors import UsageError

from .base import ChangeEstimator, ChangeResult, Segment


def table_heights(points, voxel_size, plane_distance, iterations, seed):
    """
    Height of every point above the dominant plane (the table), positive towards the camera.

    Parameters
    ----------
    points : (n, 3) float
      Camera frame (the camera at the origin), metres.
    voxel_size : float
      The plane is fitted to the cloud down-sampled on this grid, metres.
    plane_distance : float
      RANSAC inlier distance, metres.
    iterations : int
    seed : int
      Open3D's RANSAC seed (single-threaded: reproducible).

    Returns
    -------
    heights : (n,) float64
    plane : (4,) float64
      (a, b, c, d) with unit normal (a, b, c) and d > 0: height = n . p + d.
    """
    import open3d as o3d

    from evaluate.estimators.preprocess import single_threaded

    p = np.asarray(points, dtype=np.float64)
    with single_threaded():
        o3d.utility.random.seed(int(seed))
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)).voxel_down_sample(voxel_size)
        plane, _ = pcd.segment_plane(plane_distance, 3, int(iterations))
    plane = np.asarray(plane, dtype=np.float64)
    plane /= np.linalg.norm(plane[:3])
    if plane[3] < 0:  # the camera (origin) on the positive side
        plane = -plane
    return p @ plane[:3] + plane[3], plane


def clusters(points, voxel_size, eps, min_points):
    """
    Euclidean clusters (DBSCAN) of ``points``, run on their voxel centroids.

    Parameters
    ----------
    points : (n, 3) float
    voxel_size : float
      Grid of the centroids, metres.
    eps : float
      DBSCAN neighbourhood, metres.
    min_points : int
      DBSCAN core-point count (voxels).

    Returns
    -------
    (n,) int
      Cluster of each point, -1 for noise.
    """
    import open3d as o3d

    from evaluate.estimators.preprocess import single_threaded, voxel_ids

    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0, dtype=int)
    ids = voxel_ids(p, voxel_size)
    n_vox = ids.max() + 1
    centroids = np.zeros((n_vox, 3))
    np.add.at(centroids, ids, p)
    centroids /= np.bincount(ids, minlength=n_vox)[:, None]
    with single_threaded():
        labels = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centroids)).cluster_dbscan(
            eps, int(min_points), print_progress=False))
    return labels[ids]


class Geometric(ChangeEstimator):
    """
    Colour-free baseline: table plane, clusters above it, Hungarian matching, growth as the merge cue.

    All values are chosen for binsim's table scenes (the gear set at 0.75 m, 640x480); none comes
    from the IAOD report, which has no such baseline. ``docs/changes.md`` says why each.

    Parameters
    ----------
    voxel_size : float
      Grid for the plane fit and the clustering, metres (0.003: about two depth pixels at 0.75 m).
    plane_distance : float
      RANSAC inlier distance of the table plane, metres (0.003: about 2 sigma of kinect-v1's depth
      noise at 0.75 m).
    plane_iterations : int
    height_margin : float
      Points this far above the plane are objects, metres. 0.005: kinect-v1's 1/8 px disparity
      steps are 2.9 mm at 1 m, and the table two steps up formed flat false clusters at a 4 mm
      margin (measured); the thinnest gear-set parts (the 8 mm bar and shaft lying down) keep
      3 mm of their tops above it. It was 6 mm while parts rested 1 mm above the table
      (Bullet's margin, before exact contact): the shaft's top band then fell under the
      cluster size in small images.
    cluster_eps : float
      DBSCAN neighbourhood, metres (0.008: under the 0.03 m default gap between parts, above the
      voxel diagonal).
    cluster_min_points : int
      DBSCAN core-point count, voxels (4).
    min_segment_points : int
      Smaller clusters (depth points) are dropped (50: sensor speckle, not parts).
    distance_scale : float
      Metres of centroid distance worth a cost of 1 (0.02: a quarter of the largest part).
    volume_weight : float
      Weight of |ln(V_before / V_after)|, V the product of the principal extents (1.0).
    no_change_threshold : float
      Equal counts and every match cheaper than this is no change (0.5: 1 cm of centroid shift or
      a 65 % volume change).
    merged_threshold : float
      ln(V_after / V_before) above which the grown segment is the onto-part, when the removed
      segment has no match (0.2: twice the largest growth of an unchanged segment under kinect-v1,
      0.1, measured; a shaft mounted on a gear grows it by 0.9-1.6, into the L-support by 0.12).
    onto_distance : float
      When the removed segment is matched (as many segments after as before: the part moved but
      stayed a cluster of its own, or was taken off another part), the before-segment nearest its
      new centroid is the onto-part if nearer than this, metres (0.04: a shaft standing in a
      gear's bore has its centroid 2-3 cm from the gear's; parts lie 3 cm apart and more).
      ``merged_score`` is then ln(onto_distance / distance).
    seed : int
      Open3D's RANSAC seed.
    """

    def __init__(self, voxel_size=0.003, plane_distance=0.003, plane_iterations=1000, height_margin=0.005,
                 cluster_eps=0.008, cluster_min_points=4, min_segment_points=50, distance_scale=0.02,
                 volume_weight=1.0, no_change_threshold=0.5, merged_threshold=0.2, onto_distance=0.04, seed=0):
        self.voxel_size = voxel_size
        self.plane_distance = plane_distance
        self.plane_iterations = plane_iterations
        self.height_margin = height_margin
        self.cluster_eps = cluster_eps
        self.cluster_min_points = cluster_min_points
        self.min_segment_points = min_segment_points
        self.distance_scale = distance_scale
        self.volume_weight = volume_weight
        self.no_change_threshold = no_change_threshold
        self.merged_threshold = merged_threshold
        self.onto_distance = onto_distance
        self.seed = seed

    def fit(self, objects):
        """Check the parameters; the baseline learns nothing from the parts. Returns self."""
        for name in ("voxel_size", "plane_distance", "height_margin", "cluster_eps", "distance_scale",
                     "no_change_threshold", "onto_distance"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not v > 0:
                raise UsageError(f"parameter '{name}' = {v!r}: must be a number > 0")
        for name in ("volume_weight", "merged_threshold"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not v >= 0:
                raise UsageError(f"parameter '{name}' = {v!r}: must be a number >= 0")
        for name in ("plane_iterations", "cluster_min_points", "min_segment_points", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "seed" else 1):
                raise UsageError(f"parameter '{name}' = {v!r}: must be an integer >= {0 if name == 'seed' else 1}")
        return super().fit(objects)

    def state(self, capture):
        """The segments of one capture: list of Segment (``extra``: ``extent`` (3,) m, ``volume`` m^3, ``height`` m)."""
        p = capture.points.astype(np.float64)
        if len(p) < 3:
            return []
        h, plane = table_heights(p, self.voxel_size, self.plane_distance, self.plane_iterations, self.seed)
        above = np.flatnonzero(h > self.height_margin)
        labels = clusters(p[above], self.voxel_size, self.cluster_eps, self.cluster_min_points)
        out = []
        for c in range(labels.max() + 1 if len(labels) else 0):
            idx = above[labels == c]
            if len(idx) < self.min_segment_points:
                continue
            q = p[idx]
            centre = q.mean(axis=0)
            eig = np.clip(np.linalg.eigvalsh(np.cov(q, rowvar=False, bias=True)), 0, None)[::-1]
            extent = 2 * np.sqrt(eig) + self.voxel_size  # + a voxel: a flat cluster keeps a volume > 0
            out.append(Segment(mask=capture.mask(idx), centre=centre, n_points=len(idx),
                               extra=dict(extent=extent, volume=float(np.prod(extent)), height=float(h[idx].max()),
                                          plane=plane)))
        return out

    def _infer(self, before, after):
        from scipy.optimize import linear_sum_assignment

        seg_b, seg_a = self.state(before[0]), self.state(after[0])
        n_b, n_a = len(seg_b), len(seg_a)
        cost = np.zeros((n_b, n_a))
        growth = np.zeros((n_b, n_a))
        for i, b in enumerate(seg_b):
            for j, a in enumerate(seg_a):
                growth[i, j] = np.log(a.extra["volume"] / b.extra["volume"])
                cost[i, j] = (np.linalg.norm(b.centre - a.centre) / self.distance_scale
                              + self.volume_weight * abs(growth[i, j]))
        rows, cols = linear_sum_assignment(cost) if n_b and n_a else (np.zeros(0, int), np.zeros(0, int))
        matches = [(int(i), int(j), float(cost[i, j])) for i, j in zip(rows, cols)]
        worst = max((c for _, _, c in matches), default=0.0)
        no_change = n_b == n_a and worst <= self.no_change_threshold
        result = dict(before=seg_b, after=seg_a, cost=cost, matches=matches, removed=None, removed_score=0.0,
                      merged=None, merged_score=0.0, merged_ranking=[], no_change=bool(no_change),
                      no_change_score=float(1.0 / (1.0 + worst / self.no_change_threshold)) if n_b == n_a else 0.0)
        matched = {i: j for i, j, _ in matches}
        unmatched = [i for i in range(n_b) if i not in matched]
        if not no_change and n_b:
            if unmatched:
                row_min = cost.min(axis=1) if n_a else np.zeros(n_b)
                removed = max(unmatched, key=lambda i: (row_min[i], -i))
                result.update(removed=int(removed), removed_score=float(row_min[removed]))
            elif matches:
                removed, _, c = max(matches, key=lambda m: (m[2], -m[0]))
                result.update(removed=int(removed), removed_score=float(c))
        removed = result["removed"]
        if removed is not None and removed in matched:
            # As many segments after as before: the removed part did not join another cluster but
            # moved (a mount that leaves the part's own cluster apart) or shrank its own (a part
            # taken off another). Its new place names the onto-part: the nearest other segment.
            new = seg_a[matched[removed]].centre
            ranking = sorted(((i, float(np.log(self.onto_distance / max(np.linalg.norm(b.centre - new), 1e-9))))
                              for i, b in enumerate(seg_b) if i != removed), key=lambda ig: (-ig[1], ig[0]))
            threshold = 0.0
        else:
            ranking = sorted(((i, float(growth[i, j])) for i, j in matched.items() if i != removed),
                             key=lambda ig: (-ig[1], ig[0]))
            threshold = self.merged_threshold
        result["merged_ranking"] = ranking
        if ranking:
            result["merged_score"] = ranking[0][1]
            if removed is not None and ranking[0][1] > threshold:
                result["merged"] = int(ranking[0][0])
        return ChangeResult(**result)
