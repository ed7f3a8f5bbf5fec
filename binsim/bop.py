"""BOP datasets (bop_toolkit's docs/bop_datasets_format.md): export a binsim dataset as one, and read one.

The mapping (docs/bop.md): a binsim scene is a BOP scene folder holding one image,
``im_id`` 0, and ``scene_id`` is the scene's index, as ``bench`` writes its results
CSVs. ``obj_id`` numbers the parts from 1 in sorted name order. ``binsim_info.json``
in the root keeps what BOP has no field for (part names, config, attributes), so
that reading an exported dataset restores them. Files hold millimetres, row-major
matrices and uint16 Z-depth PNGs; everything in memory is metres, as in binsim.
"""

import hashlib
import json
import os
import re
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import open3d as o3d
import trimesh

from . import __version__
from .camera import BACKGROUND, silhouette
from .config import DEFAULT_SCENE
from .schema import load_yaml
from .dataset import Dataset, Scene, StoredObject, plain
from .errors import UsageError
from .objects import file_sha256, read_mesh, sample_surface, scale_symmetries
from .pinhole import Camera

MM = 1000.0
# Depth PNG unit in mm: 0.1 mm steps, so a uint16 holds depths up to 6.5535 m.
DEPTH_SCALE = 0.1
INFO = "binsim_info.json"
# binsim's own model points per part (what it fits estimators on and scores with), beside the BOP files.
POINTS_DIR = "binsim_model_points"
TARGETS = "test_targets_bop19.json"
# Model folders in order of preference: BOP's default, T-LESS's CAD models, the evaluation models.
MODEL_DIRS = ("models", "models_cad", "models_eval")
SCENE_FILES = ("scene_camera.json", "scene_gt.json", "scene_gt_info.json")
_SPLIT = re.compile(r"(train|val|test)(_\w+)?")


def object_ids(names):
    """BOP ``obj_id`` of each part name: 1-based, in sorted name order (the one numbering of binsim and bench)."""
    return {name: i + 1 for i, name in enumerate(sorted(names))}


def _model_file(obj_id):
    return f"obj_{obj_id:06d}.ply"


def _write_json(path, content):
    """JSON as bop_toolkit writes it: one top-level entry per line."""
    if isinstance(content, dict):
        lines = [f"  {json.dumps(str(k))}: {json.dumps(v, sort_keys=True)}" for k, v in content.items()]
        text = "{\n" + ",\n".join(lines) + "\n}\n"
    else:
        text = "[\n" + ",\n".join(f"  {json.dumps(v, sort_keys=True)}" for v in content) + "\n]\n"
    Path(path).write_text(text)


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsageError(f"not a complete BOP dataset: {path} is missing") from None
    except json.JSONDecodeError as e:
        raise UsageError(f"{path}: not valid JSON ({e.msg}, line {e.lineno})") from None


def _write_png(path, image):
    if not o3d.t.io.write_image(str(path), o3d.t.geometry.Image(o3d.core.Tensor(np.ascontiguousarray(image)))):
        raise OSError(f"could not write {path}")


def _read_png(path):
    """A single-channel PNG as (H, W) uint8 or uint16."""
    if not Path(path).is_file():
        raise UsageError(f"not a complete BOP dataset: {path} is missing")
    image = o3d.t.io.read_image(str(path)).as_tensor().numpy()
    if image.size == 0:
        raise UsageError(f"{path}: not a readable PNG")
    return image[..., 0] if image.ndim == 3 else image


def _bbox(mask):
    """``[x, y, width, height]`` of a mask's pixels; ``[-1, -1, -1, -1]`` when empty, as bop_toolkit."""
    v, u = np.nonzero(mask)
    if len(u) == 0:
        return [-1, -1, -1, -1]
    return [int(u.min()), int(v.min()), int(u.max() - u.min() + 1), int(v.max() - v.min() + 1)]


def pose_to_bop(T):
    """``(R, t)`` of a (4, 4) pose in metres: R row-major (9 floats), t in mm (3 floats)."""
    T = np.asarray(T, dtype=np.float64)
    return T[:3, :3].ravel().tolist(), (T[:3, 3] * MM).tolist()


def pose_from_bop(R, t):
    """The (4, 4) pose in metres of a BOP row-major ``R`` (9 numbers) and ``t`` (3 numbers, mm)."""
    T = np.eye(4)
    T[:3, :3] = np.reshape(np.asarray(R, dtype=np.float64), (3, 3))
    T[:3, 3] = np.reshape(np.asarray(t, dtype=np.float64), 3) / MM
    return T


def depth_to_png(depth, where):
    """Z-depth in metres as uint16 PNG values in units of :data:`DEPTH_SCALE` mm (0 = no return)."""
    q = np.round(depth.astype(np.float64) * (MM / DEPTH_SCALE))
    if q.max(initial=0) > np.iinfo(np.uint16).max:
        limit = np.iinfo(np.uint16).max * DEPTH_SCALE / MM
        raise UsageError(f"{where}: depth {depth.max():.4f} m exceeds the {limit} m a uint16 depth PNG holds "
                         f"at depth_scale {DEPTH_SCALE} mm")
    return q.astype(np.uint16)


# Export ---------------------------------------------------------------------------------------


def export(dataset_path, out_dir, split="test", overwrite=False, progress=None):
    """Write a binsim dataset as a BOP dataset.

    Parameters
    ----------
    dataset_path : path
        binsim dataset (.h5).
    out_dir : path
        BOP dataset root to make. It is written as ``<out_dir>.tmp`` and renamed when
        complete, so an interrupted export leaves no partial dataset.
    split : str
        Split folder: ``train``, ``val`` or ``test``, optionally with a ``_TYPE`` suffix.
        Test splits also get ``test_targets_bop19.json``.
    overwrite : bool
        Replace an existing ``out_dir``.
    progress : callable or None
        ``progress(done, total)`` after each scene.

    Returns
    -------
    dict
        ``scenes``, ``instances``, ``files`` and ``size_bytes`` of the dataset written.
    """
    out = Path(out_dir)
    if not _SPLIT.fullmatch(split):
        raise UsageError(f"--split {split!r}: must be train, val or test, optionally with _TYPE "
                         "(e.g. test_primesense)")
    if out.exists() and not overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    if Path(dataset_path).is_dir():
        raise UsageError(f"{dataset_path} is a directory; export-bop reads a binsim dataset file (.h5)")
    with Dataset(dataset_path) as data:
        tmp = out.with_name(out.name + ".tmp")
        if tmp.exists():  # left by an export that was killed
            shutil.rmtree(tmp)
        try:
            stats = _write_dataset(data, tmp, split, progress)
            old = out.with_name(out.name + ".old")
            shutil.rmtree(old, ignore_errors=True)
            if out.exists():
                os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)
    return stats


def _write_dataset(data, root, split, progress):
    ids = object_ids(data.objects)
    meshes = _write_models(data.objects, ids, root)
    scenes_attrs, targets, instances = {}, [], 0
    for i in range(len(data)):
        scene = data[i]
        instances += len(scene.gt_object)
        _write_scene(scene, i, root / split / f"{i:06d}", ids, meshes)
        scenes_attrs[i] = {k: plain(v) for k, v in scene.attrs.items()}
        for obj_id, count in sorted(Counter(ids[g] for g in scene.gt_object).items()):
            targets.append({"im_id": 0, "inst_count": count, "obj_id": obj_id, "scene_id": i})
        if progress:
            progress(i + 1, len(data))
    cam = data.config["camera"]  # every binsim scene has this camera
    _write_json(root / "camera.json", {**{k: cam[k] for k in ("cx", "cy", "fx", "fy", "height", "width")},
                                       "depth_scale": DEPTH_SCALE})
    if split.startswith("test"):
        _write_json(root / TARGETS, targets)
    info = {"format": "binsim-bop", "binsim_version": __version__, "split": split,
            "objects": {str(ids[n]): {"name": n, "units_in": o.units_in, "source_sha256": o.source_sha256}
                        for n, o in data.objects.items()},
            "attrs": {k: plain(v) for k, v in data.attrs.items() if k not in ("config", "format", "format_version")},
            "config": data.config, "scenes": scenes_attrs}
    (root / INFO).write_text(json.dumps(info, indent=1, sort_keys=True) + "\n")
    files = [p for p in root.rglob("*") if p.is_file()]
    return {"scenes": len(data), "instances": instances, "files": len(files),
            "size_bytes": sum(p.stat().st_size for p in files)}


def _write_points_ply(path, points, normals):
    """Points [m] as ASCII PLY in mm with normals; doubles, so float32 metres read back exactly."""
    header = ["ply", "format ascii 1.0", f"element vertex {len(points)}",
              *[f"property double {p}" for p in ("x", "y", "z", "nx", "ny", "nz")], "end_header"]
    with open(path, "w") as f:
        f.write("\n".join(header) + "\n")
        np.savetxt(f, np.hstack([np.asarray(points, np.float64) * MM, normals]), fmt="%.17g")


def _write_models(objects, ids, root):
    """The models in mm with vertex normals and models_info.json, in ``models/`` and (for bop_toolkit's
    error computation) ``models_eval/``, plus binsim's model points; returns the meshes in metres by name."""
    folders = [root / d for d in ("models", "models_eval", POINTS_DIR)]
    for folder in folders:
        folder.mkdir(parents=True)
    meshes, info = {}, {}
    for name in sorted(objects, key=ids.get):
        o = objects[name]
        meshes[name] = trimesh.Trimesh(o.mesh_vertices, o.mesh_faces, process=False)
        mm = trimesh.Trimesh(o.mesh_vertices * MM, o.mesh_faces, process=False)
        ply = trimesh.exchange.ply.export_ply(mm, encoding="ascii", vertex_normal=True)
        for folder in folders[:2]:
            (folder / _model_file(ids[name])).write_bytes(ply)
        _write_points_ply(folders[2] / _model_file(ids[name]), o.model_points, o.model_normals)
        lo, size = mm.vertices.min(axis=0), np.ptp(mm.vertices, axis=0)
        entry = {"diameter": o.diameter * MM, **{f"min_{a}": float(v) for a, v in zip("xyz", lo)},
                 **{f"size_{a}": float(v) for a, v in zip("xyz", size)}}
        sym = scale_symmetries(o.symmetries, MM)
        # Published BOP files carry the symmetry fields only for symmetric objects.
        if sym["discrete"]:
            entry["symmetries_discrete"] = sym["discrete"]
        if sym["continuous"]:
            entry["symmetries_continuous"] = sym["continuous"]
        info[ids[name]] = entry
    for folder in folders[:2]:
        _write_json(folder / "models_info.json", info)
    return meshes


def _write_scene(scene, scene_id, folder, ids, meshes):
    """One binsim scene as BOP scene ``scene_id`` with the single image 0."""
    for sub in ("depth", "mask", "mask_visib"):
        (folder / sub).mkdir(parents=True)
    h, w = scene.depth.shape
    camera = Camera(scene.K, w, h, scene.T_world_camera)
    _write_png(folder / "depth" / "000000.png", depth_to_png(scene.depth, f"scene {scene_id}"))
    R_w2c, t_w2c = pose_to_bop(np.linalg.inv(scene.T_world_camera))
    _write_json(folder / "scene_camera.json", {0: {"cam_K": scene.K.ravel().tolist(), "depth_scale": DEPTH_SCALE,
                                                   "cam_R_w2c": R_w2c, "cam_t_w2c": t_w2c}})
    gt, gt_info = [], []
    for k, name in enumerate(scene.gt_object):
        mask = silhouette(camera, meshes[name], scene.gt_T_camera_object[k])
        visib = scene.instance == k  # binsim: where the sensor returned this part (dropouts excluded)
        _write_png(folder / "mask" / f"000000_{k:06d}.png", mask.astype(np.uint8) * 255)
        _write_png(folder / "mask_visib" / f"000000_{k:06d}.png", visib.astype(np.uint8) * 255)
        R, t = pose_to_bop(scene.gt_T_camera_object[k])
        gt.append({"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": ids[name]})
        gt_info.append({"bbox_obj": _bbox(mask), "bbox_visib": _bbox(visib), "px_count_all": int(mask.sum()),
                        "px_count_valid": int((mask & (scene.depth > 0)).sum()),
                        "px_count_visib": int(visib.sum()), "visib_fract": float(scene.visib_fract[k])})
    _write_json(folder / "scene_gt.json", {0: gt})
    _write_json(folder / "scene_gt_info.json", {0: gt_info})


# Import ---------------------------------------------------------------------------------------


def _model_dir(root):
    return next((root / d for d in MODEL_DIRS if (root / d / "models_info.json").is_file()), None)


def locate(path, split=None):
    """The root and split folder of a BOP dataset.

    Parameters
    ----------
    path : path
        A BOP dataset root (holding ``models/models_info.json``), or one of its split folders.
    split : str or None
        Split folder name; None: the split folder given, else ``test``, else the only split present.

    Returns
    -------
    root, split_dir : Path

    Raises
    ------
    UsageError
        One line naming what is missing.
    """
    given = Path(path)
    if not given.is_dir():
        raise UsageError(f"BOP dataset not found: {given} is not a directory")
    path = given.resolve()
    if split is None and _SPLIT.fullmatch(path.name) and _model_dir(path.parent) is not None:
        return path.parent, path
    if _model_dir(path) is None:
        raise UsageError(f"{given} is not a BOP dataset: no models/models_info.json "
                         f"(nor {', '.join(MODEL_DIRS[1:])}) in it")
    splits = sorted(p.name for p in path.iterdir() if p.is_dir() and _SPLIT.fullmatch(p.name))
    if split is None:
        if not splits:
            raise UsageError(f"{path} is not a BOP dataset: no split folder (train, val or test[_TYPE]) in it")
        if "test" not in splits and len(splits) > 1:
            raise UsageError(f"{path} has several splits ({', '.join(splits)}); give one as the path, "
                             f"e.g. {path / splits[0]}")
        split = "test" if "test" in splits else splits[0]
    elif split not in splits:
        raise UsageError(f"{path}: no split {split!r}; present: {', '.join(splits) or 'none'}")
    return path, path / split


class BopDataset:
    """A split of a BOP dataset, read like :class:`binsim.dataset.Dataset`.

    Images are indexed in (scene_id, im_id) order; a test split with
    ``test_targets_bop19.json`` in the root is restricted to its target images.
    Each image needs ``scene_camera/scene_gt/scene_gt_info.json`` entries, a
    depth PNG and a ``mask_visib`` PNG per ground-truth instance.

    Parameters
    ----------
    path : path
        Dataset root or split folder (:func:`locate`).
    split : str or None

    Attributes
    ----------
    objects : dict
        ``{name: StoredObject}``, metres; names from ``binsim_info.json``, else ``obj_000001``...;
        model points sampled on the PLY mesh (seeded by the dataset seed, else 0).
    obj_ids : dict
        ``{name: obj_id}``.
    image_ids : list of (int, int)
        ``(scene_id, im_id)`` of each index.
    config, attrs : dict
        From ``binsim_info.json`` (config {} without one: no bin); attrs also ``format="bop"`` and ``split``.
    """

    def __init__(self, path, split=None):
        self.path = Path(path)
        self.root, self.split_dir = locate(path, split)
        self.split = self.split_dir.name
        info_path = self.root / INFO
        self._info = _read_json(info_path) if info_path.is_file() else {}
        self.config = self._info.get("config", {})
        self.attrs = {**self._info.get("attrs", {}), "format": "bop", "split": self.split}
        self._files = [info_path] if info_path.is_file() else []
        self.objects, self.obj_ids = self._read_objects(_model_dir(self.root))
        self._names = {i: name for name, i in self.obj_ids.items()}
        self._scenes = {}
        self.image_ids = self._index()

    def _read_objects(self, folder):
        infos = _read_json(folder / "models_info.json")
        self._files.append(folder / "models_info.json")
        meta = self._info.get("objects", {})
        n_points = load_yaml(DEFAULT_SCENE)["model_points"]
        seed = int(self.attrs.get("seed", 0))
        objects, ids = {}, {}
        for key in sorted(infos, key=int):
            m = infos[key]
            ply = folder / _model_file(int(key))
            if not ply.is_file():
                raise UsageError(f"not a complete BOP dataset: {ply} is missing (obj_id {key} of models_info.json)")
            if "diameter" not in m:
                raise UsageError(f"{folder / 'models_info.json'}: obj_id {key} has no diameter")
            loaded = read_mesh(ply)
            mesh = trimesh.Trimesh(np.asarray(loaded.vertices) / MM, loaded.faces, process=False)
            points, normals = self._model_points(int(key), mesh, n_points, seed)
            sym = {"discrete": [list(map(float, s)) for s in m.get("symmetries_discrete", [])],
                   "continuous": [{"axis": list(map(float, c["axis"])),
                                   "offset": list(map(float, c.get("offset", [0, 0, 0])))}
                                  for c in m.get("symmetries_continuous", [])]}
            own = meta.get(key, {})
            name = own.get("name", Path(_model_file(int(key))).stem)
            objects[name] = StoredObject(
                name=name, mesh_vertices=np.asarray(mesh.vertices, np.float64),
                mesh_faces=np.asarray(mesh.faces, np.int32), model_points=points, model_normals=normals,
                diameter=float(m["diameter"]) / MM, symmetries=scale_symmetries(sym, 1 / MM),
                units_in=own.get("units_in", "mm"), source_sha256=own.get("source_sha256") or file_sha256(ply))
            ids[name] = int(key)
            self._files.append(ply)
        return objects, ids

    def _model_points(self, obj_id, mesh, n_points, seed):
        """binsim's model points of an exported dataset, else points sampled on the mesh."""
        path = self.root / POINTS_DIR / _model_file(obj_id)
        if not path.is_file():
            return sample_surface(mesh, n_points, seed)
        cloud = o3d.t.io.read_point_cloud(str(path))
        if "normals" not in cloud.point or len(cloud.point.positions) == 0:
            raise UsageError(f"{path}: no points with normals")
        self._files.append(path)
        return ((cloud.point.positions.numpy() / MM).astype(np.float32),
                cloud.point.normals.numpy().astype(np.float32))

    def _index(self):
        targets = None
        if self.split.startswith("test") and (self.root / TARGETS).is_file():
            targets = {(int(t["scene_id"]), int(t["im_id"])) for t in _read_json(self.root / TARGETS)}
            self._files.append(self.root / TARGETS)
        images = []
        for folder in sorted((p for p in self.split_dir.iterdir() if p.is_dir() and p.name.isdigit()),
                             key=lambda p: int(p.name)):
            scene_id = int(folder.name)
            self._scenes[scene_id] = {name: _read_json(folder / name) for name in SCENE_FILES}
            self._files += [folder / name for name in SCENE_FILES]
            for im in sorted(self._scenes[scene_id]["scene_gt.json"], key=int):
                if targets is None or (scene_id, int(im)) in targets:
                    images.append((scene_id, int(im)))
        if not images:
            raise UsageError(f"{self.split_dir}: no annotated images (scene folders 000000/... with scene_gt.json"
                             + (f", listed in {TARGETS})" if targets is not None else ")"))
        return images

    def __len__(self):
        return len(self.image_ids)

    def _entry(self, scene_id, im_id, name):
        entry = self._scenes[scene_id][name].get(str(im_id))
        if entry is None:
            raise UsageError(f"{self.split_dir / f'{scene_id:06d}' / name}: no entry for im_id {im_id}")
        return entry

    def _image_files(self, scene_id, im_id):
        """Depth PNG and the visible mask of each ground-truth instance of one image."""
        folder = self.split_dir / f"{scene_id:06d}"
        n = len(self._entry(scene_id, im_id, "scene_gt.json"))
        return folder / "depth" / f"{im_id:06d}.png", [folder / "mask_visib" / f"{im_id:06d}_{k:06d}.png"
                                                        for k in range(n)]

    def __getitem__(self, i):
        if not 0 <= i < len(self):
            raise IndexError(f"scene {i} out of range 0..{len(self) - 1}")
        scene_id, im_id = self.image_ids[i]
        cam = self._entry(scene_id, im_id, "scene_camera.json")
        gts = self._entry(scene_id, im_id, "scene_gt.json")
        infos = self._entry(scene_id, im_id, "scene_gt_info.json")
        depth_file, mask_files = self._image_files(scene_id, im_id)
        if len(infos) != len(gts):
            raise UsageError(f"{self.split_dir / f'{scene_id:06d}'}: im_id {im_id} has {len(gts)} poses in "
                             f"scene_gt.json but {len(infos)} entries in scene_gt_info.json")
        K = np.reshape(np.asarray(cam["cam_K"], dtype=np.float64), (3, 3))
        depth = (_read_png(depth_file) * (float(cam["depth_scale"]) / MM)).astype(np.float32)
        # Without a camera pose the world frame is the camera frame.
        T_world_camera = (np.linalg.inv(pose_from_bop(cam["cam_R_w2c"], cam["cam_t_w2c"]))
                          if "cam_R_w2c" in cam else np.eye(4))
        h, w = depth.shape
        instance = np.full((h, w), BACKGROUND, dtype=np.int16)
        for k, path in enumerate(mask_files):
            mask = _read_png(path)
            if mask.shape != (h, w):
                raise UsageError(f"{path}: {mask.shape[1]}x{mask.shape[0]} pixels, its depth image {w}x{h}")
            instance[mask > 0] = k
        unknown = sorted({g["obj_id"] for g in gts} - set(self._names))
        if unknown:
            raise UsageError(f"{self.split_dir / f'{scene_id:06d}'}: obj_id {unknown[0]} is not in models_info.json")
        T_co = np.array([pose_from_bop(g["cam_R_m2c"], g["cam_t_m2c"]) for g in gts]).reshape(-1, 4, 4)
        return Scene(depth=depth, instance=instance, K=K, T_world_camera=T_world_camera,
                     gt_object=[self._names[g["obj_id"]] for g in gts], gt_T_camera_object=T_co,
                     gt_T_world_object=T_world_camera @ T_co,
                     visib_fract=np.array([x["visib_fract"] for x in infos], dtype=np.float32),
                     px_visib=np.array([x["px_count_visib"] for x in infos], dtype=np.int32),
                     px_all=np.array([x["px_count_all"] for x in infos], dtype=np.int32),
                     attrs={**self._info.get("scenes", {}).get(str(scene_id), {}),
                            "scene_id": scene_id, "im_id": im_id},
                     index=i)

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def sha256(self):
        """SHA-256 over the relative path and bytes of every file this reader reads, in sorted path order."""
        files = list(self._files)
        for scene_id, im_id in self.image_ids:
            depth, masks = self._image_files(scene_id, im_id)
            files += [depth, *masks]
        h = hashlib.sha256()
        for path in sorted(set(files)):
            h.update(path.relative_to(self.root).as_posix().encode() + b"\0")
            h.update(path.read_bytes())
        return h.hexdigest()

    def close(self):
        """Nothing to release: files are read per image."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
