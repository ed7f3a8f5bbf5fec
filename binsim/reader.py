"""The reader protocol: the scenes and parts every dataset reader returns, and the base both readers build on.

Two readers implement :class:`Reader`: :class:`binsim.dataset.Dataset` (binsim's
HDF5 file) and :class:`binsim.bop_read.BopDataset` (a BOP directory);
:func:`binsim.dataset.open` picks one by the path. This module imports neither,
so each reader depends only on it.
"""

import abc
import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .pinhole import Camera, backproject

CLOUD = ("points", "pixel")  # what backproject returns, in its order


class _Cloud:
    """``Scene.points`` / ``Scene.pixel``: as given, else back-projected from ``depth`` on first use.

    A dataclass field whose default is a descriptor hands ``__init__`` values to ``__set__``
    ("descriptor-typed fields" in the dataclasses docs), so ``Scene(..., points=p, pixel=q)``
    and ``dataclasses.replace(scene, points=p, pixel=q)`` (a cropped view) store them as given.
    """

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, scene, owner=None):
        if scene is None:
            return None  # the field's default: derived on read
        if scene.__dict__.get(self.name) is None:
            h, w = scene.depth.shape
            derived = backproject(scene.depth, Camera(scene.K, w, h, scene.T_world_camera))
            for name, value in zip(CLOUD, derived):
                if scene.__dict__.get(name) is None:
                    scene.__dict__[name] = value
        return scene.__dict__[self.name]

    def __set__(self, scene, value):
        scene.__dict__[self.name] = value


@dataclass
class Scene:
    """One shot of one pile. Shapes: H x W image, N valid points, K parts.

    Attributes
    ----------
    depth : (H, W) float32
        Z-depth as the sensor returned it, metres, 0 = no return.
    instance : (H, W) int16
        -1 = bin/background, k = ground-truth row k.
    K : (3, 3) float64
    T_world_camera : (4, 4) float64
    gt_object : (K,) str
    gt_T_camera_object, gt_T_world_object : (K, 4, 4) float64
    visib_fract : (K,) float32
    px_visib, px_all : (K,) int32
    attrs : dict
        seed, n_dropped, settle_steps, sensor (the preset name).
    normals : (N, 3) float32 or None
    depth_clean : (H, W) float32 or None
        The exact Z-depth of the first surface, before any sensor effect (None in older files).
    points : (N, 3) float32
        Valid pixels' points, camera frame, row-major pixel order: ``backproject(depth, K)``,
        computed on first access and kept (stored in version-1 files), unless given.
    pixel : (N,) int32
        Flat pixel index ``v * W + u`` of each point.
    rgb : (H', W', 3) uint8 or None
        The colour image (None in files without one); the depth camera's pixels unless
        ``K_rgb`` is set, then its own camera's, at ``T_camera_rgb`` in the depth camera frame.
    K_rgb : (3, 3) float64 or None
    T_camera_rgb : (4, 4) float64 or None
    gt_id : (K,) int32 or None
        Persistent instance id of each ground-truth row: the same part has the same id in
        every frame of a sequence, and a removed part's id is never reused (None: 0..K-1).
    scene_id, frame, capture : int
        The scene (sequence) this frame belongs to, its step (0 = the first drop) and which
        noisy capture of that state it is. A single-frame dataset has ``scene_id == index``,
        ``frame == capture == 0``.
    change : dict or None
        How this frame's state came from the previous frame's (``docs/format.md``):
        ``type`` (pick, assemble, none), ``part``, ``onto`` (ids, -1 for none), ``removed``
        (ids), ``T_world_part_before`` / ``T_world_part_after`` (16 floats, row-major, or
        None); None for a first frame.
    """

    depth: np.ndarray
    instance: np.ndarray
    K: np.ndarray
    T_world_camera: np.ndarray
    gt_object: list
    gt_T_camera_object: np.ndarray
    gt_T_world_object: np.ndarray
    visib_fract: np.ndarray
    px_visib: np.ndarray
    px_all: np.ndarray
    attrs: dict = field(default_factory=dict)
    normals: np.ndarray = None
    depth_clean: np.ndarray = None
    index: int = -1
    points: np.ndarray = _Cloud()
    pixel: np.ndarray = _Cloud()
    rgb: np.ndarray = None
    K_rgb: np.ndarray = None
    T_camera_rgb: np.ndarray = None
    gt_id: np.ndarray = None
    scene_id: int = -1
    frame: int = 0
    capture: int = 0
    change: dict = None

    @property
    def ids(self):
        """(K,) int: ``gt_id``, or the row numbers when the file has no persistent ids."""
        return np.arange(len(self.gt_object)) if self.gt_id is None else np.asarray(self.gt_id)


@dataclass
class StoredObject:
    """
    A part as stored in a dataset: enough to score and to fit estimators.

    ``diameter`` is BOP's (the largest vertex-to-vertex distance, metres);
    ``bbox_diagonal`` is the thesis' diam(M) (Lef 2019, eq. 2.6), which PPF's
    sampling steps are relative to.
    """

    name: str
    mesh_vertices: np.ndarray
    mesh_faces: np.ndarray
    model_points: np.ndarray
    model_normals: np.ndarray
    diameter: float
    symmetries: dict
    units_in: str
    source_sha256: str

    @classmethod
    def from_model(cls, model):
        """The part as a dataset would store it, from a loaded ``binsim.objects.ObjectModel`` (no file)."""
        return cls(name=model.name, mesh_vertices=np.asarray(model.mesh.vertices),
                   mesh_faces=np.asarray(model.mesh.faces), model_points=model.model_points,
                   model_normals=model.model_normals, diameter=model.diameter, symmetries=model.symmetries,
                   units_in=model.units_in, source_sha256=model.source_sha256)

    @property
    def bbox_diagonal(self):
        """Diagonal of the axis-aligned bounding box of the mesh in its own frame, metres."""
        v = np.asarray(self.mesh_vertices, dtype=np.float64)
        return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))

    @functools.cached_property
    def thickness(self):
        """Smallest extent of the mesh's minimum-volume oriented bounding box, metres (computed once)."""
        import trimesh

        return float(np.min(trimesh.bounds.oriented_bounds(np.asarray(self.mesh_vertices, dtype=np.float64))[1]))


def plain(x):
    """A value from HDF5 attributes or numpy as plain JSON data (arrays as lists, bytes and paths as str)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, bytes):
        return x.decode()
    if isinstance(x, Path):
        return str(x)
    return x


class Reader(abc.ABC):
    """A dataset opened for reading: its parts, its scenes one at a time, a digest of its content.

    Indexing (``data[i]``, ``0 <= i < len(data)``) and iteration yield :class:`Scene`
    objects in index order, ``scene.index == i``. A reader is a context manager.

    An implementation sets ``path``, ``objects``, ``config`` and ``attrs`` in ``__init__``
    and defines ``__len__``, :meth:`_scene` and :meth:`sha256`; it assigns ``obj_ids`` and
    ``image_ids`` when its format carries its own ids, and overrides :meth:`close` when
    it holds files open.

    Attributes
    ----------
    path : Path
        What was opened.
    objects : dict
        ``{name: StoredObject}``, metres.
    config : dict
        The resolved scene config the scenes were made with; ``{}`` when unknown (no bin to crop).
    attrs : dict
        Dataset attributes (``format``, ``seed``, ``binsim_version``, ... as the format has them).
    """

    @abc.abstractmethod
    def __len__(self):
        """Number of scenes."""

    @abc.abstractmethod
    def _scene(self, i):
        """Scene ``i``, already checked to be in ``0..len - 1``."""

    @abc.abstractmethod
    def sha256(self):
        """Hex SHA-256 of everything the reader reads: what a results file records to name its dataset."""

    @functools.cached_property
    def obj_ids(self):
        """``{name: obj_id}``: BOP ids numbering the parts from 1 in sorted name order, as ``export-bop`` writes."""
        return {name: i + 1 for i, name in enumerate(sorted(self.objects))}

    @functools.cached_property
    def image_ids(self):
        """``(scene_id, im_id)`` of each index: scene ``i`` is BOP image ``(i, 0)``, as ``export-bop`` writes."""
        return [(i, 0) for i in range(len(self))]

    def __getitem__(self, i):
        return self._scene(self._checked(i))

    def ground_truth(self, i):
        """What scores depend on of scene ``i``, without its images (:func:`binsim.gt_digest.frame_digest`).

        Returns
        -------
        dict
            ``gt_object`` (K,) str, ``gt_id`` (K,) int, ``gt_T_camera_object`` (K, 4, 4) m,
            ``visib_fract`` (K,), ``K`` (3, 3), ``image_size`` (width, height). This default
            reads the whole scene; a reader that can read less overrides it.
        """
        s = self[i]
        return {"gt_object": list(s.gt_object), "gt_id": s.ids, "gt_T_camera_object": s.gt_T_camera_object,
                "visib_fract": s.visib_fract, "K": s.K, "image_size": s.depth.shape[::-1]}

    def _checked(self, i):
        """``i`` if it indexes a scene, else IndexError."""
        if not 0 <= i < len(self):
            raise IndexError(f"scene {i} out of range 0..{len(self) - 1}")
        return i

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def close(self):
        """Release open files (nothing to release by default)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
