"""The model's centre: the point of a mesh that errors are measured at, whatever its frame."""

import numpy as np

from evaluate import _checks


def surface_centroid(vertices, faces):
    """The model's centre: the area-weighted centroid of its surface (triangle centroids weighted by area).

    A point of the model that every frame agrees on, so that errors measured at it (``te``)
    and tests about it (the MSSD and VSD pre-checks) do not depend on where the mesh's
    origin lies: it moves with the mesh under any rigid transform (to rounding), and every
    isometry that maps the surface onto itself (a symmetry) fixes it, the surface's area
    measure being invariant. Unlike the vertices' mean it does not depend on the
    tessellation, and unlike the centre of mass it needs no closed surface (open shells,
    soups of bodies). It is a convex combination of the vertices, and under each symmetry S
    the displacement ``p -> (R_est p + t_est) - (R_gt (S_R p + S_t) + t_gt)`` is affine in
    ``p``, so its norm at the centre is at most its maximum over the vertices: MSSD is at
    least the distance between the two posed centres, less how far a declared symmetry
    moves the centre (0 for an exact one), and "posed centres a diameter apart" hides no
    MSSD below half a diameter.

    Parameters
    ----------
    vertices : (V, 3) float
        Mesh vertices, any unit.
    faces : (F, 3) int
        Triangles, indices into ``vertices``.

    Returns
    -------
    (3,) float
        The centre, unit of ``vertices``.
    """
    vertices = _checks.points(vertices, "vertices")
    tri = vertices[np.asarray(faces, dtype=np.int64)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.sqrt(np.einsum("ij,ij->i", cross, cross))  # as metrics._norm: the same bits as before the move
    if not area.sum() > 0:
        raise ValueError("faces must span a surface of positive area")
    return area @ tri.mean(axis=1) / area.sum()
