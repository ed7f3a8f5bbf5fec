"""Find the rigid symmetries of a mesh (n-fold rotations, flips, continuous axes) and check declared ones."""

import math

import numpy as np
import trimesh
from scipy.optimize import minimize_scalar
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import cdist

# Largest deviation of a symmetry, as a fraction of the diameter. Measured (docs/symmetry.md):
# true symmetries of the built-in parts deviate <= 1e-4 D (the distance query's noise), the
# faceting of a 24-gon cylinder turned by any angle 3e-3 D; single false rotations of the
# neighbour order (25-fold on a 24-tooth gear) 1.8e-3..5e-3 D, which the group checks reject
# (their powers reach 1e-2 D and more); every other false candidate measured >= 2e-2 D.
DEFAULT_TOL = 0.005
# Rotation orders tried about each candidate axis.
DEFAULT_MAX_ORDER = 120
# Angles [rad] that test a continuous axis: far from any p/q * 2 pi with small q, so a
# discrete group of order < ~50 fails at least one of them by a visible margin.
CONTINUOUS_ANGLES = (0.7, math.sqrt(2.0), 2.399963229728653, math.e, 5.1)
# Relative gap of surface moments below which two principal axes are treated as equal (the
# plane they span is then searched for flip axes, as its principal axes are arbitrary).
_DEGENERATE = 0.05
# Points of the first, cheap stage of a test: most false candidates fail on these.
_FIRST = 64
# Vertices kept (a seeded random subset beyond this) in the final check of a candidate.
_MAX_VERTICES = 10000
# Longest triangle edge (fraction of the diameter) given to open3d's distance query.
_MAX_EDGE = 0.2


# --- geometry helpers ----------------------------------------------------------------------

def _rotation(axis, angle):
    """(3, 3) float rotation by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _rigid(R, centre):
    """(4, 4) float motion rotating by ``R`` about the point ``centre``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ centre
    return T


def _unit(v):
    return np.asarray(v, dtype=float) / np.linalg.norm(v)


def _perpendicular_basis(axis, prefer=None):
    """Two unit vectors completing ``axis`` to a right-handed frame; the first along ``prefer`` projected."""
    candidates = [] if prefer is None else [prefer]
    candidates += list(np.eye(3)[np.argsort(np.abs(axis))])  # most perpendicular coordinate axis first
    for c in candidates:
        u = c - (c @ axis) * axis
        if np.linalg.norm(u) > 0.1:
            u = _unit(u)
            return u, np.cross(axis, u)
    raise AssertionError("unreachable: some coordinate axis is off the axis")


def _mesh_arrays(mesh):
    """(v, 3) float vertices and (f, 3) int faces of a Trimesh or of a ``(vertices, faces)`` pair."""
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = mesh.vertices, mesh.faces
    else:
        v, f = mesh
    v = np.asarray(v, dtype=float)
    f = np.asarray(f, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError("mesh must have (v, 3) vertices and (f, 3) faces, at least one face")
    return v, f


def _diameter(v):
    """Largest distance between two vertices (the farthest pair lies on the convex hull)."""
    try:
        v = v[ConvexHull(v).vertices]
    except QhullError:  # flat: every vertex may be extreme, keep a bounded subset
        v = v[:: max(1, len(v) // 4000)]
    return float(max(cdist(v[i:i + 2000], v).max() for i in range(0, len(v), 2000)))


def _surface_moments(v, f):
    """Area-weighted centroid (3,) and second-moment matrix (3, 3) of the surface.

    Surface moments, not volume ones: they exist for open shells and multi-body meshes, and any
    isometry of the surface keeps them, so its centre lies on every symmetry axis and its
    rotation axes are eigenvectors of the second moment.
    """
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = area.sum()
    if total <= 0:
        raise ValueError("mesh has no triangle with area")
    centre = (area[:, None] * tri.mean(axis=1)).sum(axis=0) / total
    x = tri - centre
    s = x.sum(axis=1)
    # Exact integral of x x^T over a triangle: A/12 (sum_i v_i v_i^T + s s^T), s = sum_i v_i.
    M = (np.einsum("f,fij,fik->jk", area, x, x) + np.einsum("f,fj,fk->jk", area, s, s)) / (12.0 * total)
    return centre, M


# --- the surface under test ----------------------------------------------------------------

class _Surface:
    """A mesh centred and scaled to unit diameter, with its distance field and test points.

    Everything inside works in these normalised coordinates, so tolerances are fractions of the
    diameter and open3d's float32 query works at unit scale whatever the mesh units.
    """

    def __init__(self, mesh, n_points=2048, seed=0):
        import open3d as o3d  # here, not at the top: its import takes ~2 s and the module is imported eagerly

        self._tensor = o3d.core.Tensor
        v, f = _mesh_arrays(mesh)
        used = np.unique(f)
        self.diameter = _diameter(v[used])
        if not self.diameter > 0:
            raise ValueError("mesh is a single point")
        self.centre_mesh, M = _surface_moments(v, f)
        self.vertices = (v - self.centre_mesh) / self.diameter
        self.faces = f
        self.moments = M / self.diameter ** 2
        # open3d's closest-point query sometimes settles on a triangle near the true one, off by
        # ~5e-4 of the longest edge (0.1 % of D on the pipe's 150 mm facets); splitting edges
        # over _MAX_EDGE bounds that below 1e-4 D. Its distance is always the exact distance to
        # some triangle of the same surface, so an upper bound: an error can only reject a
        # symmetry, never accept one.
        sv, sf = self.vertices, f
        if len(f) and np.linalg.norm(self.vertices[f] - self.vertices[np.roll(f, 1, axis=1)], axis=2).max() > _MAX_EDGE:
            sv, sf = trimesh.remesh.subdivide_to_size(self.vertices, f, max_edge=_MAX_EDGE, max_iter=12)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(sv.astype(np.float32)), o3d.core.Tensor(sf.astype(np.uint32)))
        rng = np.random.default_rng(seed)
        tri = self.vertices[f]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        self.face_area = area

        def sample(n):
            idx = rng.choice(len(f), size=n, p=area / area.sum())
            r = rng.random((n, 2))
            flip = r.sum(axis=1) > 1
            r[flip] = 1 - r[flip]
            a, b, c = tri[idx, 0], tri[idx, 1], tri[idx, 2]
            return a + r[:, :1] * (b - a) + r[:, 1:] * (c - a)

        # Screening points: cheap tests and the refinement objective; random order, so any
        # prefix of them is an area-uniform sample too.
        self.screen = sample(max(n_points // 4, _FIRST))
        # Final check: more samples plus the vertices, which catch small features (holes, keyways,
        # chamfers) where CAD tessellation puts many vertices on little area.
        verts = self.used_vertices = self.vertices[used]
        if len(verts) > _MAX_VERTICES:
            verts = verts[rng.choice(len(verts), size=_MAX_VERTICES, replace=False)]
        self.check = np.concatenate([sample(n_points), verts])

    def to_normalised(self, T):
        """(4, 4) float motion of mesh coordinates as (R, t) in normalised coordinates."""
        T = np.asarray(T, dtype=float).reshape(4, 4)
        R = T[:3, :3]
        t = (R @ self.centre_mesh + T[:3, 3] - self.centre_mesh) / self.diameter
        return R, t

    def _distance(self, pts):
        return self.scene.compute_distance(self._tensor(pts.astype(np.float32))).numpy()

    def deviation(self, R, t, pts):
        """Largest distance of ``pts`` mapped by (R, t) and by its inverse to the surface (normalised)."""
        fwd = pts @ R.T + t
        back = (pts - t) @ R  # R^T (p - t)
        return float(self._distance(np.concatenate([fwd, back])).max())

    def mean_deviation(self, R, t, pts):
        fwd = pts @ R.T + t
        back = (pts - t) @ R
        return float(self._distance(np.concatenate([fwd, back])).mean())

    def passes(self, R, t, tol, final=True):
        """Whether (R, t) maps the surface onto itself within ``tol``; cheapest points first."""
        for pts in (self.screen[:_FIRST], self.screen[_FIRST:], self.check if final else None):
            if pts is not None and len(pts) and self.deviation(R, t, pts) > tol:
                return False
        return True


# --- detection -----------------------------------------------------------------------------

def _snap_direction(u, candidates, test, limit, slack=2e-4, max_angle=3e-5):
    """``u`` replaced by the nearest of ``candidates`` (sign kept) when within ``max_angle`` rad and
    ``test(direction)`` (a deviation) is within ``limit`` and no worse than ``test(u) + slack``.

    CAD axes come out exact. The slack is the noise of the distance query (about 1e-4 of the
    diameter, see _Surface), far above what a 3e-5 rad turn can change.
    """
    best = None
    for c in candidates:
        c = _unit(c) * (1.0 if c @ u >= 0 else -1.0)
        angle = math.asin(min(1.0, float(np.linalg.norm(np.cross(c, u)))))
        if angle < max_angle and (best is None or angle < best[0]):
            best = (angle, c)
    if best is None or np.allclose(best[1], u, rtol=0, atol=1e-15):
        return u
    dev = test(best[1])
    return best[1] if dev <= limit and dev <= test(u) + slack else u


def _rotation_order(surf, axis, tol, max_order, round_plane=True):
    """``"continuous"``, or the largest n (1 when none) whose rotations by 2 pi k / n about ``axis``
    through the centre all pass.

    Without ``round_plane`` (the two other moments differ) only n = 2 is possible: an n >= 3 fold
    rotation would make them equal.
    """
    zero = np.zeros(3)
    if not round_plane:
        return 2 if surf.passes(_rotation(axis, math.pi), zero, tol) else 1
    if all(surf.passes(_rotation(axis, a), zero, tol) for a in CONTINUOUS_ANGLES):
        return "continuous"
    passed = {k for k in range(2, max_order + 1)
              if surf.passes(_rotation(axis, 2 * math.pi / k), zero, tol, final=False)}
    # Past n_max, a turn by 2 pi / n moves no point by more than 2 tol: too little to tell apart.
    pts = surf.check
    r_max = float(np.linalg.norm(pts - np.outer(pts @ axis, axis), axis=1).max())
    n_max = min(8 * max_order, int(math.pi * r_max / tol))

    def whole(n):
        """Whether C_n passes: its generator in full, its powers on the screening points (a
        small error of the generator adds up in them)."""
        return (surf.passes(_rotation(axis, 2 * math.pi / n), zero, tol)
                and all(surf.passes(_rotation(axis, 2 * math.pi * j / n), zero, tol, final=False)
                        for j in range(2, n // 2 + 1)))

    def divisors_pass(n):
        """A true C_n passes exactly the divisors of n: a near miss (25-fold on a 24-tooth gear)
        fails one of them (5-fold), cheaply, on the screening points."""
        return all(d in passed for d in range(2, min(n - 1, max_order) + 1) if n % d == 0)

    # The lcm recovers orders above max_order.
    candidates = sorted(passed, reverse=True)
    lcm = math.lcm(*passed) if passed else 1
    if lcm not in passed and lcm <= n_max:
        candidates.insert(0, lcm)
    order = next((n for n in candidates if divisors_pass(n) and whole(n)), 1)
    # Multiples above max_order (a 130-tooth gear passes 65, and near misses hide the lcm).
    m = 2
    while order > 1 and m * order <= n_max:
        if m * order > max_order and divisors_pass(m * order) and whole(m * order):
            order, m = m * order, 2
        else:
            m += 1
    return order


def _find_flip(surf, axis, order, prefer, tol):
    """A unit axis u perpendicular to ``axis`` whose 180 degree rotation passes, or None.

    One flip is enough: with the rotations about ``axis`` it generates all others, which repeat
    every pi / order in angle. A flip about an axis off by d equals a rotation by 2 d about
    ``axis`` after the true flip, so a grid of step h finds it within a deviation of h * r_max.
    """
    zero = np.zeros(3)
    e1, e2 = _perpendicular_basis(axis, prefer)
    if order == "continuous":  # every perpendicular direction is equivalent
        return e1 if surf.passes(_rotation(e1, math.pi), zero, tol) else None
    pts = surf.screen
    r_max = float(np.linalg.norm(pts - np.outer(pts @ axis, axis), axis=1).max())
    h = 2.0 * tol / max(r_max, 1e-9)
    span = math.pi / order
    n_grid = max(1, math.ceil(span / h))
    h = span / n_grid
    loose = tol + h * r_max

    def direction(phi):
        return math.cos(phi) * e1 + math.sin(phi) * e2

    def dev(phi, sub=pts):
        return surf.deviation(_rotation(direction(phi), math.pi), zero, sub)

    first = pts[:_FIRST]
    grid = h * np.arange(n_grid)
    devs = np.full(n_grid, np.inf)
    for i, phi in enumerate(grid):
        if dev(phi, first) <= loose:
            devs[i] = dev(phi)
    # Refine the best local minima first; the first that passes the full check wins.
    order_idx = [i for i in np.argsort(devs) if np.isfinite(devs[i]) and devs[i] <= loose
                 and devs[i] <= devs[(i - 1) % n_grid] and devs[i] <= devs[(i + 1) % n_grid]]
    for i in order_idx[:4]:
        phi = grid[i]
        if devs[i] > 1e-6:  # not already exact (e.g. a principal axis): minimise the mean distance
            res = minimize_scalar(lambda p: surf.mean_deviation(_rotation(direction(p), math.pi), zero, pts),
                                  bounds=(phi - h, phi + h), method="bounded", options={"xatol": 1e-10})
            phi = float(res.x)
        u = direction(phi)
        if surf.passes(_rotation(u, math.pi), zero, tol):
            return u
    return None


def _closure(generators, costs=None, limit=240):
    """The finite group of (k, k) matrices (rotations or rigid motions) generated by ``generators``, identity first.

    Returns (group, bounds), or None past ``limit`` elements. ``bounds[i]`` is the sum of
    ``costs`` along the shortest word found for element i: the Hausdorff distance is
    subadditive under composition of isometries (d(ST M, M) <= d(T M, M) + d(S M, M)), so
    with each generator's deviation as cost it bounds the element's deviation.
    """
    costs = [0.0] * len(generators) if costs is None else list(costs)
    group, bounds = [np.eye(len(generators[0]))], [0.0]
    frontier = [0]
    while frontier:
        new = []
        for i in frontier:
            for S, cost in zip(generators, costs):
                h = S @ group[i]
                # Elements of a finite group of the orders handled here (n up to ~1000) differ
                # by far more than 1e-3; a looser match absorbs the rounding of generators
                # found by minimisation.
                if np.abs(np.asarray(group) - h).max(axis=(1, 2)).min() >= 1e-3:
                    group.append(h)
                    bounds.append(bounds[i] + cost)
                    new.append(len(group) - 1)
                    if len(group) > limit:
                        return None
        frontier = new
    return group, bounds


def _axis_angle(R):
    """Unit axis (3,) and angle [0, pi] of a (3, 3) rotation."""
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    # atan2, not acos of the trace: acos loses half the digits near 0 and pi.
    angle = math.atan2(np.linalg.norm(skew) / 2.0, (np.trace(R) - 1.0) / 2.0)
    if angle < 1e-9:
        return np.array([0.0, 0.0, 1.0]), 0.0
    if angle > math.pi - 1e-6:
        w, V = np.linalg.eigh((R + R.T) / 2.0)
        return V[:, np.argmax(w)], angle
    return skew / np.linalg.norm(skew), angle


def _clean(x, eps=1e-12):
    """``x`` with entries within ``eps`` of 0 or +-1 snapped (floating noise of rotation products)."""
    x = np.array(x, dtype=float)
    for target in (0.0, 1.0, -1.0):
        x[np.abs(x - target) < eps] = target
    return x + 0.0  # no negative zeros


def _zero(x, eps):
    """``x`` with entries below ``eps`` in magnitude set to 0 (noise of translations)."""
    x = np.array(x, dtype=float)
    x[np.abs(x) < eps] = 0.0
    return x + 0.0  # no negative zeros


def _candidate_axes(surf):
    """Candidate symmetry axes through the surface centroid.

    Returns
    -------
    axes : list of (3,) float
        The principal axes of the surface moments (first three), and for three (nearly) equal
        moments (cube-like) also the dominant face-normal directions and the directions to the
        farthest vertices.
    plane_degenerate : list of 3 bool
        Per principal axis: whether the other two moments are (nearly) equal.
    spherical : bool
        All three are.
    """
    w, V = np.linalg.eigh(surf.moments)
    axes = [V[:, i] for i in range(3)]
    gap = lambda i, j: abs(w[i] - w[j]) / max(w[i], w[j], 1e-300)  # relative to the pair: thin rods too
    # The plane perpendicular to axis i has arbitrary principal axes when the other two are equal.
    plane_degenerate = [gap(*[j for j in range(3) if j != i]) < _DEGENERATE for i in range(3)]
    spherical = all(plane_degenerate)
    extra = []
    if spherical:
        tri = surf.vertices[surf.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        ok = norm > 0
        n = n[ok] / norm[ok, None]
        n *= np.where((n @ [0.577, 0.5774, 0.5778]) < 0, -1.0, 1.0)[:, None]  # one sign per axis
        _, inverse = np.unique(np.round(n, 2), axis=0, return_inverse=True)
        inverse = inverse.ravel()
        weight = np.bincount(inverse, weights=surf.face_area[ok])
        for k in np.argsort(weight)[::-1][:8]:
            # The bin's area-weighted mean normal, exact for a planar face (the bin is only a key).
            members = inverse == k
            extra.append(_unit((surf.face_area[ok][members, None] * n[members]).sum(axis=0)))
        verts = surf.used_vertices
        r = np.linalg.norm(verts, axis=1)
        for i in np.argsort(r)[::-1][:8]:
            if r[i] > 1e-6:
                extra.append(verts[i] / r[i])
    unique = []
    for a in axes + extra:
        if not any(abs(a @ b) > 1 - 1e-8 for b in unique):
            unique.append(a)
    return unique, plane_degenerate, spherical


def detect_symmetries(mesh, tol=DEFAULT_TOL, max_order=DEFAULT_MAX_ORDER, n_points=2048, seed=0):
    """Rigid symmetries of a mesh's surface, in the sidecar's ``symmetries`` form.

    Candidate axes through the surface centroid are the principal axes of the area-weighted
    surface moments (plus face-normal and vertex directions when all three moments are equal);
    each is tested as a continuous axis and for n-fold rotations, flips (180 degrees) are
    searched in every plane of equal moments, and the group they generate is checked element by
    element. A candidate is kept only when the mesh it maps to lies on the original within
    ``tol`` times the diameter, both ways, at every test point (see :func:`symmetry_deviation`).
    docs/symmetry.md has the method, the measurements behind the tolerance and the limits.

    Parameters
    ----------
    mesh : trimesh.Trimesh or tuple of ((v, 3) float, (f, 3) int)
        The part, any units, open or multi-body shells allowed.
    tol : float
        Largest accepted deviation, a fraction of the diameter (largest vertex distance).
    max_order : int
        Largest rotation order tried directly about an axis (higher ones are found as the lcm
        of passing orders or as multiples of a found one; near-continuous ones as continuous).
    n_points : int
        Surface samples of the final check (plus up to 10000 vertices); a quarter as many screen.
    seed : int
        Seed of the sampling; the result is deterministic for a given seed.

    Returns
    -------
    dict
        ``{"discrete": [16 floats row-major, ...], "continuous": [{"axis": [3], "offset": [3]}]}``
        in mesh units, as :func:`binsim.objects.parse_symmetries` returns. Discrete lists every
        non-identity element of the finite group; with a continuous axis it holds only a flip
        (the continuous rotations times the flip make the whole group, bop_toolkit's
        expansion). Nothing is listed that did not pass.
    """
    surf = _Surface(mesh, n_points=n_points, seed=seed)
    zero = np.zeros(3)
    axes, plane_degenerate, spherical = _candidate_axes(surf)
    coord = list(np.eye(3))

    orders = []
    for i, a in enumerate(axes):
        order = _rotation_order(surf, a, tol, max_order, round_plane=i >= 3 or plane_degenerate[i])
        if order != 1:
            # Exact coordinate axes for CAD parts: keep the snap only if it deviates no more.
            probe = CONTINUOUS_ANGLES[0] if order == "continuous" else 2 * math.pi / order
            a = _snap_direction(a, coord, lambda d: surf.deviation(_rotation(d, probe), zero, surf.check), tol)
        axes[i] = a
        orders.append(order)

    continuous = [a for a, o in zip(axes, orders) if o == "continuous"]
    if continuous:
        # O(2) about the axis: one flip makes the rest. (Two continuous axes means a sphere,
        # whose SO(3) the sidecar cannot express; its subgroup O(2) is reported.)
        a = continuous[0]
        flip = _find_flip(surf, a, "continuous", None, tol)
        discrete = [] if flip is None else [_rotation(flip, math.pi)]
        return _as_sidecar(surf, discrete, [a])

    generators = [_rotation(a, 2 * math.pi / o) for a, o in zip(axes, orders) if o != 1]
    # A flip axis is a 2-fold axis, so an eigenvector: perpendicular to a principal axis whose
    # other two moments differ, the only candidates are those two, already tested above.
    if spherical:
        flip_planes = [(a, o) for a, o in zip(axes, orders) if o != 1]
    else:
        flip_planes = [(a, o) for a, o, deg in zip(axes, orders, plane_degenerate) if deg]
    for a, o in flip_planes:
        u = _find_flip(surf, a, o, _other_principal(axes, a), tol)
        if u is not None:
            perp = [c - (c @ a) * a for c in coord]
            u = _snap_direction(u, [c for c in perp if np.linalg.norm(c) > 0.1],
                                lambda d: surf.deviation(_rotation(d, math.pi), zero, surf.check), tol)
            generators.append(_rotation(u, math.pi))
    # Finite rotation groups are C_n, D_n, and those of the tetrahedron (12), cube (24) and
    # icosahedron (60): none larger than 2 n for the largest order n found.
    largest = max([o for o in orders if o != 1], default=1)
    group = _verified_group(surf, generators, tol, limit=max(120, 2 * largest))
    primary = max(zip(axes, orders), key=lambda ao: 0 if ao[1] == 1 else ao[1])[0]
    primary = primary if primary[np.argmax(np.abs(primary))] > 0 else -primary  # +z rather than -z
    return _as_sidecar(surf, _ordered(group[1:], primary), [])


def _other_principal(axes, a):
    """A principal axis other than ``a`` (start of the flip search grid), or None."""
    for b in axes[:3]:
        if abs(b @ a) < 0.5:
            return b
    return None


def _verified_group(surf, generators, tol, limit):
    """Closure of ``generators`` with every element checked; a generator whose closure fails is dropped.

    An element whose subadditive bound (:func:`_closure`) is within ``tol`` needs only the
    screening points, a safety net; any other gets the full check too.
    """
    zero = np.zeros(3)
    gens = list(generators)
    while gens:
        devs = [surf.deviation(g, zero, surf.check) for g in gens]
        closed = _closure(gens, devs, limit)
        if closed is not None:
            group, bounds = closed
            if all(surf.passes(g, zero, tol, final=b > tol) for g, b in zip(group[1:], bounds[1:])):
                return group
        # Inconsistent generators (each within tol, their products not): drop the worst one.
        gens.pop(int(np.argmax(devs)))
    return [np.eye(3)]


def _ordered(rotations, primary):
    """Rotations about ``primary`` by increasing angle first, then the others by axis direction."""
    def key(R):
        axis, angle = _axis_angle(R)
        if abs(axis @ primary) > 1 - 1e-6:
            signed = angle if axis @ primary > 0 else 2 * math.pi - angle
            return (0, round(signed, 9), 0.0)
        e1, e2 = _perpendicular_basis(primary)
        # Rounded: angles equal up to floating noise (all flips are pi) sort by their axes.
        return (1, round(angle, 9), round(math.atan2(axis @ e2, axis @ e1) % math.pi, 9) % round(math.pi, 9))
    return sorted(rotations, key=key)


def _as_sidecar(surf, rotations, continuous_axes):
    """Rotations about the surface centre (normalised frame) as the sidecar dict in mesh units."""
    D = surf.diameter
    centre = _zero(surf.centre_mesh, 1e-9 * D)
    discrete = []
    for R in rotations:
        R = _clean(R)
        T = _rigid(R, centre)
        T[:3, 3] = _zero(T[:3, 3], 1e-9 * D)
        discrete.append(T.ravel().tolist())
    continuous = []
    for a in continuous_axes:
        a = _unit(a)
        if a[np.argmax(np.abs(a))] < 0:
            a = -a  # the same axis; positive dominant component reads better
        a = _clean(a)
        point = centre - (centre @ a) * a  # the axis point nearest the origin
        continuous.append({"axis": a.tolist(), "offset": _zero(point, 1e-9 * D).tolist()})
    return {"discrete": discrete, "continuous": continuous}


# --- measuring and verifying ---------------------------------------------------------------

def symmetry_deviation(mesh, T, n_points=2048, seed=0):
    """How far a rigid motion maps a mesh off itself.

    Parameters
    ----------
    mesh : trimesh.Trimesh or tuple of ((v, 3) float, (f, 3) int)
    T : (4, 4) float or (16,) float
        Rigid motion in mesh units (row-major when flat).
    n_points, seed : int
        Surface samples (plus up to 10000 vertices) and their seed.

    Returns
    -------
    float
        Largest distance, mesh units, from a test point mapped by ``T`` (and by its inverse) to
        the surface: a symmetric Hausdorff distance between the mesh and its image, measured on
        seeded surface samples and the vertices with exact point-to-triangle distances.
    """
    surf = _Surface(mesh, n_points=n_points, seed=seed)
    return surf.deviation(*surf.to_normalised(T), surf.check) * surf.diameter


def verify_symmetries(mesh, symmetries, tol=DEFAULT_TOL, n_points=2048, seed=0):
    """Measure each declared symmetry on the mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh or tuple of ((v, 3) float, (f, 3) int)
        The part, in the units of ``symmetries``.
    symmetries : dict or None
        The sidecar form (``discrete``: 16-number row-major rigid motions; ``continuous``:
        ``{"axis": [3], "offset": [3]}``), as :func:`binsim.objects.parse_symmetries` returns.
    tol : float
        Largest accepted deviation, a fraction of the diameter.
    n_points, seed : int
        As in :func:`symmetry_deviation`.

    Returns
    -------
    list of (str, float, bool)
        ``(label, deviation, ok)`` per entry, in order: labels ``"symmetries.discrete[i]"``
        and ``"symmetries.continuous[i]"``; deviation in mesh units, as
        :func:`symmetry_deviation` measures it (a continuous axis: the largest over rotations
        by :data:`CONTINUOUS_ANGLES`); ok when it is at most ``tol`` times the diameter.
        A discrete entry that is a product of earlier entries already checked is proven by
        the sum of their deviations (the Hausdorff distance is subadditive) and measured on
        the screening points only, so a group of any size costs a few full checks.

    Examples
    --------
    Refusing a sidecar in one line (the lead's wiring)::

        for label, dev, ok in verify_symmetries(mesh, sym):
            if not ok:
                raise UsageError(f"{where}: {label} maps the mesh {dev:.3g} {units} off itself "
                                 f"(more than {DEFAULT_TOL:.1%} of its diameter)")
    """
    symmetries = symmetries or {}
    surf = _Surface(mesh, n_points=n_points, seed=seed)
    limit = tol * surf.diameter
    out = []
    # Entries checked in full, as normalised (4, 4) motions, with their deviations: a group's
    # other entries are their products, proven by the subadditive bound (see _closure) at the
    # cost of the screening points only: 2 full checks instead of 79 for large_gear.
    checked, devs, closed = [], [], None
    discrete = symmetries.get("discrete") or []
    for i, m in enumerate(discrete):
        label = f"symmetries.discrete[{i}]"
        R, t = surf.to_normalised(m)
        screen = surf.deviation(R, t, surf.screen)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        bound = _composed_bound(T, closed) if screen <= tol else None
        if bound is not None and bound <= tol:
            # Proven within tol; the figure is the deviation on the screening points.
            out.append((label, screen * surf.diameter, True))
            continue
        dev = surf.deviation(R, t, surf.check)
        out.append((label, dev * surf.diameter, dev <= tol))
        if dev <= tol:
            checked.append(T)
            devs.append(dev)
            closed = _closure(checked, devs, limit=max(240, len(discrete) + 1))
    for i, c in enumerate(symmetries.get("continuous") or []):
        axis = _unit(c["axis"])
        offset = np.asarray(c.get("offset", [0.0, 0.0, 0.0]), dtype=float)
        dev = max(surf.deviation(*surf.to_normalised(_rigid(_rotation(axis, a), offset)), surf.check)
                  for a in CONTINUOUS_ANGLES) * surf.diameter
        out.append((f"symmetries.continuous[{i}]", dev, dev <= limit))
    return out


def _composed_bound(T, closed):
    """Deviation bound of the normalised (4, 4) motion ``T`` as a product of checked ones, or None.

    ``closed`` is a :func:`_closure` result (or None). T may differ from the nearest product
    E a little: |T p - E p| <= ||R_T - R_E||_F |p| + |t_T - t_E|, and |p| <= 1 (unit diameter,
    centred on the surface centroid), so that difference is added.
    """
    if closed is None:
        return None
    group, bounds = closed
    diff = np.asarray(group) - T
    miss = np.linalg.norm(diff[:, :3, :3], axis=(1, 2)) + np.linalg.norm(diff[:, :3, 3], axis=1)
    k = int(np.argmin(miss))
    return bounds[k] + miss[k] if miss[k] < 1e-3 else None


def describe(symmetries, digits=3):
    """One line naming a ``symmetries`` dict's group, for notices.

    Parameters
    ----------
    symmetries : dict
        The sidecar form.
    digits : int
        Decimals of the axis printed.

    Returns
    -------
    str
        E.g. ``"none"``, ``"continuous about [0, 0, 1] with a flip"``, ``"36 rotations:
        18-fold about [0, 0, 1] and 18 flips"``.
    """
    def vec(v):
        return "[" + ", ".join(_number(round(float(x), digits) + 0.0, 12) for x in v) + "]"

    discrete = [np.asarray(m, dtype=float).reshape(4, 4)[:3, :3] for m in symmetries.get("discrete") or []]
    continuous = symmetries.get("continuous") or []
    if continuous:
        axes = " and ".join(vec(_unit(c["axis"])) for c in continuous)
        flips = {0: "", 1: " with a flip"}.get(len(discrete), f" with {len(discrete)} discrete")
        return f"continuous about {axes}{flips}"
    if not discrete:
        return "none"
    # The largest cyclic subgroup: elements sharing one axis (either sense), plus the identity.
    turns = [_axis_angle(R) for R in discrete]
    best_axis, best_n = None, 1
    for axis, _ in turns:
        n = 1 + sum(abs(axis @ b) > 1 - 1e-6 for b, _ in turns)
        if n > best_n:
            best_axis, best_n = axis if axis[np.argmax(np.abs(axis))] > 0 else -axis, n
    flips = sum(angle > math.pi - 1e-6 and abs(axis @ best_axis) < 1e-6 for axis, angle in turns)
    text = f"{len(discrete) + 1} rotations: {best_n}-fold about {vec(best_axis)}"
    return text + (f" and {flips} flip{'s' if flips > 1 else ''}" if flips else "")


# --- sidecar text --------------------------------------------------------------------------

def _number(x, digits):
    """``x`` in at most ``digits`` significant digits, integers without a decimal point."""
    x = float(f"{x:.{digits}g}")
    if x == 0:
        return "0"
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def to_yaml(symmetries, digits=12, indent=0):
    """The ``symmetries:`` block of a sidecar, as text.

    Parameters
    ----------
    symmetries : dict
        The sidecar form, as :func:`detect_symmetries` returns.
    digits : int
        Significant digits (the shipped sidecars use 12); entries within 1e-9 of 0 or +-1 in
        the rotation part and translations below 1e-9 of the largest one are snapped.
    indent : int
        Spaces before ``symmetries:``.

    Returns
    -------
    str
        YAML, ending in a newline, in the layout of ``cad/*.yaml``.
    """
    pad = " " * indent
    lines = [f"{pad}symmetries:"]
    discrete = [np.asarray(m, dtype=float).reshape(4, 4) for m in symmetries.get("discrete") or []]
    continuous = symmetries.get("continuous") or []
    scale = max([1.0] + [np.abs(T[:3, 3]).max() for T in discrete]
                + [np.abs(c.get("offset", [0, 0, 0])).max() for c in continuous])

    def row(values):
        return "[" + ", ".join(_number(x, digits) for x in values) + "]"

    if discrete:
        lines.append(f"{pad}  discrete:")
        for T in discrete:
            T = T.copy()
            T[:3, :3] = _clean(T[:3, :3], 1e-9)
            T[:3, 3] = _zero(T[:3, 3], 1e-9 * scale)
            lines.append(f"{pad}  - {row(T.ravel())}")
    else:
        lines.append(f"{pad}  discrete: []")
    if continuous:
        lines.append(f"{pad}  continuous:")
        for c in continuous:
            lines.append(f"{pad}  - axis: {row(_clean(_unit(c['axis']), 1e-9))}")
            lines.append(f"{pad}    offset: {row(_zero(c.get('offset', [0, 0, 0]), 1e-9 * scale))}")
    else:
        lines.append(f"{pad}  continuous: []")
    return "\n".join(lines) + "\n"
