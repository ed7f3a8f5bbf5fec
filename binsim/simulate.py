"""Drop parts into a bin or onto a table with pybullet; change the scene and let it settle again.

:func:`drop` makes one settled scene. :class:`Pile` keeps the physics world of a drop alive, so
parts can be removed (a robot's pick) or mounted onto others (an assembly step) and the scene
settles again from where it is. Poses are returned in the mesh frame, metres.
"""

import contextlib
import ctypes
import os
import signal
import sys
import tempfile
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection
from scipy.spatial.transform import Rotation

# Velocities are checked this often (steps); cheaper than every step, fine enough to see rest.
CHECK_EVERY = 6
# After escaped parts are removed the pile gets this long (s) to settle again; also the default
# of ``physics.resettle_time``, the time a pile gets to settle after a change.
RESETTLE_TIME = 1.0
# Thickness (m) of the box bin's floor in the physics only (the camera never sees below z=0): a
# falling pipe can tunnel around a 20 mm slab and rest with it inside its 52 mm bore; a thick
# slab can only push a part back up.
FLOOR_DEPTH = 0.25
# A part whose centre of mass is this far (m) below the bottom of the bin fell past it: it is
# removed at once instead of falling, never at rest, until max_time.
FALLEN = 0.05
# Values of the layout section's keys when a caller leaves them out: ``min_gap`` (m) between
# footprints on a table, ``drop_height`` (m) of a part's lowest point above the table at spawn,
# ``area`` ([x, y] m, centred on the origin) where footprints may lie, None: the whole table.
LAYOUT_DEFAULTS = {"type": "bin", "min_gap": 0.02, "drop_height": 0.005, "area": None}
LAYOUTS = ("bin", "table")
# Stable poses of this many meshes are kept per process (trimesh takes 0.1-0.25 s a part).
STABLE_CACHE_SIZE = 64
# Bullet pads each convex hull of a part by a margin of 0.001 physics units (pybullet's fixed
# default; changeDynamics cannot change it for the hulls of a compound shape): in metres, resting
# parts floated 1 mm above the floor and 2 mm from each other. With ``physics.exact_contact``
# (the default) each hull is shrunk by the margin (see shrink_hull), so the padded hull is the
# hull again with its edges and corners rounded by the margin; and the physics runs in units of
# 1/WORLD_SCALE m, so the margin, and with it the rounding, is 0.1 mm (a 1 mm margin let gear
# teeth sink 1 mm). Everything scales with lengths (gravity, inertia, rolling friction,
# velocities), so the motion is the same in metres. Without the margin's padding, a step of
# 1/240 s let dense piles sink up to 3 mm into each other; ``physics.substeps`` 4 keeps them
# within 0.2 mm (docs/physics.md).
WORLD_SCALE = 10.0
# Shrunk hulls of this many collision files are kept per process.
HULL_CACHE_SIZE = 64


@dataclass
class DropResult:
    """Outcome of one drop.

    Attributes
    ----------
    T_world_object : (K, 4, 4) float
        Settled poses of the parts that stayed in the bin or on the table, mesh frame, metres.
    instance_model : (K,) int
        Index into the ``models`` list given to :func:`drop` for each kept part.
    n_dropped : int
        Parts removed because they ended outside the bin or off the table, or (table) found
        no free footprint.
    settle_steps : int
        Physics steps taken.
    settled : bool
        False when ``max_time`` ran out before the pile came to rest.
    """

    T_world_object: np.ndarray
    instance_model: np.ndarray
    n_dropped: int
    settle_steps: int
    settled: bool


@dataclass
class Change:
    """Outcome of one change of a :class:`Pile` (``remove`` or ``mount``).

    Attributes
    ----------
    removed : tuple of int
        Part ids the change took out: the picked part and every part mounted on it
        (``remove``); empty for ``mount``.
    escaped : tuple of int
        Part ids removed while the scene settled again because they fell past the bin or
        table or left its region (as :func:`drop` removes them).
    settle_steps : int
        Physics steps taken.
    settled : bool
        False when the settle time ran out before the scene came to rest.
    """

    removed: tuple
    escaped: tuple
    settle_steps: int
    settled: bool


def box_bin(inner, wall):
    """The default bin as a triangle mesh: floor top at z=0, centred on the origin.

    Parameters
    ----------
    inner : (3,) float
        Inner length, width and height, metres.
    wall : float
        Wall and floor thickness, metres.

    Returns
    -------
    trimesh.Trimesh
    """
    return trimesh.util.concatenate([
        trimesh.creation.box(extents=size, transform=trimesh.transformations.translation_matrix(centre))
        for size, centre in _bin_boxes(inner, wall)
    ])


def _bin_boxes(inner, wall):
    """(extents, centre) of the floor and four walls."""
    lx, ly, lz = inner
    ox, oy = lx + 2 * wall, ly + 2 * wall
    return [
        ((ox, oy, wall), (0.0, 0.0, -wall / 2)),
        ((wall, oy, lz), (-(lx + wall) / 2, 0.0, lz / 2)),
        ((wall, oy, lz), ((lx + wall) / 2, 0.0, lz / 2)),
        ((lx, wall, lz), (0.0, -(ly + wall) / 2, lz / 2)),
        ((lx, wall, lz), (0.0, (ly + wall) / 2, lz / 2)),
    ]


def wall_depth(points, inner, wall):
    """How deep points lie inside the walls of the box bin (:func:`box_bin`), not its floor.

    A part lying over the rim may reach below the rim outside the bin without touching a wall;
    this measures what lies in one.

    Parameters
    ----------
    points : (n, 3) float
        World points, metres.
    inner : (3,) float
        Inner length, width and height, metres.
    wall : float
        Wall thickness, metres.

    Returns
    -------
    (n,) float
        Distance (m) of each point from the nearest face of the wall it lies in; 0 outside the walls.
    """
    depth = np.zeros(len(points))
    for size, centre in _bin_boxes(inner, wall)[1:]:
        inside = (np.divide(size, 2) - np.abs(np.asarray(points) - centre)).min(axis=1)
        depth = np.maximum(depth, inside)
    return depth


def bin_bounds(bin_cfg, bin_mesh=None):
    """Inner region of the bin as (lo, hi) corners: parts whose centre of mass leaves it escaped."""
    if bin_mesh is None:
        lx, ly, lz = bin_cfg["inner"]
        return np.array([-lx / 2, -ly / 2, 0.0]), np.array([lx / 2, ly / 2, lz])
    lo, hi = bin_mesh.bounds
    return lo.copy(), hi.copy()


def table_box(table_cfg):
    """The table as a triangle mesh: a box with its top at z=0, centred on the origin.

    Parameters
    ----------
    table_cfg : dict
        ``size`` [x, y] and ``thickness``, metres.

    Returns
    -------
    trimesh.Trimesh
    """
    (sx, sy), t = table_cfg["size"], table_cfg["thickness"]
    return trimesh.creation.box(extents=(sx, sy, t), transform=trimesh.transformations.translation_matrix((0, 0, -t / 2)))


def table_bounds(table_cfg):
    """The table top as (lo, hi) corners (z 0 to 0): parts whose centre of mass leaves it escaped."""
    sx, sy = table_cfg["size"]
    return np.array([-sx / 2, -sy / 2, 0.0]), np.array([sx / 2, sy / 2, 0.0])


def inertial_frame(model):
    """Mass, principal inertia and the centre-of-mass frame of a part in its mesh frame.

    Returns
    -------
    mass : float
        kg.
    inertia : (3,) float
        Principal moments, kg m^2.
    T_mesh_com : (4, 4) float
        The principal-axes frame at the centre of mass, in the mesh frame. pybullet
        reports body poses in this frame, so ``T_world_mesh = T_world_com @ inv(T_mesh_com)``.
    """
    # Volume integrals need a closed surface; an open scan uses its convex hull instead.
    solid = model.mesh if model.mesh.is_volume else model.mesh.convex_hull
    solid = solid.copy()
    solid.density = model.density
    com = solid.center_mass
    moments, vectors = np.linalg.eigh(solid.moment_inertia)
    return float(solid.mass), np.maximum(moments, 1e-12), _frame(vectors, com)


def _frame(R, origin):
    """A right-handed frame from eigenvectors (columns; the first flipped if needed) and an origin."""
    if np.linalg.det(R) < 0:
        R[:, 0] = -R[:, 0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, origin
    return T


class _Assembly:
    """Parts welded into one rigid body, whose frame is the mesh frame of its first (root) part.

    ``members`` is a list of (part id, ObjectModel, T_root_part), the root first (identity).
    Friction is the root part's: pybullet gives a body one friction coefficient.
    """

    def __init__(self, members):
        self.members = members
        self.friction = members[0][1].friction

    def inertial(self):
        """Mass, principal inertia and the centre-of-mass frame in the root's mesh frame (see
        :func:`inertial_frame`): the members' tensors moved to the common centre of mass."""
        parts = []
        for _, model, T_root_part in self.members:
            mass, moments, T_mesh_com = inertial_frame(model)
            T = T_root_part @ T_mesh_com
            parts.append((mass, T[:3, 3], T[:3, :3] @ np.diag(moments) @ T[:3, :3].T))
        mass = sum(m for m, _, _ in parts)
        com = sum(m * c for m, c, _ in parts) / mass
        inertia = np.zeros((3, 3))
        for m, c, I in parts:
            d = c - com
            inertia += I + m * (d @ d * np.eye(3) - np.outer(d, d))
        moments, vectors = np.linalg.eigh(inertia)
        return float(mass), np.maximum(moments, 1e-12), _frame(vectors, com)


@contextlib.contextmanager
def _quiet_stdio():
    """Silence C-level prints: pybullet announces its build and argv on import and connect.

    A Ctrl-C meanwhile is held back and raised once stdout and stderr are restored: raised
    between redirecting and restoring, it would leave stderr on /dev/null, and the CLI's
    "interrupted; rerun with --resume" line would never be seen. (Python runs signal handlers
    in the main thread only; elsewhere, as in a Ray actor's thread, nothing is held back.)
    """
    sys.stdout.flush()
    sys.stderr.flush()
    held = []
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda *_: held.append(True)) if main else None
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio buffers, or the text comes out at exit
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
        if main:
            signal.signal(signal.SIGINT, previous)
        if held:
            raise KeyboardInterrupt


def _connect():
    with _quiet_stdio():
        import pybullet
        from pybullet_utils.bullet_client import BulletClient

        return BulletClient(pybullet.DIRECT)


def shrink_hull(points, margin):
    """The convex hull of ``points`` with each face moved inwards by ``margin``.

    Padded by ``margin`` again (as Bullet pads a convex shape), it is the hull with its edges
    and corners rounded. A hull thinner than twice the margin is shrunk by half its inradius
    instead, so it keeps a volume; padded, it is then thicker than the hull.

    Parameters
    ----------
    points : (n, 3) float
        Points whose convex hull is shrunk, metres.
    margin : float
        Metres.

    Returns
    -------
    (m, 3) float
        Vertices of the shrunk hull, metres.
    """
    hull = ConvexHull(points)
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]  # inside: n . x + offset <= 0, |n| = 1
    # The centre and radius of the largest ball inside (a linear program: maximise r with
    # n . x + offset + r <= 0 for every face); it stays inside the shrunk hull.
    ball = linprog([0.0, 0.0, 0.0, -1.0], A_ub=np.c_[normals, np.ones(len(normals))], b_ub=-offsets,
                   bounds=[(None, None)] * 3 + [(0.0, None)]).x
    depth = min(margin, ball[3] / 2)
    corners = HalfspaceIntersection(np.c_[normals, offsets + depth], ball[:3]).intersections
    return corners[ConvexHull(corners).vertices]


def read_hulls(path):
    """The hulls of a collision OBJ (one per ``o`` or ``g`` object): a list of (k, 3) float, file units."""
    hulls = []
    with open(path) as file:
        for line in file:
            if line.startswith(("o ", "g ")) or (line.startswith("v ") and not hulls):
                hulls.append([])
            if line.startswith("v "):
                hulls[-1].append([float(x) for x in line.split()[1:4]])
    return [np.array(h) for h in hulls if h]


_SHRUNK = OrderedDict()


def shrunk_hulls(model, margin):
    """The model's collision hulls in metres, each shrunk by ``margin`` (m; 0: as they are);
    cached per process by the collision file's path, size and modification time, the scale and
    the margin."""
    path = os.fspath(model.collision_file)
    stat = os.stat(path)
    key = (path, stat.st_size, stat.st_mtime_ns, model.scale, margin)
    if key not in _SHRUNK:
        _SHRUNK[key] = [shrink_hull(h * model.scale, margin) if margin else h * model.scale for h in read_hulls(path)]
        while len(_SHRUNK) > HULL_CACHE_SIZE:
            _SHRUNK.popitem(last=False)
    return _SHRUNK[key]


@contextlib.contextmanager
def _hull_files(models, k, margin):
    """Paths of OBJ files of each model's :func:`shrunk_hulls` (by ``margin``) in units of 1/k m,
    while pybullet reads them."""
    with tempfile.TemporaryDirectory(prefix="binsim-hulls-") as folder:
        paths = []
        for model in models:
            lines, offset = [], 1
            for i, points in enumerate(shrunk_hulls(model, margin)):
                points = points * k
                lines.append(f"o hull_{i}")
                lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in points]
                lines += [f"f {a} {b} {c}" for a, b, c in ConvexHull(points).simplices + offset]
                offset += len(points)
            paths.append(os.path.join(folder, f"{len(paths)}.obj"))
            with open(paths[-1], "w") as file:
                file.write("\n".join(lines) + "\n")
        yield paths


def _pose_matrix(pos, quat):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = pos
    return T


def _quat(T):
    return Rotation.from_matrix(T[:3, :3]).as_quat().tolist()


class _World:
    """A pybullet DIRECT client holding the static scene (a bin or a table) and the parts.

    A part's body is made from a *spec*: an ObjectModel, or an :class:`_Assembly` of welded parts.
    """

    def __init__(self, physics_cfg):
        self.p = p = _connect()
        exact = physics_cfg.get("exact_contact", False)
        self.k = k = WORLD_SCALE if exact else 1.0  # physics units per metre: every length in and out goes through it
        self.margin = 0.001 / k if exact else 0.0  # m, hulls are shrunk by
        p.setGravity(0, 0, -9.81 * k)
        # Bullet's contact breaking threshold stays 0.02 units (2 mm): scaled to 20 mm, stale
        # contact points kept parts rocking until max_time. Each step of ``timestep`` is
        # ``substeps`` solver steps: shorter steps let parts move less into each other before the
        # solver pushes them apart, which the margin's padding no longer absorbs (a config
        # without the key, as before it existed, gets 1).
        p.setPhysicsEngineParameter(fixedTimeStep=physics_cfg["timestep"],
                                    numSubSteps=physics_cfg.get("substeps", 1),
                                    numSolverIterations=physics_cfg["solver_iterations"])
        self.shapes = {}
        self.rolling = physics_cfg["rolling_friction"] * k  # a length: the torque is it times the normal force
        self.static = None

    def add_bin(self, bin_cfg, bin_mesh=None):
        """The bin of ``bin_cfg`` (a box with a thick floor) or ``bin_mesh`` (world metres)."""
        p = self.p
        if bin_mesh is None:
            boxes = _bin_boxes(bin_cfg["inner"], bin_cfg["wall"])
            (ox, oy, _), _ = boxes[0]
            depth = max(FLOOR_DEPTH, bin_cfg["wall"])
            boxes[0] = ((ox, oy, depth), (0.0, 0.0, -depth / 2))
            shape = p.createCollisionShapeArray(
                [p.GEOM_BOX] * len(boxes),
                halfExtents=[[e / 2 * self.k for e in size] for size, _ in boxes],
                collisionFramePositions=[[x * self.k for x in c] for _, c in boxes])
        else:
            shape = p.createCollisionShape(
                p.GEOM_MESH, vertices=(bin_mesh.vertices * self.k).tolist(),
                indices=bin_mesh.faces.ravel().tolist(), flags=p.GEOM_FORCE_CONCAVE_TRIMESH)
        self._add_static(shape, bin_cfg["friction"])
        if bin_mesh is not None and self.margin:
            # A triangle mesh is padded by the margin too; its triangles cannot be shrunk.
            p.changeDynamics(self.static, -1, collisionMargin=0.0)

    def add_table(self, table_cfg):
        """The table of ``table_cfg``: a box of ``size`` [x, y] and ``thickness``, top at z=0."""
        p = self.p
        (sx, sy), t = table_cfg["size"], table_cfg["thickness"]
        k = self.k
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[sx / 2 * k, sy / 2 * k, t / 2 * k],
                                       collisionFramePosition=[0.0, 0.0, -t / 2 * k])
        self._add_static(shape, table_cfg["friction"])

    def _add_static(self, shape, friction):
        self.static = self.p.createMultiBody(0, shape, useMaximalCoordinates=True)
        self.p.changeDynamics(self.static, -1, lateralFriction=friction)

    def shape(self, spec):
        """(collision shape, mass, inertia, T_mesh_com, spec) of a spec, made once per world."""
        if id(spec) not in self.shapes:
            p = self.p
            if isinstance(spec, _Assembly):
                models = [m for _, m, _ in spec.members]
                with _hull_files(models, self.k, self.margin) as files:
                    shape = p.createCollisionShapeArray(
                        [p.GEOM_MESH] * len(models), fileNames=files, meshScales=[[1.0] * 3] * len(models),
                        collisionFramePositions=[(T[:3, 3] * self.k).tolist() for _, _, T in spec.members],
                        collisionFrameOrientations=[_quat(T) for _, _, T in spec.members])
                inertial = spec.inertial()
            else:
                with _hull_files([spec], self.k, self.margin) as (file,):
                    shape = p.createCollisionShape(p.GEOM_MESH, fileName=file)
                inertial = inertial_frame(spec)
            # The spec is kept so that its id() is not reused by another while the world lives.
            self.shapes[id(spec)] = (shape, *inertial, spec)
        return self.shapes[id(spec)]

    def add(self, spec, T_world_mesh, static=False):
        """Create a body for ``spec`` with its mesh frame at ``T_world_mesh``; a static one never moves."""
        p = self.p
        shape, mass, inertia, T_mesh_com, _ = self.shape(spec)
        q = Rotation.from_matrix(T_mesh_com[:3, :3]).as_quat()
        # Plain rigid bodies, not pybullet's default one-link multibodies: a contact step costs
        # half as much without the Featherstone solver's per-contact Jacobians.
        body = p.createMultiBody(0.0 if static else mass, shape, basePosition=[0, 0, 0],
                                 baseInertialFramePosition=(T_mesh_com[:3, 3] * self.k).tolist(),
                                 baseInertialFrameOrientation=q.tolist(), useMaximalCoordinates=True)
        dynamics = dict(lateralFriction=spec.friction, rollingFriction=self.rolling, spinningFriction=self.rolling)
        if not static:
            # The mass must come along: pybullet sets a rigid body's inertia alone as NaN.
            dynamics.update(mass=mass, localInertiaDiagonal=(inertia * self.k**2).tolist())
        p.changeDynamics(body, -1, **dynamics)
        self.place(body, spec, T_world_mesh)
        return body

    def rebuild(self, body, spec, static):
        """Replace ``body`` by a static or a dynamic (at rest) copy at the same pose; return its id."""
        T = self.pose(body, spec)
        self.p.removeBody(body)
        return self.add(spec, T, static)

    def place(self, body, spec, T_world_mesh):
        T_world_com = T_world_mesh @ self.shapes[id(spec)][3]
        self.p.resetBasePositionAndOrientation(
            body, (T_world_com[:3, 3] * self.k).tolist(), Rotation.from_matrix(T_world_com[:3, :3]).as_quat().tolist())

    def pose(self, body, spec):
        """Mesh-frame pose of a body (pybullet reports the centre-of-mass frame)."""
        pos, quat = self.p.getBasePositionAndOrientation(body)
        T_world_com = _pose_matrix(np.divide(pos, self.k), quat)
        return T_world_com @ np.linalg.inv(self.shapes[id(spec)][3])

    def com(self, body):
        """World centre of mass (3,) of a body, metres."""
        return np.divide(self.p.getBasePositionAndOrientation(body)[0], self.k)

    def overlaps(self, body, clearance):
        """Whether a body comes within ``clearance`` (m) of another."""
        clearance = clearance * self.k
        lo, hi = self.p.getAABB(body)
        near = self.p.getOverlappingObjects(np.subtract(lo, clearance).tolist(),
                                            np.add(hi, clearance).tolist()) or []
        return any(other != body and self.p.getClosestPoints(body, other, clearance)
                   for other, _ in near)

    def settle(self, bodies, specs, physics_cfg, max_time, floor_z):
        """Step until every part has stayed slow for the settle window; return (steps, settled).

        With ``physics.freeze_at_rest`` each part is frozen (made static) as soon as it has:
        resting parts then cost next to nothing while others still move, and the pile is settled
        once all are frozen. Without it, all parts must be slow over the same window. Parts whose
        centre of mass drops ``FALLEN`` below ``floor_z`` fell past the bin and are removed.

        Parameters
        ----------
        bodies : dict
            Key -> body id of the bodies to settle. Updated in place: frozen parts get new
            (static) bodies, fallen ones are deleted.
        specs : list or dict
            ``specs[key]``: the ObjectModel (or assembly) of each body.
        physics_cfg : dict
        max_time : float
            Simulated seconds before giving up.
        floor_z : float
            Bottom of the bin or top of the table, metres.
        """
        dt, freeze = physics_cfg["timestep"], physics_cfg["freeze_at_rest"]
        need = max(1, int(np.ceil(physics_cfg["settle_window"] / (dt * CHECK_EVERY))))
        moving = dict.fromkeys(bodies, 0)  # part -> consecutive slow checks
        steps = 0
        while moving and steps * dt < max_time:
            for _ in range(CHECK_EVERY):
                self.p.stepSimulation()
            steps += CHECK_EVERY
            for i in list(moving):
                if self.com(bodies[i])[2] < floor_z - FALLEN:
                    self.p.removeBody(bodies.pop(i))
                    del moving[i]
                    continue
                v, w = self.p.getBaseVelocity(bodies[i])
                slow = np.linalg.norm(v) / self.k < physics_cfg["settle_linear"] and np.linalg.norm(w) < physics_cfg["settle_angular"]
                moving[i] = moving[i] + 1 if slow else 0
                if freeze and moving[i] >= need:
                    bodies[i] = self.rebuild(bodies[i], specs[i], static=True)
                    del moving[i]
            if not freeze and min(moving.values(), default=need) >= need:
                return steps, True
        return steps, not moving


def spawn_pose(com, radius, k_band, rng, lo, hi):
    """A random pose above the bin, placed by the part's centre of mass, not its mesh origin.

    The centre of mass is the point the part turns about, in the physics too, and the point
    :func:`_inside` tests: sampled over the bin, it keeps a part whose mesh origin lies far from
    its geometry over the bin as well, whatever the rotation.

    Parameters
    ----------
    com : (3,) float
        The part's centre of mass in its mesh frame, metres.
    radius : float
        Largest distance of a vertex from ``com``, metres: the part's margin from the walls
        (within 0.9 of the half width) and the height of its centre above the rim.
    k_band : int
        Spawn band: each one raises the volume by ``radius`` as the lower ones fill up.
    rng : numpy.random.Generator
    lo, hi : (3,) float
        Inner corners of the bin, metres.

    Returns
    -------
    (4, 4) float
        T_world_object, mesh frame.
    """
    half = (hi[:2] - lo[:2]) / 2
    margin = np.minimum(radius, 0.9 * half)
    centre = (hi[:2] + lo[:2]) / 2
    xy = rng.uniform(centre - half + margin, centre + half - margin)
    z0 = hi[2] + radius + k_band * radius
    z = rng.uniform(z0, z0 + 2 * radius)
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = [xy[0], xy[1], z] - T[:3, :3] @ com
    return T


class StablePoses:
    """The resting orientations of a part on a plane and their probabilities (trimesh's
    ``compute_stable_poses`` on the mesh, about the physics' centre of mass).

    Attributes
    ----------
    T : (P, 4, 4) float
        ``T_plane_mesh`` of each stable pose: the mesh resting on z=0 (its lowest point at 0).
    p : (P,) float
        Probability of each, summing to 1.
    """

    def __init__(self, model):
        com = inertial_frame(model)[2][:3, 3]
        self.T, probs = trimesh.poses.compute_stable_poses(model.mesh, center_mass=com, seed=0)
        self.p = probs / probs.sum()
        self._hull = np.array(model.mesh.convex_hull.vertices)  # a plain array: trimesh's tracked ones are slow
        self._rings = {}

    def footprint(self, k):
        """The xy convex hull of the mesh in stable pose ``k``: (n, 2) counter-clockwise, metres."""
        if k not in self._rings:
            xy = (self._hull @ self.T[k][:3, :3].T)[:, :2] + self.T[k][:2, 3]
            self._rings[k] = xy[ConvexHull(xy).vertices]
        return self._rings[k]


_STABLE = OrderedDict()


def stable_poses(model):
    """:class:`StablePoses` of a model, cached per process by the mesh's content."""
    key = model.mesh.identifier_hash
    if key not in _STABLE:
        _STABLE[key] = StablePoses(model)
        while len(_STABLE) > STABLE_CACHE_SIZE:
            _STABLE.popitem(last=False)
    return _STABLE[key]


def table_spawn_pose(model, rng, lo, hi, drop_height, placed, min_gap, attempts):
    """A stable resting pose over a free spot of the table, or None after ``attempts`` tries.

    Each try samples a stable pose by its probability, a yaw about z and the xy of the
    footprint's centre (the middle of its xy box) uniformly where the footprint stays on the
    table; it is kept when the footprint is at least ``min_gap`` from every footprint in
    ``placed``, which it is then appended to.

    Returns
    -------
    (4, 4) float or None
        T_world_object with the part's lowest point ``drop_height`` above the table top.
    """
    stable = stable_poses(model)
    centre, half = (hi[:2] + lo[:2]) / 2, (hi[:2] - lo[:2]) / 2
    for _ in range(attempts):
        k = rng.choice(len(stable.p), p=stable.p)
        yaw = rng.uniform(0.0, 2 * np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        ring = stable.footprint(k) @ np.array([[c, s], [-s, c]])  # rotated by yaw
        mid, extent = (ring.max(0) + ring.min(0)) / 2, (ring.max(0) - ring.min(0)) / 2
        if np.any(extent > half):
            continue
        xy = rng.uniform(centre - half + extent, centre + half - extent)
        ring = ring - mid + xy
        if all(_apart(ring, other, min_gap) for other in placed):
            placed.append(ring)
            T = np.eye(4)
            T[:2, :2] = [[c, -s], [s, c]]
            T[:3, 3] = [*(xy - mid), drop_height]
            return T @ stable.T[k]
    return None


def _apart(a, b, gap):
    """Whether convex polygons ``a`` and ``b`` are at least ``gap`` apart: their xy boxes decide
    most pairs (the boxes' distance is a lower bound), :func:`_polygon_gap` the others."""
    between = np.maximum(np.maximum(a.min(0), b.min(0)) - np.minimum(a.max(0), b.max(0)), 0.0)
    return bool(np.hypot(*between) >= gap) or _polygon_gap(a, b) >= gap


def _polygon_gap(a, b):
    """Distance between two convex polygons given counter-clockwise; 0 when they overlap.

    The distance of the origin from their Minkowski difference ``a - b``, a convex polygon made
    in O(n + m) by merging both polygons' edges by angle.
    """
    rings = []
    for ring in (a, -b):
        start = np.lexsort((ring[:, 0], ring[:, 1]))[0]  # lowest, then leftmost: edge angles rise from there
        ring = np.roll(ring, -start, axis=0)
        rings.append(ring)
    edges = np.concatenate([np.roll(r, -1, axis=0) - r for r in rings])
    order = np.argsort(np.arctan2(edges[:, 1], edges[:, 0]) % (2 * np.pi), kind="stable")
    diff = rings[0][0] + rings[1][0] + np.concatenate([[[0.0, 0.0]], np.cumsum(edges[order], axis=0)[:-1]])
    edge = edges[order]
    # Inside (or on) every edge of the counter-clockwise difference: the origin is in it.
    cross = edge[:, 0] * -diff[:, 1] - edge[:, 1] * -diff[:, 0]
    if np.all(cross >= 0):
        return 0.0
    t = np.clip(-(diff * edge).sum(1) / np.maximum((edge * edge).sum(1), 1e-300), 0.0, 1.0)
    return float(np.hypot(*(diff + t[:, None] * edge).T).min())


def _layout(layout):
    """A layout section (dict, or just its type) with the defaults filled in, checked."""
    layout = dict(LAYOUT_DEFAULTS, **({"type": layout} if isinstance(layout, str) else layout))
    if layout["type"] not in LAYOUTS:
        raise ValueError(f"layout type {layout['type']!r}: must be one of {', '.join(LAYOUTS)}")
    return layout


class Pile:
    """A settled scene whose physics world stays alive, so it can change and settle again.

    Made by :meth:`Pile.drop`. Parts have persistent ids: part i is ``models[i]``; ids of parts
    that were removed, escaped or never placed are not live and are never reused. Each change
    (:meth:`remove`, :meth:`mount`) makes every remaining part dynamic at rest again (frozen parts
    are unfrozen) and settles the scene for ``physics.resettle_time`` (s, default
    :data:`RESETTLE_TIME`) from its current state, removing parts that escape as :func:`drop`
    does. Mounted parts are welded to their partner into one rigid body (see :meth:`mount`).
    Close the pile (:meth:`close`, or use it as a context manager) to free the physics client.

    Attributes
    ----------
    initial : DropResult
        The outcome of the drop.
    spawned : dict
        Part id -> T_world_object (4, 4) at spawn, of every part that was placed.
    settle_steps : int
        Physics steps of the last settle (the drop's, or the last change's).
    settled : bool
        Whether the last settle came to rest before its time ran out.
    """

    def __init__(self, world, models, physics_cfg, lo, hi):
        self._world, self._models, self._physics = world, list(models), physics_cfg
        self._lo, self._hi = lo, hi
        self._bodies = {}  # unit (its root part's id) -> body id
        self._spec = {}  # unit -> ObjectModel, or _Assembly of welded parts
        self._root = {}  # live part -> its unit
        self._T_root = {}  # live part other than a root -> T_root_part
        self._parent = {}  # mounted part -> the part it is mounted on
        self._lost = set()  # parts never placed or escaped
        self.spawned = {}
        self.initial = None
        self.settle_steps, self.settled = 0, True

    @classmethod
    def drop(cls, models, layout, bin_cfg, table_cfg, physics_cfg, rng, bin_mesh=None):
        """Spawn the parts, drop them and let them settle: the first state of a pile.

        Parameters
        ----------
        models : list of ObjectModel
            One entry per part (repeat a model for several copies); part i is ``models[i]``.
        layout : dict or str
            The layout section: ``type`` "bin" or "table"; for a table ``min_gap`` (m, least
            distance between two parts' footprints), ``drop_height`` (m, a part's lowest
            point above the table at spawn) and ``area`` ([x, y] m, the region centred on the
            origin where footprints may lie, clipped to the table; None: the whole table). A
            string is the type; missing keys take :data:`LAYOUT_DEFAULTS`.
        bin_cfg : dict or None
            The ``bin`` section (bin layout).
        table_cfg : dict or None
            The table (table layout): ``size`` [x, y] m, ``thickness`` m, ``friction``. Its top
            is at z=0, centred on the world origin.
        physics_cfg : dict
            The ``physics`` section (``max_spawn_attempts`` also bounds the footprint tries of
            each part on a table; ``resettle_time``, optional, the settle time after a change).
        rng : numpy.random.Generator
            Source of every random choice.
        bin_mesh : trimesh.Trimesh or None
            Static bin geometry in world metres; None builds the box bin of ``bin_cfg``.

        Returns
        -------
        Pile
            With ``initial``, the :class:`DropResult` of the drop, and ``spawned``, part id ->
            T_world_object at spawn of every placed part.
        """
        layout = _layout(layout)
        world = _World(physics_cfg)
        try:
            if layout["type"] == "bin":
                world.add_bin(bin_cfg, bin_mesh)
                pile = cls(world, models, physics_cfg, *bin_bounds(bin_cfg, bin_mesh))
                pile._spawn_in_bin(rng)
            else:
                world.add_table(table_cfg)
                pile = cls(world, models, physics_cfg, *table_bounds(table_cfg))
                pile._spawn_on_table(rng, layout["min_gap"], layout["drop_height"], layout["area"])
            pile._settle(physics_cfg["max_time"])
            ids = pile.ids
            pile.initial = DropResult(pile.poses(), np.array(ids, dtype=int), len(models) - len(ids),
                                      pile.settle_steps, pile.settled)
            return pile
        except BaseException:
            world.p.disconnect()
            raise

    def _register(self, part, model, body, T):
        self._bodies[part], self._spec[part], self._root[part] = body, model, part
        self.spawned[part] = T

    def _spawn_in_bin(self, rng):
        """Random poses above the bin, without overlap; the band rises as the lower ones fill."""
        world, lo, hi, physics = self._world, self._lo, self._hi, self._physics
        band = 0
        for i, model in enumerate(self._models):
            com = world.shape(model)[3][:3, 3]
            radius = float(np.linalg.norm(model.mesh.vertices - com, axis=1).max())
            T = spawn_pose(com, radius, band, rng, lo, hi)
            body = world.add(model, T)
            attempts = 0
            while world.overlaps(body, physics["spawn_clearance"]):
                attempts += 1
                if attempts % physics["max_spawn_attempts"] == 0:
                    band += 1
                T = spawn_pose(com, radius, band, rng, lo, hi)
                world.place(body, model, T)
            self._register(i, model, body, T)

    def _spawn_on_table(self, rng, min_gap, drop_height, area):
        """Stable poses at free footprints just above the table; a part that finds none is left out."""
        lo, hi = self._lo, self._hi
        if area is not None:
            lo, hi = lo.copy(), hi.copy()
            lo[:2], hi[:2] = np.maximum(lo[:2], -np.divide(area, 2)), np.minimum(hi[:2], np.divide(area, 2))
        placed = []
        for i, model in enumerate(self._models):
            T = table_spawn_pose(model, rng, lo, hi, drop_height, placed, min_gap, self._physics["max_spawn_attempts"])
            if T is None:
                self._lost.add(i)
            else:
                self._register(i, model, self._world.add(model, T), T)

    # ---- state

    @property
    def models(self):
        """The models given to :meth:`drop`; part i is ``models[i]``."""
        return list(self._models)

    @property
    def ids(self):
        """Live part ids, sorted."""
        return sorted(self._root)

    @property
    def n_dropped(self):
        """Parts lost so far: never placed (table) or escaped in a settle; picked ones not counted."""
        return len(self._lost)

    @property
    def mounts(self):
        """Mounted part -> the part it is mounted on (live parts only)."""
        return dict(self._parent)

    def pose(self, part):
        """T_world_object (4, 4) of one live part, mesh frame, metres."""
        unit = self._live(part)
        T = self._world.pose(self._bodies[unit], self._spec[unit])
        return T if part == unit else T @ self._T_root[part]

    def poses(self):
        """T_world_object (K, 4, 4) of the live parts in the order of :attr:`ids`, mesh frame."""
        return np.array([self.pose(i) for i in self.ids]).reshape(-1, 4, 4)

    def centres_of_mass(self):
        """World centre of mass (K, 3) of each live part (its own, not its assembly's), metres,
        in the order of :attr:`ids`: ``[:, 2]`` is the height a pick policy may rank by."""
        return np.array([(self.pose(i) @ self._world.shape(self._models[i])[3])[:3, 3]
                         for i in self.ids]).reshape(-1, 3)

    def _live(self, part):
        if part not in self._root:
            raise KeyError(f"part {part} is not in the scene (live: {self.ids})")
        return self._root[part]

    def _members(self, unit):
        spec = self._spec[unit]
        return list(spec.members) if isinstance(spec, _Assembly) else [(unit, spec, np.eye(4))]

    def _subtree(self, part):
        """``part`` and every part mounted on it, directly or on one of those."""
        out, grew = {part}, True
        while grew:
            more = {q for q, onto in self._parent.items() if onto in out} - out
            out |= more
            grew = bool(more)
        return out

    # ---- changes

    def remove(self, part):
        """Take a part out (a robot picks it) with everything mounted on it, then settle again.

        Parameters
        ----------
        part : int
            A live part id.

        Returns
        -------
        Change
            ``removed``: ``part`` and the parts mounted on it.
        """
        unit = self._live(part)
        gone = self._subtree(part)
        T_world_root = self.pose(unit)
        rest = [m for m in self._members(unit) if m[0] not in gone]
        self._take_out(unit)
        for q in gone:
            self._forget(q)
        if rest:  # part was mounted on something: its partners stay, welded as before
            self._make_unit(rest, T_world_root)
        return Change(tuple(sorted(gone)), *self._after_change())

    def mount(self, part, onto, T_onto_part):
        """Assemble: move ``part`` to ``T_world_onto @ T_onto_part``, weld it to ``onto``, settle.

        The two become one rigid body (with the parts already mounted on either): one compound
        collision shape of both parts' hulls in their exact relative pose, the combined mass and
        inertia. So the weld never drifts, the pair touches the table and other parts as the
        parts themselves, and freezing at rest works as for one part. Parts other than the pair
        are not moved out of the way: a mounted pose inside a third part is pushed apart by the
        physics.

        Parameters
        ----------
        part : int
            A live part that is not mounted on anything (parts mounted on it come along).
        onto : int
            A live part of another body.
        T_onto_part : (4, 4) float
            The mounted pose of ``part`` in ``onto``'s mesh frame, metres.

        Returns
        -------
        Change
        """
        self._live(part)
        unit = self._live(onto)
        if part in self._parent:
            raise ValueError(f"part {part} is already mounted on part {self._parent[part]}")
        if unit == part:
            raise ValueError(f"part {onto} is part {part} or mounted on it: cannot mount {part} onto it")
        T_onto_part = np.asarray(T_onto_part, dtype=float)
        if T_onto_part.shape != (4, 4) or not np.all(np.isfinite(T_onto_part)):
            raise ValueError(f"T_onto_part must be a finite 4x4 pose, not {T_onto_part.tolist()}")
        T_world_root = self.pose(unit)
        T_root_part = (np.eye(4) if onto == unit else self._T_root[onto]) @ T_onto_part
        members = self._members(unit) + [(q, m, T_root_part @ T) for q, m, T in self._members(part)]
        self._take_out(unit)
        self._take_out(part)
        self._make_unit(members, T_world_root)
        self._parent[part] = onto
        return Change((), *self._after_change())

    def _take_out(self, unit):
        self._world.p.removeBody(self._bodies.pop(unit))
        del self._spec[unit]

    def _forget(self, part):
        del self._root[part]
        self._T_root.pop(part, None)
        self._parent.pop(part, None)

    def _make_unit(self, members, T_world_root):
        """One body for ``members`` (see :class:`_Assembly`), the root's mesh frame at ``T_world_root``."""
        root = members[0][0]
        spec = members[0][1] if len(members) == 1 else _Assembly(members)
        self._bodies[root], self._spec[root] = self._world.add(spec, T_world_root), spec
        for q, _, T in members:
            self._root[q] = root
            if q != root:
                self._T_root[q] = T
        self._T_root.pop(root, None)

    def _after_change(self):
        """Every part dynamic at rest, then settled again; (escaped, steps, settled)."""
        for unit in self._bodies:
            self._bodies[unit] = self._world.rebuild(self._bodies[unit], self._spec[unit], static=False)
        steps, settled, escaped = self._settle(self._physics.get("resettle_time", RESETTLE_TIME))
        return escaped, steps, settled

    def _settle(self, max_time):
        """Settle, remove parts outside the region, settle again if any were; (steps, settled, escaped)."""
        world, lo, hi, physics = self._world, self._lo, self._hi, self._physics
        before = dict(self._spec)
        steps, settled = world.settle(self._bodies, self._spec, physics, max_time, lo[2])
        out = [u for u in self._bodies if not _inside(world.com(self._bodies[u]), lo, hi)]
        if out:
            for u in out:
                world.p.removeBody(self._bodies.pop(u))
            # Parts frozen on a removed one (say one lying on the rim) must be free to follow it.
            if physics["freeze_at_rest"]:
                for u in self._bodies:
                    self._bodies[u] = world.rebuild(self._bodies[u], self._spec[u], static=False)
            extra, settled = world.settle(self._bodies, self._spec, physics, RESETTLE_TIME, lo[2])
            steps += extra
            # The pile may shift once a part resting on the rim is gone; check again.
            for u in [u for u in self._bodies if not _inside(world.com(self._bodies[u]), lo, hi)]:
                world.p.removeBody(self._bodies.pop(u))
        escaped = []
        for unit in [u for u in before if u not in self._bodies]:
            members = self._members(unit)
            del self._spec[unit]
            for q, _, _ in members:
                self._forget(q)
                escaped.append(q)
        self._lost.update(escaped)
        self.settle_steps, self.settled = steps, settled
        return steps, settled, tuple(sorted(escaped))

    def close(self):
        """Disconnect the physics client (again: no-op)."""
        if self._world is not None:
            self._world.p.disconnect()
            self._world = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def drop(models, bin_cfg, physics_cfg, rng, bin_mesh=None, layout="bin", table_cfg=None):
    """Spawn the parts without overlap above the bin (or on a table), drop them and let them settle.

    Parameters
    ----------
    models : list of ObjectModel
        One entry per part to drop (repeat a model to drop several copies).
    bin_cfg, physics_cfg : dict
        The ``bin`` and ``physics`` sections of a resolved scene config.
    rng : numpy.random.Generator
        Source of every random choice.
    bin_mesh : trimesh.Trimesh or None
        Static bin geometry in world metres; None builds the box bin of ``bin_cfg``.
    layout, table_cfg
        As for :meth:`Pile.drop`: the default is the bin.

    Returns
    -------
    DropResult
    """
    with Pile.drop(models, layout, bin_cfg, table_cfg, physics_cfg, rng, bin_mesh) as pile:
        return pile.initial


def _inside(point, lo, hi):
    # Parts stacked above the rim but over the bin still belong to the pile.
    return bool(np.all(point[:2] > lo[:2]) and np.all(point[:2] < hi[:2]) and point[2] > lo[2] - 0.01)
