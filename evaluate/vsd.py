"""Visible Surface Discrepancy (VSD; Hodaň et al. 2016, as BOP 2019 scores it), rendered by binsim's ray caster.

The error functions are pure and take distance images (distance from the camera
centre along the pixel's ray, not Z-depth; 0 where there is no surface), in any one
unit. :class:`DepthRenderer` ray-casts an object's Z-depth at a pose in a window of
the image, in binsim's pixel convention (pixel ``(u, v)`` is the ray through image
point ``(u, v)``, OpenCV's), which the test depth of a binsim scene follows too.
:func:`vsd_errors` scores the pose pairs of one object in one image, rendering them
in bop_toolkit's pixel convention by default (:data:`BOP_RENDER_SHIFT`).
"""

import numpy as np
import open3d as o3d

from binsim.bop_write import VSD_DELTA
from binsim.camera import hits
from binsim.pinhole import Camera, pixel_rays

from . import _checks
from .metrics import hull_points

# BOP 2019: misalignment tolerances tau, as fractions of the object diameter.
VSD_TAUS = tuple(np.arange(0.05, 0.51, 0.05))
# Pixels added to the principal point (cx and cy) when VSD renders a pose: bop_toolkit's OpenGL
# renderer maps image point K X to window coordinates, whose pixel (u, v) is sampled at its
# centre (u + 0.5, v + 0.5), so its renders lie half a pixel up and to the left of binsim's ray
# cast through (u, v); a principal point moved by -0.5 px reproduces them (docs/evaluate.md).
BOP_RENDER_SHIFT = -0.5


def distance_image(depth, K, window=None):
    """Distance from the camera centre of each pixel's surface point, as bop_toolkit's ``depth_im_to_dist_im``.

    Parameters
    ----------
    depth : (h, w) float
        Z-depth, 0 where there is no surface.
    K : (3, 3) float
        Camera matrix [px].
    window : (u0, v0, w, h) or None
        Where ``depth`` lies in the image; None: it is the whole image.

    Returns
    -------
    (h, w) float64
        ``depth * ||((u - cx) / fx, (v - cy) / fy, 1)||`` in the unit of ``depth``, 0 where it is 0.
    """
    h, w = depth.shape
    u0, v0 = (0, 0) if window is None else window[:2]
    x = (np.arange(u0, u0 + w) - K[0, 2]) / K[0, 0]
    y = (np.arange(v0, v0 + h) - K[1, 2]) / K[1, 1]
    return depth * np.sqrt(x[None, :] ** 2 + y[:, None] ** 2 + 1.0)


def visible_mask(dist_test, dist_model, delta):
    """Where a rendered model is visible in a test image (bop_toolkit's ``bop19`` visibility).

    Parameters
    ----------
    dist_test, dist_model : (h, w) float
        Distance images of the scene and of the model alone.
    delta : float
        Tolerance: the model may lie up to ``delta`` behind the scene's surface.

    Returns
    -------
    (h, w) bool
        The model's pixels not more than ``delta`` behind the test surface, or where the test
        image has no depth (a dropout counts as visible, so shiny parts can still be scored).
    """
    return (dist_model > 0) & ((dist_model - dist_test <= delta) | (dist_test == 0))


def vsd(dist_test, dist_est, dist_gt, delta, taus, diameter):
    """Visible Surface Discrepancy of one estimate against one ground-truth pose, BOP 2019 ("step" cost).

    Parameters
    ----------
    dist_test, dist_est, dist_gt : (h, w) float
        Distance images of the scene and of the model alone at the estimated and the
        ground-truth pose, on the same pixels (any window holding both silhouettes).
    delta : float
        Visibility tolerance (:func:`visible_mask`), unit of the images.
    taus : (T,) float
        Misalignment tolerances as fractions of ``diameter``.
    diameter : float
        Object diameter, unit of the images.

    Returns
    -------
    (T,) float
        Per tau, in [0, 1]: the share of the union of the two visible surfaces where the
        surfaces are not both visible within ``tau * diameter`` of each other; 1 when
        neither is visible.
    """
    taus = np.asarray(taus, dtype=np.float64)
    visib_gt = visible_mask(dist_test, dist_gt, delta)
    # The estimate is also visible where the ground truth is and it has a surface (Hodaň 2016, eq. 14).
    visib_est = visible_mask(dist_test, dist_est, delta) | (visib_gt & (dist_est > 0))
    inter = visib_gt & visib_est
    n_union = np.count_nonzero(visib_gt | visib_est)
    if n_union == 0:
        return np.ones(len(taus))
    dists = np.abs(dist_gt[inter] - dist_est[inter]) / diameter
    misaligned = np.count_nonzero(dists[:, None] >= taus, axis=0)
    return (misaligned + n_union - np.count_nonzero(inter)) / n_union


def sphere_projections_overlap(t_a, t_b, radius):
    """Whether the image discs of two spheres overlap, as bop_toolkit approximates it (radius / z).

    Parameters
    ----------
    t_a, t_b : (n, 3) float
        Sphere centres, camera frame.
    radius : float
        Their radius, unit of the centres.

    Returns
    -------
    (n,) bool
        ``|a / a_z - b / b_z| < radius (1 / a_z + 1 / b_z)`` over the first two coordinates;
        False where a centre has z = 0.
    """
    t_a, t_b = np.atleast_2d(t_a), np.atleast_2d(t_b)
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = np.linalg.norm(t_a[:, :2] / t_a[:, 2:] - t_b[:, :2] / t_b[:, 2:], axis=1)
        return (t_a[:, 2] != 0) & (t_b[:, 2] != 0) & (gap < radius * (1.0 / t_a[:, 2] + 1.0 / t_b[:, 2]))


class DepthRenderer:
    """Z-depth of one mesh alone at any pose, ray-cast (binsim's pixel convention) in a window of the image.

    The mesh is put into the ray caster once, in its own frame; each pose moves the rays
    instead (a rigid motion keeps the ray parameter, so it stays the camera's Z-depth).

    Parameters
    ----------
    vertices : (V, 3) float
        Mesh vertices, in the unit of the poses (mm for scoring).
    faces : (F, 3) int
    """

    def __init__(self, vertices, faces):
        vertices = _checks.points(vertices, "vertices")
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)),
                                  o3d.core.Tensor(np.asarray(faces, dtype=np.uint32)))
        self._hull = hull_points(vertices)

    def window(self, R, t, K, width, height):
        """Pixel window ``(u0, v0, w, h)`` holding the mesh's silhouette at pose (R, t), or None if off-image.

        The whole image when part of the mesh is not in front of the camera.
        """
        posed = self._hull @ R.T + t
        if np.any(posed[:, 2] <= 0):
            return 0, 0, width, height
        uv = posed[:, :2] / posed[:, 2:] * np.diag(K)[:2] + K[:2, 2]
        u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int), 0)
        u1 = min(int(np.ceil(uv[:, 0].max())), width - 1)
        v1 = min(int(np.ceil(uv[:, 1].max())), height - 1)
        if u1 < u0 or v1 < v0:
            return None
        return int(u0), int(v0), u1 - u0 + 1, v1 - v0 + 1

    def render(self, R, t, K, width, height, window):
        """(h, w) float32 Z-depth of the mesh at pose (R, t) in ``window`` (u0, v0, w, h); 0 where it is not hit."""
        rays = pixel_rays(Camera(np.asarray(K, dtype=np.float64), width, height, np.eye(4)), window)
        # Into the mesh frame: origin R^T (0 - t), direction R^T d (row vectors: d @ R).
        local = np.empty_like(rays)
        local[..., :3] = -(R.T @ t)
        local[..., 3:] = rays[..., 3:] @ R
        return hits(self._scene, local, normals=False)[0]


def _paste(image, window, into):
    """``image`` placed at ``window`` (u0, v0, w, h) inside the window ``into``, zeros elsewhere."""
    out = np.zeros((into[3], into[2]))
    u, v = window[0] - into[0], window[1] - into[1]
    out[v:v + window[3], u:u + window[2]] = image
    return out


def vsd_errors(dist_test, K, renderer, R_est, t_est, R_gt, t_gt, diameter, delta=VSD_DELTA, taus=VSD_TAUS, *,
               centre=None, radius=None, render_shift=BOP_RENDER_SHIFT):
    """VSD of every estimate against every ground-truth pose of one object in one image.

    Each pose is rendered once, in its own window; a pair is compared in the union of its
    two windows (outside it both renders are empty). As bop_toolkit, a pair whose bounding
    spheres' projections do not overlap has VSD 1 without rendering. The renders follow
    bop_toolkit's pixel convention by default (``render_shift``) and become distance images
    through the unshifted ``K``, as bop_toolkit's ``depth_im_to_dist_im_fast`` does.

    Parameters
    ----------
    dist_test : (H, W) float
        Distance image of the test depth (:func:`distance_image`), unit of ``t``.
    K : (3, 3) float
        Camera matrix [px].
    renderer : DepthRenderer
        The object's mesh, unit of ``t``.
    R_est : (n, 3, 3) float
    t_est : (n, 3) float
    R_gt : (k, 3, 3) float
    t_gt : (k, 3) float
    diameter : float
        Object diameter, unit of ``t``.
    delta : float
        Visibility tolerance, unit of ``t`` (default ``binsim.bop_write.VSD_DELTA``, 15 mm).
    taus : (T,) float
        Misalignment tolerances, fractions of the diameter (default :data:`VSD_TAUS`).
    centre : (3,) float, optional
        Centre of the bounding sphere in the model frame, unit of ``t``: the model's centre
        (:func:`evaluate.centre.surface_centroid`) makes the test independent of where the
        mesh's origin lies. Default the origin (bop_toolkit's).
    radius : float, optional
        Radius of the bounding sphere, unit of ``t``: the largest distance from ``centre`` to
        a vertex holds the whole mesh. Default 0.5 * ``diameter`` (bop_toolkit's).
    render_shift : float
        Pixels added to K's cx and cy for the renders: :data:`BOP_RENDER_SHIFT` (-0.5,
        bop_toolkit's renderer) by default, 0 for binsim's convention (the test depth's).

    Returns
    -------
    (n, k, T) float
        VSD per pair and tau.
    """
    height, width = dist_test.shape
    n, k = len(R_est), len(R_gt)
    out = np.ones((n, k, len(taus)))
    c = np.zeros(3) if centre is None else _checks.translations(centre, "centre")
    overlap = sphere_projections_overlap(np.repeat(R_est @ c + t_est, k, axis=0), np.tile(R_gt @ c + t_gt, (n, 1)),
                                         0.5 * diameter if radius is None else radius).reshape(n, k)
    K_render = np.array(K, dtype=np.float64)
    K_render[:2, 2] += render_shift
    renders = {}

    def rendered(key, R, t):
        """(window, distance image) of a pose, rendered once; window None when off-image."""
        if key not in renders:
            win = renderer.window(R, t, K_render, width, height)
            renders[key] = (win, None if win is None else distance_image(
                renderer.render(R, t, K_render, width, height, win).astype(np.float64), K, win))
        return renders[key]

    for i, j in zip(*np.nonzero(overlap)):
        (we, de), (wg, dg) = rendered(("est", i), R_est[i], t_est[i]), rendered(("gt", j), R_gt[j], t_gt[j])
        wins = [w for w in (we, wg) if w is not None]
        if not wins:
            continue
        u0, v0 = min(w[0] for w in wins), min(w[1] for w in wins)
        union = (u0, v0, max(w[0] + w[2] for w in wins) - u0, max(w[1] + w[3] for w in wins) - v0)
        blank = np.zeros((union[3], union[2]))
        out[i, j] = vsd(dist_test[v0:v0 + union[3], u0:u0 + union[2]],
                        blank if we is None else _paste(de, we, union),
                        blank if wg is None else _paste(dg, wg, union), delta, taus, diameter)
    return out
