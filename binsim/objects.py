"""Load a CAD part (built-in name, sidecar or bare mesh) into an ObjectModel in metres."""

import logging
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import cdist

from . import collision, symmetry_detect
from .errors import UsageError
from .schema import Number, check_keys, invalid, load_yaml, unknown
from .paths import CAD_DIR
from .units import file_sha256

log = logging.getLogger("binsim")

UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "inch": 0.0254}
MESH_SUFFIXES = {".stl", ".obj", ".ply", ".off", ".glb"}
DEFAULT_DENSITY = 7850.0  # steel, kg/m^3
DEFAULT_FRICTION = 0.5
DEFAULT_MAX_COUNT = 10
DEFAULT_REFLECTANCE = 0.5  # diffuse, 0..1; what sensor dropouts and time-of-flight noise depend on
DEFAULT_SPECULAR = 0.0
DEFAULT_COLOR = (0.5, 0.5, 0.5)  # albedo of the rgb image, a neutral grey
# The group of built-in parts without a sidecar ``set``.
THESIS = "thesis"
# Diameters outside this range (metres) mean the stated unit is almost surely wrong.
PLAUSIBLE_DIAMETER = (0.002, 5.0)
# More triangles than this is more detail than the ray caster and the scoring need (a 100 mm part
# then has triangles under 1 mm across); loading warns and offers `binsim objects --simplify`.
HUGE_TRIANGLES = 200_000
# The convex decomposition approximates a part by a few hulls: it gets a copy simplified to this
# many triangles (CoACD's time grows with the input; a million triangles took tens of minutes).
DECOMPOSE_TRIANGLES = 20_000
# CoACD settings for parts whose sidecar has no ``collision`` section.
COLLISION_DEFAULTS = {"threshold": 0.05, "max_hulls": 16, "seed": 0}
# Numeric sidecar field -> (default, allowed numbers).
SIDECAR_NUMBERS = {
    "density": (DEFAULT_DENSITY, Number(min=1, noun="a density", unit="kg/m^3")),
    "friction": (DEFAULT_FRICTION, Number(min=0, noun="a coefficient")),
    "max_count": (DEFAULT_MAX_COUNT, Number(min=1, integer=True)),
    "reflectance": (DEFAULT_REFLECTANCE, Number(min=0, max=1, noun="a reflectance")),
    "specular": (DEFAULT_SPECULAR, Number(min=0, max=1, noun="a fraction")),
}
_ALBEDO = Number(min=0, max=1)


@dataclass
class ObjectModel:
    """A rigid part in its own CAD frame, scaled to metres.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Repaired mesh in metres, in the CAD file's frame.
    diameter : float
        Largest distance between two vertices, metres.
    symmetries : dict
        ``{"discrete": [16 floats, ...], "continuous": [{"axis", "offset"}, ...]}``, metres.
    model_points, model_normals : (M, 3) float32
        Points sampled on the surface with outward normals.
    collision_file : Path
        OBJ of convex hulls in the mesh file's units; pybullet scales it by ``scale``.
    reflectance, specular : float
        Diffuse reflectance and share of specular reflection of the surface, 0..1.
    color : tuple of 3 float
        Albedo (r, g, b), 0..1, of the rgb image; a neutral grey by default.
    set : str or None
        The set of parts it belongs to (``"gearset"``), from the sidecar.
    source_path : Path or None
        The mesh file it was read from.
    assemblies : list of dict
        Where it mounts on other parts: ``{"onto": partner name, "T": T_onto_part}``, T a
        4x4 nested list, metres, the part's mounted pose in the partner's mesh frame.
    """

    name: str
    mesh: trimesh.Trimesh
    diameter: float
    symmetries: dict
    model_points: np.ndarray
    model_normals: np.ndarray
    collision_file: Path
    scale: float
    units_in: str
    source_sha256: str
    density: float = DEFAULT_DENSITY
    friction: float = DEFAULT_FRICTION
    max_count: int = DEFAULT_MAX_COUNT
    reflectance: float = DEFAULT_REFLECTANCE
    specular: float = DEFAULT_SPECULAR
    notes: list = field(default_factory=list)
    color: tuple = DEFAULT_COLOR
    set: str | None = None
    assemblies: list = field(default_factory=list)
    source_path: Path | None = None


def builtin_names():
    """Names of the parts shipped in ``cad/``."""
    return sorted(p.stem for p in CAD_DIR.glob("*.yaml"))


def builtin_groups():
    """The built-in parts grouped by their sidecar's ``set``.

    Returns
    -------
    dict of str to list of str
        ``{"thesis": [...], "gearset": [...]}``: parts without a ``set`` under ``"thesis"``
        (always present, first), then each set in name order; names sorted within a group.
    """
    groups = {THESIS: []}
    for name in builtin_names():
        value = load_yaml(CAD_DIR / f"{name}.yaml").get("set")
        groups.setdefault(value if isinstance(value, str) and value else THESIS, []).append(name)
    return {THESIS: groups.pop(THESIS), **dict(sorted(groups.items()))}


def expand_names(specs):
    """``--object`` specs with each group name of :func:`builtin_groups` replaced by its parts.

    Parameters
    ----------
    specs : iterable of str or Path
        Part names, group names (``"gearset"``, ``"thesis"``) and files.

    Returns
    -------
    list
        The specs in the given order, a group as its parts in :func:`builtin_groups`' order,
        less the parts already listed; other specs unchanged (a part named twice stays twice).
    """
    specs = list(specs)
    groups = builtin_groups() if any(isinstance(s, str) for s in specs) else {}
    out = []
    for spec in specs:
        if isinstance(spec, str) and spec in groups:
            out += [item for item in groups[spec] if item not in out]
        else:  # a part given twice stays twice: the caller refuses it by name
            out.append(spec)
    return out


def _resolve(spec, units):
    """Return (sidecar dict or None, mesh path, sidecar path or None)."""
    path = Path(spec)
    if not path.suffix and (CAD_DIR / f"{spec}.yaml").exists():
        path = CAD_DIR / f"{spec}.yaml"
    elif not path.suffix and not path.exists() and spec in (groups := builtin_groups()):
        raise UsageError(f"'{spec}' is a set of parts ({', '.join(groups[spec])}), not one part; "
                         "expand it with binsim.objects.expand_names")
    if path.suffix.lower() in {".yaml", ".yml"}:
        if not path.exists():
            raise UsageError(f"object sidecar not found: {path}")
        side = load_yaml(path)
        if "mesh" not in side:
            raise invalid("mesh", None, "the mesh file's name", what="sidecar field", where=path)
        return side, path.parent / str(side["mesh"]), path
    if not path.exists():
        if path.suffix or len(path.parts) > 1:  # a path, not a name
            raise UsageError(f"no such part or file: {path}")
        raise unknown(spec, builtin_names(), what="part")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise unknown(path.suffix, [*sorted(MESH_SUFFIXES), ".yaml"], what="--object file type", where=path)
    sibling = path.with_suffix(".yaml")
    if sibling.exists():  # --units beside a sidecar overrides its units only (load_object says so)
        return load_yaml(sibling), path, sibling
    if units is None:
        raise UsageError(f"--object {spec!r} has no sidecar {sibling.name}; give its unit with "
                         f"--units ({', '.join(UNITS)})")
    return None, path, None


def _check_units(units, where):
    if units not in UNITS:
        raise unknown(units, UNITS, what="unit", where=where)
    return units


def parse_symmetries(raw, where):
    """Validate a sidecar ``symmetries`` mapping; return it as plain lists (mesh units).

    Parameters
    ----------
    raw : dict or None
        ``discrete``: list of 16-number row-major rigid transforms; ``continuous``:
        list of ``{axis: [3], offset: [3]}``.
    where : str
        Prefix naming the source in error messages.
    """
    raw = raw or {}
    if not isinstance(raw, dict):
        raise invalid("symmetries", raw, "a mapping with 'discrete' and 'continuous'", what="sidecar field",
                      where=where)
    check_keys(raw, ("discrete", "continuous"), what="sidecar field", prefix="symmetries.", where=where)
    discrete = []
    for i, m in enumerate(raw.get("discrete") or []):
        field = f"symmetries.discrete[{i}]"
        discrete.append(_rigid(m, field, where).ravel().tolist())
    continuous = []
    for i, c in enumerate(raw.get("continuous") or []):
        field = f"symmetries.continuous[{i}]"
        if not isinstance(c, dict) or "axis" not in c:
            raise invalid(field, c, "{axis: [x, y, z], offset: [x, y, z]}", what="sidecar field", where=where)
        check_keys(c, ("axis", "offset"), what="sidecar field", prefix=f"{field}.", where=where)
        axis = np.asarray(c["axis"], dtype=float)
        offset = np.asarray(c.get("offset", [0, 0, 0]), dtype=float)
        if axis.shape != (3,) or offset.shape != (3,) or np.linalg.norm(axis) < 1e-9:
            raise invalid(field, c, "a non-zero 3-vector axis and a 3-vector offset", what="sidecar field",
                          where=where)
        continuous.append({"axis": (axis / np.linalg.norm(axis)).tolist(), "offset": offset.tolist()})
    return {"discrete": discrete, "continuous": continuous}


def _rigid(value, field, where):
    """A sidecar's 16 row-major numbers as a (4, 4) rigid motion; else a one-line UsageError naming ``field``."""
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        T = None
    if T is None or T.shape != (16,) or not np.isfinite(T).all():
        raise invalid(field, value, "16 numbers (a row-major 4x4)", what="sidecar field", where=where)
    T = T.reshape(4, 4)
    R = T[:3, :3]
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.isclose(np.linalg.det(R), 1.0, atol=1e-6)
            and np.allclose(T[3], [0, 0, 0, 1])):
        raise invalid(field, value, "a rigid motion (rotation with det +1, last row 0 0 0 1)",
                      what="sidecar field", where=where)
    return T


def parse_color(raw, where):
    """Validate a sidecar ``color`` (albedo [r, g, b], each 0..1; None: grey); return a tuple of 3 floats."""
    if raw is None:
        return DEFAULT_COLOR
    if not (isinstance(raw, (list, tuple)) and len(raw) == 3 and all(_ALBEDO.accepts(c) for c in raw)):
        raise invalid("color", raw, "[r, g, b], 3 albedos in [0, 1]", what="sidecar field", where=where)
    return tuple(float(c) for c in raw)


def parse_set(raw, where):
    """Validate a sidecar ``set`` (the name of a set of parts, or None)."""
    if raw is None or (isinstance(raw, str) and raw.strip() == raw and raw):
        return raw
    raise invalid("set", raw, "the name of a set of parts (a non-empty string)", what="sidecar field", where=where)


def parse_assemblies(raw, where):
    """Validate a sidecar ``assemblies`` list; return it as ``[{"onto": str, "T": (4, 4) array}]`` (mesh units).

    Parameters
    ----------
    raw : list or None
        ``[{onto: <part name>, T: [16 numbers, row-major T_onto_part]}, ...]``: the mounted pose of
        this part in the partner's mesh frame, a rigid motion.
    where : str
        Prefix naming the source in error messages.
    """
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise invalid("assemblies", raw, "a list of {onto: <part name>, T: [16 numbers]}", what="sidecar field",
                      where=where)
    out = []
    for i, entry in enumerate(raw):
        field = f"assemblies[{i}]"
        if not isinstance(entry, dict):
            raise invalid(field, entry, "{onto: <part name>, T: [16 numbers]}", what="sidecar field", where=where)
        check_keys(entry, ("onto", "T"), what="sidecar field", prefix=f"{field}.", where=where)
        onto = entry.get("onto")
        if not (isinstance(onto, str) and onto):
            raise invalid(f"{field}.onto", onto, "the partner's part name", what="sidecar field", where=where)
        out.append({"onto": onto, "T": _rigid(entry.get("T"), f"{field}.T", where)})
    return out


def scale_symmetries(sym, s):
    """Scale the translational parts of symmetries by ``s`` (unit conversion)."""
    discrete = []
    for m in sym["discrete"]:
        T = np.asarray(m, dtype=float).reshape(4, 4).copy()
        T[:3, 3] *= s
        discrete.append(T.ravel().tolist())
    continuous = [{"axis": list(c["axis"]), "offset": (np.asarray(c["offset"]) * s).tolist()}
                  for c in sym["continuous"]]
    return {"discrete": discrete, "continuous": continuous}


def scale_assemblies(assemblies, s):
    """Assemblies with translations scaled by ``s`` (unit conversion), T as (4, 4) nested lists."""
    out = []
    for a in assemblies:
        T = np.array(a["T"], dtype=float).reshape(4, 4)
        T[:3, 3] *= s
        out.append({"onto": a["onto"], "T": T.tolist()})
    return out


def read_mesh(path):
    """Load a mesh file as one Trimesh; a one-line UsageError if it is not a usable mesh."""
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise UsageError(f"mesh {path}: cannot be read ({type(e).__name__}: {e})".split("\n")[0]) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise UsageError(f"mesh {path}: holds no triangles (an empty file, a point cloud, or not a mesh of "
                         f"its type {Path(path).suffix or '(no suffix)'})")
    bad = np.flatnonzero(~np.isfinite(loaded.vertices).all(axis=1))
    if bad.size:
        raise invalid(f"vertex {bad[0]}", loaded.vertices[bad[0]].tolist(), "finite numbers", what="mesh",
                      where=path)
    return loaded


def repair(mesh):
    """Repair what trimesh can; return (mesh, notes).

    Merges duplicate vertices, drops degenerate and duplicate faces, makes winding
    consistent with outward normals and fills small holes. The mesh frame is kept.
    """
    notes = []
    mesh = mesh.copy()
    n0 = len(mesh.faces)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) < n0:
        notes.append(f"removed {n0 - len(mesh.faces)} degenerate or duplicate faces")
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        notes.append("filled holes" if mesh.is_watertight else "not watertight (holes left open)")
    trimesh.repair.fix_normals(mesh)
    return mesh, notes


def cache_dirs():
    """Folders that may hold decompositions of user meshes: the user cache, then its fallback.

    The user cache is ``$XDG_CACHE_HOME/binsim/convex`` (``~/.cache`` when unset); the
    fallback, for a home that cannot be written, is in the temporary directory.
    """
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "binsim" / "convex"
    return home, Path(tempfile.gettempdir()) / f"binsim-{os.getuid()}" / "convex"


def writable_cache_dir():
    """The first of :func:`cache_dirs` that can be written, made if missing.

    Falling back warns in one line, so pybullet is always given a file that exists.
    """
    home, fallback = cache_dirs()
    try:
        home.mkdir(parents=True, exist_ok=True)
        if os.access(home, os.W_OK):
            return home
        reason = "not writable"
    except OSError as e:
        reason = e.strerror or str(e)
    fallback.mkdir(mode=0o700, parents=True, exist_ok=True)  # private: other users share the directory
    log.warning("cannot write the hull cache %s (%s); caching in %s instead", home, reason, fallback)
    return fallback


def load_object(spec, units=None, n_points=4096, seed=0, detect=True):
    """Load a part by built-in name, sidecar path or mesh path.

    Parameters
    ----------
    spec : str or Path
        ``"conrod"``, ``"path/part.yaml"`` or ``"path/part.stl"``.
    units : str or None
        Unit of a bare mesh without sidecar: m, mm, cm, inch. Overrides the sidecar.
    n_points : int
        Number of model points sampled on the surface.
    seed : int
        Seed of the surface sampling.
    detect : bool
        Detect the symmetries of a mesh whose sidecar declares none (no ``symmetries``
        key; an empty one declares "none"), with a note saying what was found.

    Returns
    -------
    ObjectModel
    """
    side, mesh_path, side_path = _resolve(spec, units)
    where = str(side_path or mesh_path)
    side = side or {}
    if units and side.get("units") not in (None, units):
        log.warning("%s: --units %s overrides the sidecar's units %s", where, units, side["units"])
    units = _check_units(units or side.get("units", "m"), where)
    # The whole sidecar is checked before the mesh is read and decomposed.
    numbers = {key: rule.check(side.get(key, default), key, what="sidecar field", where=where)
               for key, (default, rule) in SIDECAR_NUMBERS.items()}
    symmetries = parse_symmetries(side.get("symmetries"), where)
    color = parse_color(side.get("color"), where)
    part_set = parse_set(side.get("set"), where)
    assemblies = parse_assemblies(side.get("assemblies"), where)
    if not mesh_path.exists():
        raise UsageError(f"{where}: mesh file not found: {mesh_path}")
    s = UNITS[units]
    raw = read_mesh(mesh_path)
    mesh, notes = repair(raw)
    if len(mesh.faces) == 0 or mesh.area <= 0:
        raise UsageError(f"mesh {mesh_path}: degenerate (no triangle with area)")
    # In file units, as the sidecar. The built-in parts' groups are proven (tests/test_symmetry_detect.py).
    if "symmetries" not in side and detect:
        symmetries = symmetry_detect.detect_symmetries(mesh)
        notes.append(f"no symmetries declared; detected {symmetry_detect.describe(symmetries)} "
                     f"('binsim objects --object {mesh_path} --detect-symmetries' prints them as sidecar YAML)")
    elif side_path is not None and side_path.parent.resolve() != CAD_DIR.resolve():
        for label, dev, ok in symmetry_detect.verify_symmetries(mesh, symmetries):
            if not ok:
                raise UsageError(f"{where}: {label} maps the mesh {dev:.3g} {units} off itself (more than "
                                 f"{symmetry_detect.DEFAULT_TOL:.1%} of its diameter); fix or remove it")
    mesh.apply_scale(s)
    if len(mesh.faces) > HUGE_TRIANGLES:
        notes.append(f"{len(mesh.faces):,} triangles, more than binsim needs (<= {HUGE_TRIANGLES:,}); "
                     f"'binsim objects --object {mesh_path} --units {units} --simplify 100000' writes a lighter copy")
    diameter = _diameter(mesh.vertices, mesh_path)
    lo, hi = PLAUSIBLE_DIAMETER
    if not lo <= diameter <= hi:
        raise UsageError(f"mesh {mesh_path}: diameter {diameter:.4g} m with units '{units}' is implausible "
                         f"(allowed {lo}..{hi} m); check --units or the sidecar's units")
    sha = file_sha256(mesh_path)
    coll = side.get("collision") or {}
    params = {k: coll.get(k, v) for k, v in COLLISION_DEFAULTS.items()}
    # Shipped decompositions were made with CoACD's defaults; other meshes get the faster search
    # (docs/collision.md), and a sidecar may set any CoACD option.
    if mesh_path.parent.resolve() != CAD_DIR.resolve():
        params.update(collision.USER_OPTIONS)
    params.update({k: coll[k] for k in collision.COACD_OPTIONS if k in coll})
    key = collision.hull_key(sha, **params)
    name = f"{sha[:16]}.convex.obj"
    candidates = [mesh_path.with_suffix(".convex.obj"), *(d / name for d in cache_dirs())]
    collision_file = next((p for p in candidates if collision.load_hulls(p, key) is not None), None)
    if collision_file is None:
        cache = writable_cache_dir() / name
        log.info("decomposing %s into convex hulls for the physics (once; cached in %s)", mesh_path.name, cache)
        # Decompose the repaired mesh in file units so the cached OBJ sits beside its mesh.
        file_mesh = simplify(mesh, DECOMPOSE_TRIANGLES) if len(mesh.faces) > DECOMPOSE_TRIANGLES else mesh.copy()
        file_mesh.apply_scale(1.0 / s)
        collision.cached_hulls(file_mesh.vertices, file_mesh.faces, key, candidates=[], cache_path=cache, **params)
        collision_file = cache
    pts, normals = sample_surface(mesh, n_points, seed)
    return ObjectModel(
        name=str(side.get("name", mesh_path.stem)),
        mesh=mesh,
        diameter=diameter,
        symmetries=scale_symmetries(symmetries, s),
        model_points=pts,
        model_normals=normals,
        collision_file=collision_file,
        scale=s,
        units_in=units,
        source_sha256=sha,
        **numbers,
        notes=notes,
        color=color,
        set=part_set,
        assemblies=scale_assemblies(assemblies, s),
        source_path=mesh_path,
    )


def simplify(mesh, n_triangles):
    """A copy of ``mesh`` decimated to about ``n_triangles`` (Open3D's quadric error decimation, deterministic).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    n_triangles : int

    Returns
    -------
    trimesh.Trimesh
        Same frame and units; duplicate and degenerate faces removed.
    """
    import open3d as o3d

    # Decimation collapses shared edges: a triangle soup (an STL as read) has none and came out torn.
    mesh = mesh.copy()
    mesh.merge_vertices()
    o3d_mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                         o3d.utility.Vector3iVector(mesh.faces))
    out = o3d_mesh.simplify_quadric_decimation(int(n_triangles))
    small = trimesh.Trimesh(np.asarray(out.vertices), np.asarray(out.triangles), process=True)
    small.update_faces(small.nondegenerate_faces())
    return small


def sample_surface(mesh, n_points, seed=0):
    """Model points sampled on a mesh's surface, area-uniform, with their faces' outward normals.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    n_points : int
    seed : int

    Returns
    -------
    points, normals : (n_points, 3) float32
        In the mesh's frame and units; unit normals.
    """
    pts, face_idx = trimesh.sample.sample_surface(mesh, n_points, seed=seed)
    return pts.astype(np.float32), mesh.face_normals[face_idx].astype(np.float32)


# Distances computed per block in _diameter: about 32 MB of float64, whatever the mesh.
_DIAMETER_BLOCK = 1 << 22
# Above this many hull vertices the all-pairs search takes minutes (a finely tessellated sphere
# has every vertex on its hull); the diameter is then bounded through directions instead.
_EXACT_HULL_VERTICES = 20_000
_DIRECTIONS = 2000


def _diameter(vertices, path):
    """Largest vertex-to-vertex distance; a flat mesh (no volume) is refused.

    The farthest pair of a point set lies on its convex hull, so only the hull's vertices
    are searched, in blocks of bounded memory: exact, also for meshes of millions of
    triangles (all vertex pairs would need hundreds of GB). A hull of more than
    ``_EXACT_HULL_VERTICES`` vertices gets :func:`_diameter_by_directions` instead.
    """
    v = np.asarray(vertices, dtype=float)
    try:
        v = v[ConvexHull(v).vertices]
    except QhullError:  # fewer than 4 points off one plane: pybullet cannot give it mass either
        raise UsageError(f"mesh {path}: flat (all vertices in one plane); a part must enclose a volume") from None
    if len(v) > _EXACT_HULL_VERTICES:
        d, rel = _diameter_by_directions(v)
        log.info("mesh %s: %d hull vertices; diameter %.6g found through %d directions (within %.2g %%)",
                 Path(path).name, len(v), d, _DIRECTIONS, rel * 100)
        return d
    step = max(1, _DIAMETER_BLOCK // len(v))
    return float(max(cdist(v[i:i + step], v).max() for i in range(0, len(v), step)))


def _diameter_by_directions(v, n=_DIRECTIONS):
    """The diameter of points ``v`` (n, 3) to within a guaranteed relative error, in O(n) memory and time.

    The farthest pair's direction is within the covering angle a of ``n`` directions spread
    over a half sphere, so the widest extent along them is at least D cos(a), and the best
    pair found (the extremes, improved by farthest-point steps, all real point pairs) is
    between that and D.

    Returns
    -------
    d : float
        A distance between two points of ``v``, at most the diameter D.
    rel : float
        ``1 / cos(a) - 1``: D <= d (1 + rel).
    """
    i = np.arange(n) + 0.5
    z = i / n  # a Fibonacci lattice on the upper half sphere
    r = np.sqrt(1 - z ** 2)
    phi = i * np.pi * (3 - np.sqrt(5))
    dirs = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    lo, hi, width = (np.empty(n, int), np.empty(n, int), np.empty(n))
    step = max(1, _DIAMETER_BLOCK // len(v))
    for k in range(0, n, step):
        proj = dirs[k:k + step] @ v.T  # rows contiguous: arg-reductions along them are fast
        a, b = proj.argmin(axis=1), proj.argmax(axis=1)
        lo[k:k + step], hi[k:k + step] = a, b
        rows = np.arange(len(a))
        width[k:k + step] = proj[rows, b] - proj[rows, a]
    best = 0.0
    for k in np.argsort(width)[-20:]:
        a, b = lo[k], hi[k]
        for _ in range(5):  # farthest-point steps: a pair that is farthest from each other
            c = int(np.argmax(np.sum((v - v[b]) ** 2, axis=1)))
            if c == a:
                break
            a, b = b, c
        best = max(best, float(np.linalg.norm(v[a] - v[b])))
    # Covering angle of the lattice: its spacing is sqrt(2 pi / n) on the half sphere; the
    # farthest a direction can be from its nearest lattice point is below that spacing.
    cover = np.sqrt(2 * np.pi / n)
    return best, 1 / np.cos(cover) - 1
