"""The HDF5 dataset file: the one module that knows its layout (docs/format.md), and :func:`open` for any dataset.

Writing is crash safe. Each finished scene goes to its own shard file in
``<out>.parts/`` (written to a temporary name, then renamed), and the dataset is
assembled from the shards into a temporary file that is renamed over ``<out>``
at the end. A killed run leaves either no dataset or a complete one, plus the
shards, from which ``resume`` carries on; only the same run (same fingerprint)
is continued. One writer at a time holds ``<out>.lock`` (docs/reliability.md).
"""

import contextlib
import datetime
import fcntl
import functools
import hashlib
import io
import json
import os
import re
import shutil
import socket
from importlib import metadata
from pathlib import Path

import h5py
import hdf5plugin  # registers the zstd filter with HDF5; plain h5py reads format 2 after this import
import numpy as np
import yaml

from . import __version__
from .errors import UsageError
from .reader import CLOUD, Reader, Scene, StoredObject
from .units import file_sha256

FORMAT = "binsim-dataset"
FORMAT_VERSION = 3
# Version 1 stored the cloud (points, pixel); version 2 derives it from depth; version 3 holds frames
# (states of a changing scene) and captures (noisy shots of a state) below each scene.
READS = (1, 2, 3)
# Byte shuffle + zstd level 1, one chunk per array: measured in docs/format.md (benchmarks/bench_format.py),
# the smallest files within the write and read budgets; gzip is as small but about 5x slower to write.
_COMPRESSED = dict(shuffle=True, **hdf5plugin.Zstd(clevel=1))
_SCENE_ARRAYS = ("depth", "instance", "K", "T_world_camera", "gt_T_camera_object", "gt_T_world_object",
                 "visib_fract", "px_visib", "px_all")
_OPTIONAL_ARRAYS = ("depth_clean", "normals")
# Version 3: what a state shares (frame group) and what each noisy shot of it has (capture group).
_FRAME_ARRAYS = ("K", "T_world_camera", "depth_clean", "gt_id", "gt_T_camera_object", "gt_T_world_object", "px_all",
                 "K_rgb", "T_camera_rgb")
_CAPTURE_ARRAYS = ("depth", "instance", "px_visib", "visib_fract", "rgb", "normals")
_POSES = ("T_world_camera", "gt_T_camera_object", "gt_T_world_object")
# Scene attributes that belong to one frame (the settle after its change), not to the whole sequence.
_FRAME_ATTRS = ("settle_steps", "settled", "n_dropped")
_PACKAGES = ("numpy", "scipy", "h5py", "trimesh", "open3d", "pybullet", "coacd", "manifold3d", "hdf5plugin")


def scene_name(index):
    return f"{index:06d}"


def package_versions(names=_PACKAGES):
    """Versions of installed packages (by default those that shape the data), by name."""
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def cpu_kernels():
    """The BLAS kernels and numpy SIMD targets this process computes with: a pile is chaotic, so
    they shape it as much as the versions do (docs/reliability.md, "Determinism across machines").

    Returns
    -------
    dict
        ``blas``: ``"<library> <version> <kernels>"`` of each BLAS loaded (threadpoolctl);
        ``numpy_simd``: the dispatch targets numpy uses.
    """
    from threadpoolctl import threadpool_info

    blas = sorted({f"{i['internal_api']} {i['version']} {i.get('architecture', '?')}"
                   for i in threadpool_info() if i["user_api"] == "blas"})
    try:  # numpy prints these (show_runtime) but lists them only privately
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        simd = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    except ImportError:
        simd = ["unknown"]
    return {"blas": blas, "numpy_simd": simd}


def config_digest(config):
    """Stable hash of a resolved config, stored as ``config_digest``; resume compares the run's ``fingerprint``."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()


def run_record(config, models, n_scenes):
    """What defines a run, as JSON data: two runs with equal records make the same scenes.

    Parameters
    ----------
    config : dict
        Resolved config (seed and ``objects`` included).
    models : list of ObjectModel
    n_scenes : int

    Returns
    -------
    dict
        ``format_version``, ``scenes``, ``config`` and per part what shapes its scenes
        (mesh digest, units, physics and surface properties, symmetries).
    """
    parts = {m.name: dict(source_sha256=m.source_sha256, units_in=m.units_in, scale=m.scale, density=m.density,
                          friction=m.friction, max_count=m.max_count, reflectance=m.reflectance,
                          specular=m.specular, symmetries=m.symmetries) for m in models}
    return json.loads(json.dumps(dict(format_version=FORMAT_VERSION, scenes=n_scenes, config=config, parts=parts)))


def _fingerprint(record):
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def _flat(data, prefix=""):
    if not isinstance(data, dict):
        return {prefix[:-1]: data}
    return {k: v for key, value in data.items() for k, v in _flat(value, f"{prefix}{key}.").items()}


def _differences(stored, wanted, limit=3):
    """``field = <stored> there, <wanted> here`` for the first fields where two run records differ."""
    a, b = _flat(stored), _flat(wanted)
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    # "config.seed" is what the user set as --seed; the other sections keep their prefix.
    shown = [f"{k.removeprefix('config.')} = {a.get(k)!r} there, {b.get(k)!r} here" for k in keys[:limit]]
    return "; ".join(shown) + (f" (and {len(keys) - limit} more)" if len(keys) > limit else "")


# HDF5 reports a failed write as RuntimeError or OSError, naming errno only in its message text.
_HDF5_ERRNO = re.compile(r"errno = (\d+), error message = '([^']*)'")


class WriteError(OSError):
    """A file could not be written (disk full, quota, file size limit): one line naming the path."""


def _write_error(err, path):
    """``err`` (an OSError, or HDF5's RuntimeError about a failed write) as a :class:`WriteError` naming ``path``."""
    code, why = getattr(err, "errno", None), getattr(err, "strerror", None)
    if m := _HDF5_ERRNO.search(str(err)):  # h5py's strerror is its whole message
        code, why = int(m.group(1)), m.group(2)
    if why is None:
        return None
    return WriteError(code, why, str(path))


@contextlib.contextmanager
def _writing(path):
    """Turn a failed write inside the block into a :class:`WriteError` naming ``path`` (else re-raise)."""
    try:
        yield
    except (OSError, RuntimeError) as err:
        if isinstance(err, WriteError) or (named := _write_error(err, path)) is None:
            raise
        raise named from None


def _atomic(path, write):
    """Make ``path`` by ``write(temporary path)``, then rename it into place; a failed write names ``path``."""
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    try:
        with _writing(path):
            write(tmp)
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _atomic_h5(path, fill):
    """Write the HDF5 file ``path`` by ``fill(h5py.File)`` under a temporary name, then rename it."""
    def write(tmp):
        with h5py.File(tmp, "w") as f:
            fill(f)
    _atomic(path, write)


def _atomic_bytes(path, data):
    """Write ``data`` to ``path`` under a temporary name, then rename it.

    Small HDF5 files (shards, the run's meta file) are made in memory and written
    this way: HDF5 can crash the process when a write to a file fails (disk full).
    """
    _atomic(path, lambda tmp: tmp.write_bytes(data))


def _h5_bytes(fill):
    """The bytes of an HDF5 file made in memory by ``fill(h5py.File)``."""
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        fill(f)
    return buf.getvalue()


def shard_bytes(frames):
    """One scene (all its frames and captures) as the bytes of its shard file: workers compress, the writer stores.

    Parameters
    ----------
    frames : list of Scene, or Scene
        The scene's frames in (frame, capture) order, all of one ``scene_id``; a single
        Scene is a one-frame scene.

    Returns
    -------
    bytes
        An HDF5 file holding ``/scenes/<scene_id>``.
    """
    frames = [frames] if isinstance(frames, Scene) else list(frames)
    return _h5_bytes(lambda f: _write_scene(f.create_group("scenes"), frames))


def scenes_from_shard(data):
    """The frames (list of :class:`Scene`, in (frame, capture) order) held by the bytes of :func:`shard_bytes`."""
    with h5py.File(io.BytesIO(data), "r") as f:
        (name,) = f["scenes"]
        g = f["scenes"][name]
        return [_read_frame(g, k, c) for k, c in _frame_keys(g)]


def _names(strings):
    return [s.decode() if isinstance(s, bytes) else s for s in strings]


def _read_flat(g):
    """A version-1 or -2 scene group: one frame, one capture."""
    # CLOUD: the points and pixels version-1 files store; version 2 derives them on access.
    arrays = {name: g[name][()] for name in _SCENE_ARRAYS + _OPTIONAL_ARRAYS + CLOUD if name in g}
    index = int(g.name.rsplit("/", 1)[1])
    return Scene(**arrays, gt_object=_names(g["gt_object"][()]), attrs=dict(g.attrs), index=index, scene_id=index)


def _frame_keys(g):
    """(frame, capture) of every frame of a version-3 scene group, in order."""
    return [(k, c) for k in range(int(g.attrs["n_frames"])) for c in range(int(g.attrs["n_captures"]))]


def _read_frame(g, k, c):
    """Capture ``c`` of frame ``k`` of a version-3 scene group, as a Scene."""
    fg = g["frames"][f"{k:03d}"]
    cg = fg["captures"][f"{c:02d}"]
    arrays = {name: fg[name][()] for name in _FRAME_ARRAYS if name in fg}
    arrays.update({name: cg[name][()] for name in _CAPTURE_ARRAYS if name in cg})
    attrs = {key: v for key, v in g.attrs.items() if key not in ("n_frames", "n_captures")}
    attrs.update({key: fg.attrs[key] for key in _FRAME_ATTRS if key in fg.attrs})
    change = json.loads(fg.attrs["change"]) if fg.attrs.get("change") else None
    index = int(g.name.rsplit("/", 1)[1])
    return Scene(**arrays, gt_object=_names(fg["gt_object"][()]), attrs=attrs, scene_id=index, frame=k, capture=c,
                 change=change)


def _store(group, name, value):
    """Write one array: an image or mesh compressed in one chunk (it is read whole), others plain."""
    value = np.asarray(value)
    big = value.ndim >= 2 and value.size > 64
    group.create_dataset(name, data=value, **(dict(chunks=value.shape, **_COMPRESSED) if big else {}))


def _write_object(group, model):
    g = group.create_group(model.name)
    _store(g, "mesh_vertices", np.asarray(model.mesh.vertices, np.float64))
    _store(g, "mesh_faces", np.asarray(model.mesh.faces, np.int32))
    _store(g, "model_points", model.model_points.astype(np.float32))
    _store(g, "model_normals", model.model_normals.astype(np.float32))
    g.attrs.update(diameter=model.diameter, units_in=model.units_in,
                   symmetries=json.dumps(model.symmetries), source_sha256=model.source_sha256)


def _write_scene(group, frames):
    first = frames[0]
    g = group.create_group(scene_name(first.scene_id))
    n_frames, n_captures = max(s.frame for s in frames) + 1, max(s.capture for s in frames) + 1
    if [(s.frame, s.capture) for s in frames] != [(k, c) for k in range(n_frames) for c in range(n_captures)]:
        raise ValueError(f"scene {first.scene_id}: frames must come in (frame, capture) order, every capture of each")
    g.attrs.update({k: v for k, v in first.attrs.items() if k not in _FRAME_ATTRS})
    g.attrs.update(n_frames=n_frames, n_captures=n_captures)
    frames_group = g.create_group("frames")
    for s in frames:
        if s.capture == 0:
            fg = frames_group.create_group(f"{s.frame:03d}")
            for name in _FRAME_ARRAYS:
                value = s.ids.astype(np.int32) if name == "gt_id" else getattr(s, name)
                if value is not None:
                    _store(fg, name, value)
            fg.create_dataset("gt_object", data=np.array(s.gt_object, dtype=h5py.string_dtype()))
            fg.attrs.update({k: s.attrs[k] for k in _FRAME_ATTRS if k in s.attrs})
            fg.attrs["change"] = json.dumps(s.change) if s.change else ""
            captures = fg.create_group("captures")
        cg = captures.create_group(f"{s.capture:02d}")
        for name in _CAPTURE_ARRAYS:
            if getattr(s, name) is not None:
                _store(cg, name, getattr(s, name))


_TEMPORARY = re.compile(r"\.tmp\d+$")  # the suffix of _atomic_h5 and _atomic_bytes files


class DatasetWriter:
    """Writes scenes as crash-safe shards, then assembles the dataset file; one writer per path at a time.

    Use it as a context manager: it holds the lock ``<out>.lock`` (the owner's pid and host)
    until the block ends, however it ends. If the block fails before any scene was written,
    what this writer made (``<out>.parts``) is removed again, so a corrected rerun starts afresh.

    Parameters
    ----------
    path : path
        The dataset to make, e.g. ``datasets/conrod.h5``.
    config : dict
        Fully resolved config; stored as YAML.
    models : list of ObjectModel
    n_scenes : int
        Scenes of the run; with ``config`` and ``models`` its fingerprint (:func:`run_record`).
    resume : bool
        Continue the run whose shards exist (or accept the complete dataset of the same run);
        a different run is refused with the differing fields named. Otherwise such shards are an error.
    overwrite : bool
        Replace an existing dataset (and stale shards).

    Attributes
    ----------
    complete : bool
        ``path`` already holds this run, complete (``resume`` only): nothing to write.
    """

    def __init__(self, path, config, models, n_scenes, resume=False, overwrite=False):
        self.path = Path(path)
        if self.path.is_dir():  # also '' (the current directory): no name to put .parts and .lock beside
            raise UsageError(f"dataset path '{path}' is a directory: must be a file path, e.g. datasets/part.h5")
        self.parts = self.path.with_name(self.path.name + ".parts")
        self.lock = self.path.with_name(self.path.name + ".lock")
        self.config, self.n_scenes = config, n_scenes
        self.record = run_record(config, models, n_scenes)
        self.fingerprint = _fingerprint(self.record)
        self.complete, self._made_parts = False, False
        self._lock_fd = self._acquire()
        try:
            self._remove_temporaries()
            self._start(models, resume, overwrite)
        except BaseException:
            self.close(failed=True)
            raise

    def _acquire(self):
        """Take ``<out>.lock``: an exclusive ``flock``, which the kernel drops when its owner dies."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.lock, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = os.read(fd, 200).decode(errors="replace").split()
                os.close(fd)
                who = f"pid {owner[0]} on {owner[1]}" if len(owner) == 2 else "another process"
                raise UsageError(f"{self.path} is being written by {who} (lock {self.lock}); "
                                 "wait for that run to end") from None
            # The owner may have released and removed the file between our open and flock: lock the new one.
            try:
                if os.stat(self.lock).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        # A file left by a killed run (its pid gone) is stale: the kernel dropped its lock, so it was taken.
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
        return fd

    def _remove_temporaries(self):
        """Half-written files of a killed run (``<out>.tmpNNN``, shards in the making): only a writer makes them."""
        for folder, prefix in ((self.path.parent, self.path.name + ".tmp"), (self.parts, "")):
            for p in folder.iterdir() if folder.is_dir() else ():
                if p.name.startswith(prefix) and _TEMPORARY.search(p.name):
                    p.unlink()

    def _start(self, models, resume, overwrite):
        if overwrite and self.parts.exists():
            shutil.rmtree(self.parts)
        if self.path.exists() and not (overwrite or resume):
            raise UsageError(f"{self.path} exists; pass --overwrite to replace it")
        if self.parts.exists() and not resume:
            raise UsageError(f"{self.parts} holds an interrupted run; pass --resume to finish it "
                             "or --overwrite to start again")
        meta = self.parts / "meta.h5"
        if meta.exists():
            self._check_same_run(meta, self.parts)
        elif resume and self.path.exists():
            self._check_same_run(self.path, self.path)  # refused unless it is this run, complete
            self.complete = True
        else:
            self._made_parts = not self.parts.exists()
            self.parts.mkdir(exist_ok=True)
            _atomic_bytes(meta, _h5_bytes(lambda f: self._write_meta(f, models)))

    def _check_same_run(self, file, what):
        try:
            with h5py.File(file, "r") as f:
                attrs = dict(f.attrs)
        except OSError:
            raise UsageError(f"--resume: {what} is not a binsim dataset; --overwrite to replace it") from None
        if attrs.get("format_version") != FORMAT_VERSION:
            raise UsageError(f"--resume: {what} holds format_version {attrs.get('format_version')} "
                             f"scenes, this binsim writes {FORMAT_VERSION}; --overwrite to start again")
        if attrs.get("fingerprint") != self.fingerprint:
            stored = json.loads(attrs["run"]) if "run" in attrs else None
            why = _differences(stored, self.record) if stored else "made by an older binsim (no run record)"
            raise UsageError(f"--resume: {what} is another run: {why}; use the same options, "
                             "or --overwrite to start again")

    def _write_meta(self, f, models):
        f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, binsim_version=__version__,
                       created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                       seed=self.config["seed"], config=yaml.safe_dump(self.config, sort_keys=False),
                       config_digest=config_digest(self.config), n_scenes=self.n_scenes,
                       run=json.dumps(self.record), fingerprint=self.fingerprint,
                       versions=json.dumps(package_versions()), kernels=json.dumps(cpu_kernels()))
        objects = f.create_group("objects")
        for model in models:
            if model.name not in objects:
                _write_object(objects, model)

    def _shard(self, index):
        return self.parts / f"scene_{scene_name(index)}.h5"

    def done(self):
        """Indices of scenes already written (from an earlier, interrupted run)."""
        if self.complete:
            return list(range(self.n_scenes))
        return sorted(int(p.stem.split("_")[1]) for p in self.parts.glob("scene_*.h5"))

    def write(self, frames):
        """Store one scene (a Scene, or the list of its frames) durably."""
        first = frames if isinstance(frames, Scene) else frames[0]
        self.write_shard(first.scene_id, shard_bytes(frames))

    def write_shard(self, index, data):
        """Store the shard of scene ``index`` (bytes from :func:`shard_bytes`) durably."""
        _atomic_bytes(self._shard(index), data)

    def finish(self):
        """Assemble scenes ``0..n_scenes-1`` into the dataset file and remove the shards."""
        if self.complete:
            return
        missing = sorted(set(range(self.n_scenes)) - set(self.done()))
        if missing:
            raise RuntimeError(f"cannot finish {self.path}: scenes {missing[:5]} are not written")

        def fill(f):
            with h5py.File(self.parts / "meta.h5", "r") as meta:
                f.attrs.update(meta.attrs)
                meta.copy(meta["objects"], f, "objects")
            scenes = f.create_group("scenes")
            for i in range(self.n_scenes):
                with h5py.File(self._shard(i), "r") as shard:
                    shard.copy(shard["scenes"][scene_name(i)], scenes, scene_name(i))

        _atomic_h5(self.path, fill)
        shutil.rmtree(self.parts)

    def close(self, failed=False):
        """Release the lock; after a failed start (no scene written), remove the ``<out>.parts`` it made."""
        if self._lock_fd is None:
            return
        if failed and self._made_parts and self.parts.exists() and not self.done():
            shutil.rmtree(self.parts)
        self.lock.unlink(missing_ok=True)  # before the fd closes, so a waiter never locks a removed file
        os.close(self._lock_fd)
        self._lock_fd = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(failed=exc_type is not None)


class Dataset(Reader):
    """A binsim dataset file opened for reading (:class:`binsim.reader.Reader`); scenes are loaded one at a time.

    Use :func:`open`. ``attrs`` are the file's root attributes, ``config`` the resolved
    config it was made with; ``sha256()`` is the digest of the file's bytes.
    """

    def __init__(self, path):
        self.path = Path(path)
        try:
            self._f = h5py.File(self.path, "r")
        except FileNotFoundError:
            raise UsageError(f"dataset not found: {self.path}") from None
        except OSError:
            raise UsageError(f"{self.path} is not an HDF5 file") from None
        if self._f.attrs.get("format") != FORMAT:
            self._f.close()
            raise UsageError(f"{self.path} is not a binsim dataset (attribute format != {FORMAT!r})")
        version = self._f.attrs.get("format_version")
        if version not in READS:
            self._f.close()
            raise UsageError(f"{self.path}: format_version {version} is not supported "
                             f"(this binsim reads {', '.join(map(str, READS))})")
        self.attrs = dict(self._f.attrs)
        self.config = yaml.safe_load(self.attrs["config"])
        self._names = self._scene_names()
        self._frames = self._frame_index()
        self.objects = {name: _read_object(name, g) for name, g in self._f["objects"].items()}

    def _frame_index(self):
        """(scene group name, frame) of each index: capture 0 of every frame of every scene, checked finite."""
        out = []
        for name in self._names:
            g = self._f["scenes"][name]
            keys = [(None, g)] if "frames" not in g else [(k, g["frames"][f"{k:03d}"]) for k in
                                                          range(int(g.attrs["n_frames"]))]
            for k, fg in keys:  # the poses only: small arrays; NaN would reach scores and BOP files
                for key in _POSES:
                    if not np.isfinite(fg[key][()]).all():
                        self._f.close()
                        where = name if k is None else f"{name} frame {k}"
                        raise UsageError(f"{self.path}: scene {where}: {key} is not finite; the file is damaged")
                out.append((name, k))
        return out

    def _scene_names(self):
        """The scene groups 000000.. in order; a missing or unexpected group is an error, never renumbered."""
        for group in ("objects", "scenes"):
            if group not in self._f:
                self._f.close()
                raise UsageError(f"{self.path}: group /{group} is missing; the file is damaged")
        names = set(self._f["scenes"])
        # n_scenes is stored since the run record was; older files are checked for gaps only.
        n = int(self.attrs.get("n_scenes", len(names)))
        expected = [scene_name(i) for i in range(n)]
        missing, extra = [x for x in expected if x not in names], sorted(names - set(expected))
        if missing or extra:
            self._f.close()
            what = (f"scene group(s) {', '.join(missing[:5])} missing" if missing
                    else f"unexpected scene group(s) {', '.join(extra[:5])}")
            raise UsageError(f"{self.path}: {what} (/scenes must hold 000000..{n - 1:06d}, n_scenes = {n}); "
                             "the file is damaged")
        return expected

    def __len__(self):
        """Number of frames: one per scene in a single-frame dataset."""
        return len(self._frames)

    @property
    def n_scenes(self):
        """Number of scenes (sequences)."""
        return len(self._names)

    @functools.cached_property
    def n_captures(self):
        """Noisy captures of every frame (1 in files before version 3)."""
        g = self._f["scenes"][self._names[0]] if self._names else None
        return int(g.attrs.get("n_captures", 1)) if g is not None else 1

    @functools.cached_property
    def image_ids(self):
        """``(scene_id, im_id)`` of each index, as ``export-bop`` writes: ``im_id = frame * n_captures``."""
        return [(int(name), (k or 0) * self.n_captures) for name, k in self._frames]

    def sequences(self):
        """The indices of each scene's frames, in frame order: ``[[0, 1, 2], [3, 4, 5], ...]``."""
        out = {}
        for i, (name, _) in enumerate(self._frames):
            out.setdefault(name, []).append(i)
        return list(out.values())

    def capture(self, i, c):
        """Capture ``c`` (``0 <= c < n_captures``) of frame ``i``; ``data[i]`` is capture 0."""
        if not 0 <= c < self.n_captures:
            raise IndexError(f"capture {c} out of range 0..{self.n_captures - 1}")
        name, k = self._frames[self._checked(i)]
        if k is None:
            return self._scene(i)
        scene = _read_frame(self._f["scenes"][name], k, c)
        scene.index = i
        return scene

    def scene_bytes(self):
        """Stored (compressed) bytes per scene of each array, the mean over the scenes.

        Returns
        -------
        dict
            Array name -> bytes, largest first.
        """
        total = {}

        def add(key, item):
            if isinstance(item, h5py.Dataset):
                key = key.rsplit("/", 1)[-1]
                total[key] = total.get(key, 0) + item.id.get_storage_size()

        for name in self._names:
            self._f["scenes"][name].visititems(add)
        return {k: v / len(self) for k, v in sorted(total.items(), key=lambda kv: -kv[1])}

    def _scene(self, i):
        name, k = self._frames[i]
        g = self._f["scenes"][name]
        scene = _read_flat(g) if k is None else _read_frame(g, k, 0)
        scene.index = i
        return scene

    def ground_truth(self, i):
        """Scene ``i``'s ground truth (:meth:`binsim.reader.Reader.ground_truth`), read without its images."""
        name, k = self._frames[self._checked(i)]
        g = self._f["scenes"][name]
        fg, cg = (g, g) if k is None else (g["frames"][f"{k:03d}"], g["frames"][f"{k:03d}"]["captures"]["00"])
        ids = fg["gt_id"][()] if "gt_id" in fg else np.arange(len(fg["gt_object"]))
        return {"gt_object": _names(fg["gt_object"][()]), "gt_id": ids,
                "gt_T_camera_object": fg["gt_T_camera_object"][()], "visib_fract": cg["visib_fract"][()],
                "K": fg["K"][()], "image_size": cg["depth"].shape[::-1]}

    def sha256(self):
        """Hex SHA-256 of the file's bytes."""
        return file_sha256(self.path)

    def close(self):
        self._f.close()


def _read_object(name, g):
    return StoredObject(name=name, mesh_vertices=g["mesh_vertices"][()], mesh_faces=g["mesh_faces"][()],
                        model_points=g["model_points"][()], model_normals=g["model_normals"][()],
                        diameter=float(g.attrs["diameter"]), symmetries=json.loads(g.attrs["symmetries"]),
                        units_in=str(g.attrs["units_in"]), source_sha256=str(g.attrs["source_sha256"]))


def open(path):  # noqa: A001 - mirrors h5py.File / builtins.open for a dataset
    """Open a dataset for reading.

    Parameters
    ----------
    path : path
        A binsim dataset file (.h5), or a BOP dataset directory: its root (split
        ``test``, else the only one) or one of its split folders.

    Returns
    -------
    binsim.reader.Reader
        A :class:`Dataset`, or a :class:`binsim.bop_read.BopDataset` for a directory.
    """
    if Path(path).is_dir():
        from .bop_read import BopDataset  # here, not at the top: reading a .h5 file loads neither Open3D nor trimesh

        return BopDataset(path)
    return Dataset(path)
