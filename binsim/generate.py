"""The generation pipeline: config and parts in, one Scene per index out, written to a dataset."""

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import camera as cam
from . import config as config_mod
from . import parallel, sensors, simulate
from .dataset import DatasetWriter, Scene, scene_from_shard, shard_bytes
from .errors import UsageError
from .objects import load_object, read_mesh, repair


@dataclass
class Setup:
    """What every scene of a run shares: parts, camera, bin."""

    config: dict
    models: list
    camera: cam.Camera
    bin_mesh: object = None
    static: list = field(default_factory=list)


def make_setup(config, models):
    """Prepare the camera and the bin for a resolved config and loaded parts."""
    bin_mesh = None
    if config["bin"]["mesh"]:
        path = Path(config["bin"]["mesh"])
        if not path.exists():
            raise UsageError(f"config field 'bin.mesh' = {str(path)!r}: file not found")
        bin_mesh, _ = repair(read_mesh(path))
    camera = cam.camera_from_config(config["camera"])  # checked by config.resolve: a finite pose that sees the bin
    static = [bin_mesh if bin_mesh is not None else simulate.box_bin(config["bin"]["inner"], config["bin"]["wall"])]
    return Setup(config, list(models), camera, bin_mesh, static)


def prepare(objects, config_file=None, sets=(), seed=None, sensor=None, units=None):
    """The setup of a run from parts and a scene config, as ``binsim generate`` makes it.

    Parameters
    ----------
    objects : list of str
        Built-in part names or mesh files (:func:`binsim.objects.load_object`).
    config_file, sets, seed, sensor
        The config layers of :func:`binsim.config.resolve`.
    units : str or None
        Units of mesh files without a sidecar.

    Returns
    -------
    Setup
        Its ``config["objects"]`` lists ``objects`` as given.
    """
    cfg = config_mod.resolve(config_file, sets, seed=seed, sensor=sensor)
    cfg["objects"] = list(objects)
    models = [load_object(o, units=units, n_points=cfg["model_points"], seed=cfg["seed"]) for o in objects]
    names = [m.name for m in models]
    if len(set(names)) != len(names):
        raise UsageError(f"--object: parts must have distinct names, got {names}")
    return make_setup(cfg, models)


def scene_rng(seed, index):
    """The generator of scene ``index``: depends only on (dataset seed, index)."""
    return np.random.default_rng(np.random.SeedSequence([seed, index]))


def part_count(setup, rng):
    lo, hi = setup.config["count"]
    hi = hi if hi is not None else max(m.max_count for m in setup.models)
    return int(rng.integers(lo, max(lo, hi) + 1))


def make_scene(setup, index):
    """Drop, shoot and annotate scene ``index``.

    Returns
    -------
    scene : Scene
    timings : dict
        Seconds spent in ``physics`` and ``render``.
    """
    cfg = setup.config
    rng = scene_rng(cfg["seed"], index)
    n = part_count(setup, rng)
    picks = rng.integers(0, len(setup.models), size=n)
    instances = [setup.models[i] for i in picks]
    t0 = time.perf_counter()
    result = simulate.drop(instances, cfg["bin"], cfg["physics"], rng, setup.bin_mesh)
    t1 = time.perf_counter()
    kept = [instances[i] for i in result.instance_model]
    frame = cam.render(setup.camera, [m.mesh for m in kept], result.T_world_object, setup.static,
                       normals=sensors.needs_normals(cfg["sensor"]))
    clean = frame.depth
    # Row k: part k; the last row (instance -1) is the bin.
    reflectance = [m.reflectance for m in kept] + [cfg["bin"]["reflectance"]]
    specular = [m.specular for m in kept] + [cfg["bin"]["specular"]]
    frame = sensors.apply(cfg["sensor"], frame, setup.camera, rng, reflectance, specular)
    t2 = time.perf_counter()
    T_camera_world = np.linalg.inv(setup.camera.T_world_camera)
    visib = np.where(frame.px_all > 0, frame.px_visib / np.maximum(frame.px_all, 1), 0.0)
    scene = Scene(
        depth=frame.depth, depth_clean=clean, instance=frame.instance,
        K=setup.camera.K, T_world_camera=setup.camera.T_world_camera,
        gt_object=[m.name for m in kept],
        gt_T_camera_object=(T_camera_world @ result.T_world_object).reshape(-1, 4, 4),
        gt_T_world_object=result.T_world_object,
        visib_fract=visib.astype(np.float32), px_visib=frame.px_visib, px_all=frame.px_all,
        attrs=dict(seed=cfg["seed"], index=index, n_dropped=result.n_dropped,
                   settle_steps=result.settle_steps, settled=result.settled,
                   sensor=cfg["sensor"]["name"]),
        index=index)
    return scene, {"physics": t1 - t0, "render": t2 - t1}


def write_ply(path, scene):
    """Write a scene's cloud as binary PLY with an integer ``instance`` property per point."""
    import open3d as o3d

    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(scene.points))
    pc.point["instance"] = o3d.core.Tensor(scene.instance.ravel()[scene.pixel].astype(np.int32)[:, None])
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.ply")
    if not o3d.t.io.write_point_cloud(str(tmp), pc):
        raise OSError(f"could not write {path}")
    tmp.replace(path)


def make_shard(setup, index):
    """Scene ``index`` as shard bytes plus what the run summary needs (the task a worker runs).

    Returns
    -------
    data : bytes
        From :func:`binsim.dataset.shard_bytes`.
    info : dict
        ``parts``, ``n_dropped``, ``settled``, ``visib_fract`` (list).
    timings : dict
        Seconds in ``physics``, ``render`` and ``write`` (compression, here in the worker).
    """
    scene, t = make_scene(setup, index)
    t0 = time.perf_counter()
    data = shard_bytes(scene)
    t["write"] = time.perf_counter() - t0
    info = dict(parts=len(scene.gt_object), n_dropped=scene.attrs["n_dropped"], settled=scene.attrs["settled"],
                visib_fract=scene.visib_fract.tolist())
    return data, info, t


def generate(setup, out, n_scenes, resume=False, overwrite=False, ply_dir=None, progress=None,
             workers=1, executor="local", address=None):
    """Generate ``n_scenes`` scenes into the dataset ``out``.

    Scenes are made (and compressed) in parallel by ``workers`` processes or
    Ray tasks and stored here, by the single writer, as they arrive; each
    scene depends only on (seed, index), so the file is the same for any
    worker count and order of completion.

    Parameters
    ----------
    setup : Setup
    out : path
    n_scenes : int
    resume, overwrite : bool
        See :class:`binsim.dataset.DatasetWriter`; resuming a complete dataset of the same run
        writes nothing (``resumed == n_scenes``).
    ply_dir : path or None
        Also write ``<ply_dir>/<index>.ply`` per scene.
    progress : callable or None
        Called with each finished scene's ``info`` and timings (see :func:`make_shard`).
    workers : int or None
        Parallel scene tasks (see :func:`binsim.parallel.imap_unordered`).
    executor : {"local", "ray"}
    address : str or None
        Ray cluster address; None starts a local Ray instance.

    Returns
    -------
    dict
        Summary: scenes, parts per scene, dropped parts, mean visibility,
        per-stage seconds summed over workers, and ``wall`` seconds; ``complete``
        when ``out`` already held the whole run.
    """
    start = time.perf_counter()
    stats = {"scenes": 0, "resumed": 0, "parts": [], "dropped": 0, "visib": [], "physics": 0.0, "render": 0.0,
             "write": 0.0, "unsettled": 0}
    with DatasetWriter(out, setup.config, setup.models, n_scenes, resume=resume, overwrite=overwrite) as writer:
        done = set(writer.done())
        stats["resumed"], stats["complete"] = len(done), writer.complete
        if ply_dir:
            Path(ply_dir).mkdir(parents=True, exist_ok=True)
        todo = [i for i in range(n_scenes) if i not in done]
        for index, (data, info, t) in parallel.imap_unordered(make_shard, setup, todo, workers, executor, address):
            t0 = time.perf_counter()
            if ply_dir:  # before the shard: a written shard means the scene is done, its PLY included
                write_ply(Path(ply_dir) / f"{index:06d}.ply", scene_from_shard(data))
            writer.write_shard(index, data)
            t["write"] += time.perf_counter() - t0
            for k in ("physics", "render", "write"):
                stats[k] += t[k]
            stats["scenes"] += 1
            stats["parts"].append(info["parts"])
            stats["dropped"] += info["n_dropped"]
            stats["unsettled"] += not info["settled"]
            stats["visib"].extend(info["visib_fract"])
            if progress:
                progress(info, t)
        t0 = time.perf_counter()
        writer.finish()
        stats["write"] += time.perf_counter() - t0
    stats["size_bytes"] = Path(out).stat().st_size
    stats["wall"] = time.perf_counter() - start
    return stats
