"""Write a binsim dataset as a BOP dataset (the layout of :mod:`binsim.bop_format`): ``binsim export-bop``."""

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
from .bop_format import INFO, POINTS_DIR, SCENE_FILES, SPLIT, TARGETS, model_file
from .camera import silhouette
from .dataset import Dataset
from .errors import UsageError
from .objects import scale_symmetries
from .pinhole import Camera
from .reader import plain
from .units import MM, pose_to_bop

# Depth PNG unit in mm: 0.1 mm steps, so a uint16 holds depths up to 6.5535 m.
DEPTH_SCALE = 0.1
# Test targets count the instances at least this visible, as bop_toolkit's enumerate_test_targets.py does.
TARGET_MIN_VISIB = 0.1
# VSD's visibility tolerance delta [mm] registered for binsim exports: bop_toolkit's for every
# published dataset but ITODD (5 mm). binsim's sensors are noisier than ITODD's, and 15 mm
# is what BOP results on other bin-picking data (IC-BIN, T-LESS) were scored with.
VSD_DELTA = 15.0
# The published datasets bop_toolkit scores with another delta (eval_bop19_pose.py's vsd_deltas).
BOP_VSD_DELTAS = {"itodd": 5.0}
# The file beside the BOP files with what bop_toolkit needs to know of the dataset.
ENTRY = "bop_toolkit_dataset_params.txt"


def bop_name(name):
    """A dataset name bop_toolkit can read back from a results file name (``METHOD_DATASET-SPLIT.csv``).

    bop_toolkit splits the name at ``_`` and ``-``, so those are dropped: ``my_bin-2`` -> ``mybin2``.
    """
    return re.sub(r"[-_]", "", name)


def vsd_delta(name):
    """VSD's visibility tolerance [mm] bop_toolkit scores a dataset of this name with: 5 for ITODD, else VSD_DELTA."""
    return BOP_VSD_DELTAS.get(bop_name(name).lower(), VSD_DELTA)


def dataset_params_entry(name, obj_ids, symmetric_ids, scene_ids, im_size, depth_range, split="test",
                         delta=VSD_DELTA):
    """What to add to bop_toolkit to register a dataset, as Python lines to paste.

    Parameters
    ----------
    name : str
        The dataset's name (:func:`bop_name`); its folder in ``BOP_PATH`` must have it.
    obj_ids, symmetric_ids : list of int
        All object ids, and those with symmetries.
    scene_ids : list of int
    im_size : (int, int)
        Image width and height [px].
    depth_range : (float, float)
        Range of the camera-object distances [mm].
    split : str
        The split folder (``test``, ``val``, ``test_TYPE``, ...).
    delta : float
        VSD's visibility tolerance [mm].

    Returns
    -------
    str
    """
    return f"""# Registering the binsim export {name!r} with bop_toolkit (written by binsim export-bop).
# The dataset folder must be named {name!r} in BOP_PATH; results files {{METHOD}}_{name}-{split.replace("_", "-")}.csv.

# bop_toolkit_lib/dataset_params.py, get_model_params(): one entry in obj_ids, one in symmetric_obj_ids
        "{name}": {list(obj_ids)},
        "{name}": {list(symmetric_ids)},

# bop_toolkit_lib/dataset_params.py, get_split_params(): a branch before the final else
    elif dataset_name == "{name}":
        p["scene_ids"] = {list(scene_ids)}
        p["im_size"] = ({im_size[0]}, {im_size[1]})
        if split == "{split.split("_")[0]}":
            p["depth_range"] = ({depth_range[0]:.2f}, {depth_range[1]:.2f})  # Range of camera-object distances.

# scripts/eval_bop19_pose.py (and eval_calc_errors.py): an entry in "vsd_deltas"
                "{name}": {delta:g},
"""


def _write_json(path, content):
    """JSON as bop_toolkit writes it: one top-level entry per line."""
    if isinstance(content, dict):
        lines = [f"  {json.dumps(str(k))}: {json.dumps(v, sort_keys=True)}" for k, v in content.items()]
        text = "{\n" + ",\n".join(lines) + "\n}\n"
    else:
        text = "[\n" + ",\n".join(f"  {json.dumps(v, sort_keys=True)}" for v in content) + "\n]\n"
    Path(path).write_text(text)


def _write_png(path, image):
    if not o3d.t.io.write_image(str(path), o3d.t.geometry.Image(o3d.core.Tensor(np.ascontiguousarray(image)))):
        raise OSError(f"could not write {path}")


def _bbox(mask):
    """``[x, y, width, height]`` of a mask's pixels; ``[-1, -1, -1, -1]`` when empty, as bop_toolkit."""
    v, u = np.nonzero(mask)
    if len(u) == 0:
        return [-1, -1, -1, -1]
    return [int(u.min()), int(v.min()), int(u.max() - u.min() + 1), int(v.max() - v.min() + 1)]


def depth_to_png(depth, where):
    """Z-depth in metres as uint16 PNG values in units of :data:`DEPTH_SCALE` mm (0 = no return)."""
    q = np.round(depth.astype(np.float64) * (MM / DEPTH_SCALE))
    if q.max(initial=0) > np.iinfo(np.uint16).max:
        limit = np.iinfo(np.uint16).max * DEPTH_SCALE / MM
        raise UsageError(f"{where}: depth {depth.max():.4f} m exceeds the {limit} m a uint16 depth PNG holds "
                         f"at depth_scale {DEPTH_SCALE} mm")
    return q.astype(np.uint16)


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
        ``scenes``, ``images``, ``instances``, ``files``, ``rgb`` and ``size_bytes`` of the dataset
        written; ``bop_name``, the name bop_toolkit knows it by (:func:`bop_name` of ``out_dir``'s),
        and ``dataset_params``, the lines that register it with bop_toolkit
        (:func:`dataset_params_entry`), also written to :data:`ENTRY` in ``out_dir``.
    """
    out = Path(out_dir)
    if not SPLIT.fullmatch(split):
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
            stats = _write_dataset(data, tmp, split, progress, bop_name(out.name))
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


def _write_dataset(data, root, split, progress, bop_id):
    ids = data.obj_ids
    meshes = _write_models(data.objects, ids, root)
    scenes_attrs, targets, instances, images, distances = {}, [], 0, 0, []
    sequences, n_captures = data.sequences(), data.n_captures
    for scene_id, frames in enumerate(sequences):
        folder = root / split / f"{scene_id:06d}"
        entries = {name: {} for name in SCENE_FILES}
        own = {}  # what BOP has no field for, per image: binsim_info.json
        for i in frames:
            for c in range(n_captures):
                scene = data.capture(i, c)
                im_id = scene.frame * n_captures + c
                instances += len(scene.gt_object)
                distances += np.linalg.norm(scene.gt_T_camera_object[:, :3, 3], axis=1).tolist()
                images += 1
                for name, entry in zip(SCENE_FILES, _write_image(scene, im_id, folder, ids, meshes)):
                    entries[name][im_id] = entry
                own[im_id] = {"frame": scene.frame, "capture": c, "gt_id": scene.ids.tolist(), "change": scene.change}
                if im_id == 0:
                    first_attrs = {k: plain(v) for k, v in scene.attrs.items()}
                counted = [ids[g] for g, v in zip(scene.gt_object, scene.visib_fract) if v >= TARGET_MIN_VISIB]
                for obj_id, count in sorted(Counter(counted).items()):
                    targets.append({"im_id": im_id, "inst_count": count, "obj_id": obj_id, "scene_id": scene_id})
        for name, content in entries.items():
            _write_json(folder / name, content)
        scenes_attrs[scene_id] = {**first_attrs, "images": own}
        if progress:
            progress(scene_id + 1, len(sequences))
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
    entry = dataset_params_entry(
        bop_id, sorted(ids.values()), sorted(ids[n] for n, o in data.objects.items()
                                           if o.symmetries.get("discrete") or o.symmetries.get("continuous")),
        list(range(len(sequences))), (cam["width"], cam["height"]),
        (min(distances, default=0.0) * MM, max(distances, default=0.0) * MM), split, vsd_delta(bop_id))
    (root / ENTRY).write_text(entry)
    files = [p for p in root.rglob("*") if p.is_file()]
    return {"scenes": len(sequences), "images": images, "instances": instances, "files": len(files),
            "bop_name": bop_id, "dataset_params": entry,
            "rgb": any(p.parent.name == "rgb" for p in files),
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
            (folder / model_file(ids[name])).write_bytes(ply)
        _write_points_ply(folders[2] / model_file(ids[name]), o.model_points, o.model_normals)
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


def _write_image(scene, im_id, folder, ids, meshes):
    """One binsim frame as image ``im_id`` of a BOP scene folder; returns its camera, gt and gt_info entries.

    The colour image goes to ``rgb/`` when the dataset has one; an own colour camera's
    intrinsics and pose (BOP expects rgb registered to depth) are added to the camera entry
    as ``cam_K_rgb`` and ``cam_R_rgb2depth`` / ``cam_t_rgb2depth`` (mm).
    """
    subs = ("depth", "mask", "mask_visib") + (("rgb",) if scene.rgb is not None else ())
    for sub in subs:
        (folder / sub).mkdir(parents=True, exist_ok=True)
    h, w = scene.depth.shape
    camera = Camera(scene.K, w, h, scene.T_world_camera)
    where = f"scene {scene.scene_id} frame {scene.frame} capture {scene.capture}"
    _write_png(folder / "depth" / f"{im_id:06d}.png", depth_to_png(scene.depth, where))
    R_w2c, t_w2c = pose_to_bop(np.linalg.inv(scene.T_world_camera))
    camera_entry = {"cam_K": scene.K.ravel().tolist(), "depth_scale": DEPTH_SCALE, "cam_R_w2c": R_w2c,
                    "cam_t_w2c": t_w2c}
    if scene.rgb is not None:
        _write_png(folder / "rgb" / f"{im_id:06d}.png", scene.rgb)
        if scene.K_rgb is not None:
            R, t = pose_to_bop(scene.T_camera_rgb)
            camera_entry.update(cam_K_rgb=scene.K_rgb.ravel().tolist(), cam_R_rgb2depth=R, cam_t_rgb2depth=t)
    gt, gt_info = [], []
    for k, name in enumerate(scene.gt_object):
        mask = silhouette(camera, meshes[name], scene.gt_T_camera_object[k])
        # Where the sensor returned this part (dropouts excluded), inside its silhouette as BOP's
        # mask_visib is: lateral jitter labels a few returns just outside it (binsim.sensors.apply).
        visib = (scene.instance == k) & mask
        _write_png(folder / "mask" / f"{im_id:06d}_{k:06d}.png", mask.astype(np.uint8) * 255)
        _write_png(folder / "mask_visib" / f"{im_id:06d}_{k:06d}.png", visib.astype(np.uint8) * 255)
        R, t = pose_to_bop(scene.gt_T_camera_object[k])
        gt.append({"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": ids[name]})
        gt_info.append({"bbox_obj": _bbox(mask), "bbox_visib": _bbox(visib), "px_count_all": int(mask.sum()),
                        "px_count_valid": int((mask & (scene.depth > 0)).sum()),
                        "px_count_visib": int(visib.sum()), "visib_fract": float(scene.visib_fract[k])})
    return camera_entry, gt, gt_info
