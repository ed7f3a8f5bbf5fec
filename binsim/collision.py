"""Convex decomposition of meshes into pybullet collision hulls: CoACD in a child process with fallbacks, cached on disk.

A cache file is a Wavefront OBJ with one ``o hull_<i>`` object per convex
hull, triangulated, so MeshLab/CloudCompare open it and pybullet loads it
directly as a compound of hulls (``createCollisionShape(GEOM_MESH,
fileName=..., meshScale=...)`` makes one convex hull per object). Its first
line is ``# binsim-convex key=<key> hulls=<n> method=<method>`` (files
written before methods were recorded have no ``method`` and are CoACD's).

Hulls are stored in the units of the vertices that were decomposed. The
shipped ``cad/<part>.convex.obj`` are in the mesh file's units (mm), so a
loader passes the mesh as read from the file, before any unit scaling, and
scales the hulls afterwards.

The key is ``hull_key(file_sha256, threshold, max_hulls, seed, **options)``:
the sha256 hex digest of the mesh FILE bytes followed by the decomposition
settings, e.g.::

    <sha256>:coacd:threshold=0.05:max_hulls=12:seed=0

so editing the mesh or changing a setting invalidates the cache. CoACD
options (`COACD_OPTIONS`) appear in the key only when they differ from
CoACD's defaults, so the keys of the shipped decompositions, made with those
defaults, stay as they are. To find a shipped decomposition, pass the
``collision`` settings of the part's sidecar both to `hull_key` and to
`cached_hulls`::

    settings = info["collision"]
    key = hull_key(hashlib.sha256(stl_bytes).hexdigest(), **settings)
    hulls = cached_hulls(vertices_mm, faces, key,
                         candidates=[Path("cad/conrod.convex.obj")],
                         cache_path=cache_dir / "conrod.convex.obj", **settings)

CoACD is native code that some meshes crash (a C++ assertion aborts the
process), so `decompose` runs it in a child process (``python -m
binsim.collision JOB OUT``) with a timeout. When the child fails, the next
method of this list is tried, and one warning line says which was used and
why:

1. CoACD with ``preprocess_mode="auto"`` (its manifold check, then remeshing
   if the mesh is not manifold);
2. after a crash, CoACD with ``"off"`` (no check, no remeshing: the
   cheapest), then ``"on"`` (remeshing, slow: minutes on a small but
   degenerate mesh); a timeout skips the other CoACD runs, which would be
   as slow;
3. pybullet's V-HACD, in a child process too;
4. the convex hulls of the mesh's connected bodies that have volume (if
   there are at least two);
5. the convex hull of all vertices.

A fallback's hulls are cached under the same key, since they are what
these settings give for this mesh (a crash repeats), with the method in the
header. Loading a cache of a coarse method (4 or 5) warns again each time,
so the failure is not hidden: delete the file to decompose again.
"""

import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from .errors import UsageError

log = logging.getLogger("binsim")

_MAGIC = "# binsim-convex"
# CoACD settings a caller may set besides threshold, max_hulls and seed, with CoACD's defaults.
COACD_OPTIONS = {"resolution": 2000, "preprocess_resolution": 50, "mcts_iterations": 150, "mcts_nodes": 20,
                 "mcts_max_depth": 3}
# CoACD options for meshes without a shipped decomposition: the baseline's hull quality in a quarter to a
# half of its time (docs/collision.md).
USER_OPTIONS = {"mcts_iterations": 60}
# Seconds a child decomposition may run before it is killed and the next method is tried.
TIMEOUT = 600.0
# Seconds between progress log lines when stderr is not a terminal.
LOG_EVERY = 10.0
# Methods whose cached hulls warn on every load: they fill the part's concavities.
COARSE = ("components", "convex-hull")


def hull_key(file_sha256, threshold, max_hulls, seed=0, **options):
    """
    Cache key of a decomposition.

    Parameters
    ----------
    file_sha256 : str
      sha256 hex digest of the mesh file's bytes.
    threshold : float
      CoACD concavity threshold.
    max_hulls : int
      Maximum number of hulls (-1: no limit).
    seed : int
      CoACD random seed.
    **options
      CoACD settings of `COACD_OPTIONS` (integers).

    Returns
    -------
    key : str
      ``"<file_sha256>:coacd:threshold=<t>:max_hulls=<m>:seed=<s>"``, with
      `threshold` written as ``repr(float(threshold))``, followed by
      ``":<name>=<value>"`` for each option that differs from CoACD's
      default, in alphabetical order.
    """
    key = f"{file_sha256}:coacd:threshold={float(threshold)!r}:max_hulls={int(max_hulls)}:seed={int(seed)}"
    for name, value in sorted(_options(options).items()):
        if value != COACD_OPTIONS[name]:
            key += f":{name}={value}"
    return key


def _options(options):
    """CoACD options as ints, refusing unknown names."""
    unknown = set(options) - set(COACD_OPTIONS)
    if unknown:
        raise TypeError(f"unknown CoACD options {sorted(unknown)}; known: {sorted(COACD_OPTIONS)}")
    return {name: int(value) for name, value in options.items()}


def decompose(vertices, faces, *, threshold=0.05, max_hulls=16, seed=0, timeout=TIMEOUT, with_method=False,
              **options):
    """
    Approximate convex decomposition of a mesh, CoACD first, never crashing the caller.

    CoACD runs in a child process; if it dies, times out or returns nothing,
    the fallbacks of the module notes are tried in order, with one warning
    line on the ``binsim`` logger naming the method used and why. While a
    child runs, an elapsed-time ticker goes to stderr if it is a terminal,
    else an INFO log line every `LOG_EVERY` seconds.

    Parameters
    ----------
    vertices : (n, 3) float
      Mesh vertices, any units; need not be watertight (CoACD's
      preprocessing remeshes non-manifold input).
    faces : (m, 3) int
      Triangles indexing `vertices`.
    threshold : float
      Concavity threshold, relative to the mesh's size: lower gives more,
      tighter hulls.
    max_hulls : int
      Merge down to at most this many hulls (-1: no limit).
    seed : int
      CoACD random seed: the same mesh and settings give the same hulls.
    timeout : float
      Seconds each child process may run.
    with_method : bool
      Also return the method that made the hulls.
    **options
      CoACD settings of `COACD_OPTIONS`.

    Returns
    -------
    hulls : list of (k, 3) float64
      Vertices of each convex hull, in the units of `vertices`; each spans
      a volume.
    method : str
      Only with `with_method`: ``"coacd"`` or the fallback used (see
      `save_hulls`).

    Raises
    ------
    UsageError
      If the mesh is flat, so that no method gives a hull with volume.
    """
    hulls, method, why = _decompose(vertices, faces, threshold, max_hulls, seed, timeout, _options(options))
    if why:
        log.warning("convex decomposition: %s; using %s", why, _DESCRIPTION[method])
    return (hulls, method) if with_method else hulls


_DESCRIPTION = {
    "coacd": "CoACD",
    "coacd-preprocess-off": "CoACD without its manifold check (preprocess_mode=off)",
    "coacd-preprocess-on": "CoACD with remeshing (preprocess_mode=on)",
    "vhacd": "pybullet's V-HACD",
    "components": "the convex hulls of the mesh's connected bodies",
    "convex-hull": "the single convex hull",
}


def _decompose(vertices, faces, threshold, max_hulls, seed, timeout, options):
    """(hulls, method, why): hulls and the `_DESCRIPTION` key of the method, why = '' when CoACD worked."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int32)
    coacd_args = dict(threshold=float(threshold), max_convex_hull=int(max_hulls), seed=int(seed), **options)
    failures = []
    for mode in ["auto", "off", "on"]:
        method = "coacd" if mode == "auto" else f"coacd-preprocess-{mode}"
        label = "CoACD" if mode == "auto" else f"CoACD preprocess_mode={mode}"
        hulls, failure = _in_child("coacd", vertices, faces, dict(coacd_args, preprocess_mode=mode), timeout, label)
        if hulls:
            return hulls, method, "; ".join(failures)
        failures.append(f"{label} {failure}")
        if failure.startswith("timed out"):
            break
    hulls, failure = _in_child("vhacd", vertices, faces, {}, timeout, "V-HACD")
    if hulls:
        return hulls, "vhacd", "; ".join(failures)
    failures.append(f"V-HACD {failure}")
    bodies = trimesh.Trimesh(vertices, faces).split(only_watertight=False)  # merged vertices connect a soup
    hulls = [h for h in (_hull(body.vertices) for body in bodies) if h is not None]
    if len(hulls) >= 2:
        return hulls, "components", "; ".join(failures)
    hull = _hull(vertices)
    if hull is None:
        raise UsageError(f"mesh is flat ({len(faces)} triangles in a plane): no convex hull with volume for the physics")
    return [hull], "convex-hull", "; ".join(failures)


def _hull(points):
    """(k, 3) float64 vertices of the convex hull of points, or None if it has no volume."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) < 4:
        return None
    size = np.ptp(points, axis=0).max()
    try:
        hull = ConvexHull(points)
    except QhullError:  # all points in a plane
        return None
    if hull.volume <= 1e-12 * size**3:
        return None
    return points[hull.vertices]


def _in_child(method, vertices, faces, options, timeout, label):
    """
    Run one decomposition in a child process.

    Returns
    -------
    hulls : list of (k, 3) float64
      Hulls with volume; empty if the child failed.
    failure : str
      One line saying how it failed (``"crashed (SIGABRT: <its last stderr line>)"``,
      ``"timed out after 600 s"``, ``"returned no hulls"``), '' on success.
    """
    with tempfile.TemporaryDirectory(prefix="binsim-convex-") as tmp:
        job, out, err = Path(tmp, "job.npz"), Path(tmp, "out.npz"), Path(tmp, "stderr.txt")
        np.savez(job, vertices=vertices, faces=faces, method=method, options=json.dumps(options))
        env = dict(os.environ)
        # the package's folder first, so the child imports this very binsim, installed or not
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(__file__).resolve().parents[1]),
                                                          env.get("PYTHONPATH")]))
        with open(err, "wb") as stderr:
            proc = subprocess.Popen([sys.executable, "-m", "binsim.collision", str(job), str(out)],
                                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=stderr, env=env)
            finished = _wait(proc, timeout, label)
        if not finished:
            return [], f"timed out after {timeout:g} s"
        if proc.returncode != 0:
            return [], f"crashed ({_exit_name(proc.returncode)}: {_last_line(err)})"
        if not out.exists():
            return [], "wrote no hulls"
        with np.load(out) as data:
            hulls = [h for h in (_hull(data[name]) for name in sorted(data.files, key=int)) if h is not None]
    return hulls, "" if hulls else "returned no hulls"


def _wait(proc, timeout, label):
    """Wait for a child, showing progress; kill it after `timeout` s. True if it ended by itself."""
    tty = sys.stderr.isatty()
    start = time.monotonic()
    logged = 0.0
    try:
        while True:
            elapsed = time.monotonic() - start
            if elapsed >= timeout:
                return False
            try:
                proc.wait(timeout=min(1.0, timeout - elapsed))
                return True
            except subprocess.TimeoutExpired:
                elapsed = time.monotonic() - start
            if tty:
                sys.stderr.write(f"\rbinsim: convex decomposition ({label}): {elapsed:.0f} s")
                sys.stderr.flush()
            elif elapsed >= logged + LOG_EVERY:
                logged = elapsed
                log.info("convex decomposition (%s): %.0f s", label, elapsed)
    finally:
        if proc.poll() is None:  # timed out, or the parent was interrupted
            proc.kill()
            proc.wait()
        if tty and time.monotonic() - start >= 1.0:
            sys.stderr.write("\r\033[K")  # clear the ticker's line
            sys.stderr.flush()


def _exit_name(returncode):
    """'SIGABRT' for a child killed by a signal, 'exit code 1' for one that exited."""
    if returncode < 0:
        try:
            return signal.Signals(-returncode).name
        except ValueError:
            return f"signal {-returncode}"
    return f"exit code {returncode}"


def _last_line(path, limit=200):
    """The last non-empty line of a text file, whitespace collapsed, at most `limit` characters."""
    lines = [" ".join(line.split()) for line in Path(path).read_text(errors="replace").splitlines()]
    lines = [line for line in lines if line]
    if not lines:
        return "no message"
    line = lines[-1]
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _coacd(vertices, faces, **kwargs):
    """list of (k, 3) float64: CoACD's hulls (run in the child)."""
    # Only the child loads CoACD: loaded before pybullet, its library breaks pybullet.vhacd (shared symbols).
    import coacd

    coacd.set_log_level("error")  # its default logs every step
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), **kwargs)
    return [np.asarray(v, dtype=np.float64) for v, f in parts if len(f) >= 4]  # fewer faces enclose no volume


def _vhacd(vertices, faces):
    """list of (k, 3) float64: pybullet V-HACD's hulls with its default settings (run in the child)."""
    import pybullet  # here, so that the CoACD child never loads it

    with tempfile.TemporaryDirectory(prefix="binsim-vhacd-") as tmp:
        source, result = Path(tmp, "in.obj"), Path(tmp, "out.obj")
        trimesh.Trimesh(vertices, faces, process=False).export(source)
        pybullet.vhacd(str(source), str(result), str(Path(tmp, "log.txt")))
        return _obj_objects(result.read_text())


def _obj_objects(text):
    """list of (k, 3) float64: vertices of each ``o`` object of OBJ text."""
    hulls = []
    for line in text.splitlines():
        if line.startswith("o "):
            hulls.append([])
        elif line.startswith("v ") and hulls:
            hulls[-1].append(line.split()[1:4])
    return [np.array(points, dtype=np.float64) for points in hulls]


def _outward_faces(points):
    """(m, 3) int triangles of the convex hull of points, wound outwards."""
    hull = ConvexHull(points)
    faces = hull.simplices.copy()
    # qhull facet normals point outwards; flip triangles whose winding disagrees
    a, b, c = (points[faces[:, i]] for i in range(3))
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    return faces


def save_hulls(path, hulls, key, method="coacd"):
    """
    Write hulls to an OBJ cache file atomically.

    Parameters
    ----------
    path : str or Path
      Destination; its directory is created if missing.
    hulls : list of (k, 3) float
      Convex hull vertices.
    key : str
      Cache key written in the first line (see `hull_key`); must not
      contain whitespace.
    method : str
      What made the hulls: ``"coacd"`` or a fallback of the module notes
      (``"coacd-preprocess-off"``, ``"coacd-preprocess-on"``, ``"vhacd"``,
      ``"components"``, ``"convex-hull"``).
    """
    path = Path(path)
    lines = [f"{_MAGIC} key={key} hulls={len(hulls)} method={method}"]
    offset = 1
    for i, points in enumerate(hulls):
        points = np.asarray(points, dtype=np.float64)
        lines.append(f"o hull_{i}")
        lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in points]
        lines += [f"f {a} {b} {c}" for a, b, c in _outward_faces(points) + offset]
        offset += len(points)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as file:
            file.write("\n".join(lines) + "\n")
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def load_hulls(path, key):
    """
    Read hulls from an OBJ cache file; warn if a coarse fallback made them.

    Parameters
    ----------
    path : str or Path
      Cache file written by `save_hulls`.
    key : str
      Expected cache key.

    Returns
    -------
    hulls : list of (k, 3) float64 or None
      The hull vertices, or None if the file is missing or was written
      for another key.
    """
    hulls, method = _read(path, key)
    if method in COARSE:
        log.warning("convex hulls in %s are %s, as CoACD failed on this mesh; delete the file to decompose again",
                    path, _DESCRIPTION[method])
    return hulls


def _read(path, key):
    """(hulls, method) of a cache file, (None, None) if it is missing or for another key."""
    try:
        with open(path) as file:
            text = file.read()
    except (FileNotFoundError, NotADirectoryError):  # a missing file, or a folder that cannot exist
        return None, None
    header, _, body = text.partition("\n")
    fields = header.split()
    if not (header.startswith(_MAGIC + " ") and f"key={key}" in fields):
        return None, None
    method = next((f.partition("=")[2] for f in fields if f.startswith("method=")), "coacd")
    return _obj_objects(body), method


def cached_hulls(vertices, faces, key, *, candidates, cache_path, **decompose_kwargs):
    """
    Convex hulls of a mesh from the first matching cache file, else decomposed and cached.

    Parameters
    ----------
    vertices : (n, 3) float
      Mesh vertices, in the units the hulls should have (see module notes).
    faces : (m, 3) int
      Triangles indexing `vertices`.
    key : str
      Cache key, see `hull_key`; the caller builds it from the same
      settings it passes in `decompose_kwargs`.
    candidates : sequence of str or Path
      Cache files to try in order (e.g. the shipped one next to the mesh);
      `cache_path` is tried after them.
    cache_path : str or Path
      Where a fresh decomposition is written.
    **decompose_kwargs
      `threshold`, `max_hulls`, `seed`, `timeout` and CoACD options for
      `decompose`.

    Returns
    -------
    hulls : list of (k, 3) float64
      Convex hull vertices, as stored in the cache file.
    """
    for path in [*candidates, cache_path]:
        hulls = load_hulls(path, key)
        if hulls is not None:
            return hulls
    hulls, method = decompose(vertices, faces, with_method=True, **decompose_kwargs)
    try:
        save_hulls(cache_path, hulls, key, method)
    except OSError as err:
        log.warning("could not write hull cache %s: %s", cache_path, err)
        return hulls
    # return what the cache holds, so fresh and cached calls give identical arrays
    return _read(cache_path, key)[0]


def _child_main(argv):
    """``python -m binsim.collision JOB OUT``: decompose the mesh of JOB (.npz), write the hulls to OUT (.npz)."""
    job, out = argv
    with np.load(job) as data:
        vertices, faces = data["vertices"], data["faces"]
        method, options = str(data["method"]), json.loads(str(data["options"]))
    hulls = _coacd(vertices, faces, **options) if method == "coacd" else _vhacd(vertices, faces)
    np.savez(out, **{str(i): h for i, h in enumerate(hulls)})


if __name__ == "__main__":
    _child_main(sys.argv[1:])
