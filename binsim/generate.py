"""The generation pipeline: config and parts in, one Scene per index out, written to a dataset."""

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from . import camera as cam
from . import config as config_mod
from . import parallel, sensors, shading, simulate
from .dataset import DatasetWriter, Scene, scenes_from_shard, shard_bytes
from .errors import UsageError
from .objects import expand_names, load_object, read_mesh, repair

log = logging.getLogger("binsim")


@dataclass
class Setup:
    """What every scene of a run shares: parts, camera, bin."""

    config: dict
    models: list
    camera: cam.Camera
    bin_mesh: object = None
    static: list = field(default_factory=list)


def table_mesh(table_cfg):
    """The table of the table layout as a triangle mesh: top at z=0, centred on the origin."""
    x, y = table_cfg["size"]
    t = table_cfg["thickness"]
    return trimesh.creation.box(extents=(x, y, t), transform=trimesh.transformations.translation_matrix((0, 0, -t / 2)))


def make_setup(config, models):
    """Prepare the camera and the static geometry (bin or table) for a resolved config and loaded parts."""
    bin_mesh = None
    if config["bin"]["mesh"]:
        path = Path(config["bin"]["mesh"])
        if not path.exists():
            raise UsageError(f"config field 'bin.mesh' = {str(path)!r}: file not found")
        bin_mesh, _ = repair(read_mesh(path))
    camera = cam.camera_from_config(config["camera"])  # checked by config.resolve: a finite pose that sees the bin
    if _layout(config) == "table":
        static = [table_mesh(config["table"])]
    else:
        static = [bin_mesh if bin_mesh is not None else simulate.box_bin(config["bin"]["inner"], config["bin"]["wall"])]
    return Setup(config, list(models), camera, bin_mesh, static)


def _layout(config):
    # Configs stored by binsim before layouts (format 2) have no layout section: they are bins.
    return config.get("layout", {}).get("type", "bin")


def prepare(objects, config_file=None, sets=(), seed=None, sensor=None, units=None, layout=None):
    """The setup of a run from parts and a scene config, as ``binsim generate`` makes it.

    Parameters
    ----------
    objects : list of str
        Built-in part or set names (``gearset``) or mesh files (:func:`binsim.objects.load_object`).
    config_file, sets, seed, sensor, layout
        The config layers of :func:`binsim.config.resolve`.
    units : str or None
        Units of mesh files without a sidecar.

    Returns
    -------
    Setup
        Its ``config["objects"]`` lists the parts, sets expanded.
    """
    cfg = config_mod.resolve(config_file, sets, seed=seed, sensor=sensor, layout=layout)
    objects = expand_names(objects)
    cfg["objects"] = list(objects)
    models = [load_object(o, units=units, n_points=cfg["model_points"], seed=cfg["seed"]) for o in objects]
    names = [m.name for m in models]
    if len(set(names)) != len(names):
        raise UsageError(f"--object: parts must have distinct names, got {names}")
    for m in models:
        for note in m.notes:
            log.warning("%s: %s", m.name, note)
    _check_fit(cfg, models)
    _cap_count(cfg, models)
    return make_setup(cfg, models)


# Random close packing of convex bodies fills about 0.6 of a volume; a pile in a bin fills less.
PACKING = 0.6


# A part less visible than this is not a target (BOP's and the thesis' threshold).
MIN_VISIBLE = 0.1


def _check_fit(cfg, models):
    """Refuse a part that cannot enter the bin's opening (or the table's layout area); warn if it can only stand in it.

    A unit off by 10x (a mm file read in cm) makes such parts; they fall outside and the
    scenes come out nearly empty.
    """
    layout = _layout(cfg)
    if layout == "bin" and cfg["bin"]["mesh"]:
        return
    space = cfg["bin"]["inner"][:2] if layout == "bin" else cfg["layout"]["area"]
    where = f"the {'x'.join(f'{v:g}' for v in space)} m {'bin opening' if layout == 'bin' else 'layout.area'}"
    space = np.sort(space)
    for m in models:
        a, b, c = np.sort(m.mesh.bounding_box_oriented.primitive.extents)
        size = f"{m.name} ({a:.3g} x {b:.3g} x {c:.3g} m)"
        if a > space[0] or b > space[1]:
            raise UsageError(f"part {size} does not fit {where}; check its units (--units, the sidecar's units)")
        if c > space[1]:
            log.warning("part %s is longer than %s: it lands tilted or outside; check its units", size, where)


def _cap_count(cfg, models):
    """Cap ``count`` at what fits in the bin (its volume x :data:`PACKING` over the smallest part's hull volume).

    A count far beyond that would spend minutes spawning parts that fall out; the cap is logged
    in one line and stored in the config (so a resume sees it).
    """
    if cfg["count"] == "each" or _layout(cfg) != "bin" or cfg["bin"]["mesh"]:
        return
    lo, hi = cfg["count"]
    fits = max(1, int(PACKING * np.prod(cfg["bin"]["inner"]) / min(m.mesh.convex_hull.volume for m in models)))
    if max(lo, hi or 0) > fits:
        log.warning("count %s: at most %d of these parts fit in the %s m bin; capped at %d", cfg["count"], fits,
                    "x".join(f"{v:g}" for v in cfg["bin"]["inner"]), fits)
        cfg["count"] = [min(lo, fits), min(hi, fits) if hi is not None else None]


def scene_rng(seed, index, *stream):
    """The generator of scene ``index`` (and of a ``stream`` within it): depends only on (dataset seed, index, stream).

    The bare scene generator drops the parts and makes the first capture's sensor noise;
    ``(k,)`` chooses the change of step k, ``(k, c)`` the sensor noise of capture c of frame k
    (c > 0 or k > 0), ``(k, c, RGB)`` the colour image's noise.
    """
    return np.random.default_rng(np.random.SeedSequence([seed, index, *stream]))


RGB = 1  # the colour-noise stream of a capture (see scene_rng)


def _instances(setup, rng):
    """The parts of one drop: each model once (``count: each``), or a drawn count of random models."""
    if setup.config["count"] == "each":
        return list(setup.models)
    lo, hi = setup.config["count"]
    hi = hi if hi is not None else max(m.max_count for m in setup.models)
    n = int(rng.integers(lo, max(lo, hi) + 1))
    return [setup.models[i] for i in rng.integers(0, len(setup.models), size=n)]


def _shoot(setup, pile, index, k, n_captures, rng0, settle):
    """Render the pile's current state and take ``n_captures`` noisy captures of it.

    Returns
    -------
    list of Scene
        Capture 0..n-1 of frame ``k``.
    """
    cfg = setup.config
    ids = np.asarray(pile.ids, dtype=np.int32)
    kept = [pile.models[i] for i in ids]
    T_world_object = pile.poses()
    frame = cam.render(setup.camera, [m.mesh for m in kept], T_world_object, setup.static,
                       normals=sensors.needs_normals(cfg["sensor"]) or cfg.get("rgb", False))
    clean = frame.depth
    surface = cfg["table"] if _layout(cfg) == "table" else cfg["bin"]
    # Row k: part k; the last row (instance -1) is the bin or table.
    reflectance = [m.reflectance for m in kept] + [surface["reflectance"]]
    specular = [m.specular for m in kept] + [surface["specular"]]
    T_camera_world = np.linalg.inv(setup.camera.T_world_camera)
    rgb_camera = linear = None
    if cfg.get("rgb", False):
        color = cfg["sensor"]["color"]
        rgb_camera = shading.color_camera(setup.camera, color)
        albedo = np.array([m.color for m in kept] + [surface["color"]], dtype=np.float64)
        light = dict(cfg["light"], position=(T_camera_world @ [*cfg["light"]["position"], 1.0])[:3])
        linear = shading.render_linear(frame, setup.camera, color, albedo, light)  # captures differ by noise only
    out = []
    for c in range(n_captures):
        rng = rng0 if (k, c) == (0, 0) else scene_rng(cfg["seed"], index, k, c)
        shot = sensors.apply(cfg["sensor"], frame, setup.camera, rng, reflectance, specular)
        visib = np.where(shot.px_all > 0, shot.px_visib / np.maximum(shot.px_all, 1), 0.0)
        scene = Scene(
            depth=shot.depth, depth_clean=clean, instance=shot.instance,
            K=setup.camera.K, T_world_camera=setup.camera.T_world_camera,
            gt_object=[m.name for m in kept], gt_id=ids,
            gt_T_camera_object=(T_camera_world @ T_world_object).reshape(-1, 4, 4),
            gt_T_world_object=T_world_object,
            visib_fract=visib.astype(np.float32), px_visib=shot.px_visib, px_all=shot.px_all,
            attrs=dict(seed=cfg["seed"], index=index, sensor=cfg["sensor"]["name"], layout=_layout(cfg), **settle),
            index=index, scene_id=index, frame=k, capture=c)
        if linear is not None:
            scene.rgb = shading.to_uint8(linear, color["noise_sigma"], scene_rng(cfg["seed"], index, k, c, RGB))
            if not color["registered"]:
                scene.K_rgb, scene.T_camera_rgb = rgb_camera[0].K, rgb_camera[1]
        out.append(scene)
    return out


def _pick(setup, pile, first, rng):
    """The part a pick takes: the highest well-visible one in frame ``first`` (``top``), or any (``random``).

    Parts of an assembly are taken only when nothing else is left: a pick takes a free part
    (taking a shaft out of its gear would be a disassembly, a change of its own).
    """
    busy = _assembled(pile)
    free = np.array([i not in busy for i in first.ids])
    rows = np.flatnonzero(free) if free.any() else np.arange(len(first.ids))
    ids, visib = first.ids[rows], first.visib_fract[rows]
    if setup.config["sequence"]["pick"] == "random":
        return int(rng.choice(ids))
    top = np.array([(T[:3, :3] @ pile.models[i].mesh.vertices.T)[2].max() + T[2, 3]
                    for i, T in zip(ids, first.gt_T_world_object[rows])])
    seen = visib >= setup.config["sequence"]["pick_min_visib"]
    if not seen.any():  # nothing clearly visible: the best seen part
        seen = visib == visib.max()
    return int(ids[np.flatnonzero(seen)[np.argmax(top[seen])]])


def _assembled(pile):
    """Ids of the parts in an assembly: mounted, or carrying a mounted part."""
    mounts = pile.mounts
    return set(mounts) | set(mounts.values())


def _mount_options(pile, live):
    """(part, onto, T_onto_part) of every assembly the current state allows: both free, the partner carrying nothing."""
    busy = _assembled(pile)
    by_name = {}
    for i in live:
        by_name.setdefault(pile.models[i].name, []).append(i)
    return [(a, b, np.asarray(entry["T"], dtype=float))
            for a in live if a not in busy
            for entry in pile.models[a].assemblies
            for b in by_name.get(entry["onto"], []) if b != a and b not in busy]


def _mounted_pose(pile, part, onto, T_onto_part):
    """The mounted pose of ``part`` on ``onto``, among the partner's symmetric equivalents the one that sits highest.

    A gear lying on either face is the same gear; a shaft mounted through it from the table's
    side would sink into the table, so the symmetry that turns the mount upwards is taken.
    """
    T_world_onto = pile.pose(onto)
    options = [np.eye(4)] + [np.asarray(m, dtype=float).reshape(4, 4) for m in pile.models[onto].symmetries["discrete"]]
    v = pile.models[part].mesh.vertices

    def lowest(S):
        T = T_world_onto @ S @ T_onto_part
        return (T[:3, :3] @ v.T)[2].min() + T[2, 3]

    return max(options, key=lowest) @ T_onto_part


def _change(setup, pile, frames, rng):
    """Choose and apply one change; return its record (None when nothing can change: the sequence ends)."""
    weights = dict(setup.config["sequence"]["changes"])
    live = pile.ids
    options = _mount_options(pile, live) if _layout(setup.config) == "table" else []
    if not live:
        weights["pick"] = 0.0
    if not options:
        weights["assemble"] = 0.0
    kinds = [k for k in ("pick", "assemble", "none") if weights.get(k, 0) > 0]
    if not kinds:
        return None
    p = np.array([weights[k] for k in kinds])
    kind = kinds[int(rng.choice(len(kinds), p=p / p.sum()))]
    record = dict(type=kind, part=-1, onto=-1, removed=[], escaped=[], T_world_part_before=None,
                  T_world_part_after=None)
    if kind == "none":
        return record
    if kind == "pick":
        part = _pick(setup, pile, frames[0], rng)
        record.update(part=part, T_world_part_before=pile.pose(part).ravel().tolist())
        change = pile.remove(part)
        record["removed"] = [int(i) for i in change.removed]
    else:
        part, onto, T = options[int(rng.integers(len(options)))]
        T_onto_part = _mounted_pose(pile, part, onto, T)
        record.update(part=int(part), onto=int(onto), T_world_part_before=pile.pose(part).ravel().tolist())
        change = pile.mount(part, onto, T_onto_part)
        if part in pile.ids:
            record["T_world_part_after"] = pile.pose(part).ravel().tolist()
    # Parts that fell off while the scene settled again left too: the frame's ground truth has no row for them.
    record["escaped"] = [int(i) for i in change.escaped]
    return record



def make_sequence(setup, index, steps=None, captures=None):
    """Drop and shoot scene ``index``, then change it ``steps`` times, shooting every state ``captures`` times.

    Frame 0 is the settled drop; each later frame applies one change of
    ``sequence.changes`` (a pick, an assembly or none), lets the pile settle again from
    its current state, and shoots again. Everything depends only on (seed, index) and the
    step and capture numbers (:func:`scene_rng`); frame 0's capture 0 is exactly the scene a
    single-frame run makes.

    Parameters
    ----------
    setup : Setup
    index : int
    steps, captures : int or None
        Default: the config's ``sequence.steps`` and ``sequence.captures``.

    Returns
    -------
    frames : list of Scene
        In (frame, capture) order; fewer frames when the pile runs out of changes (a pick
        sequence that emptied the bin).
    timings : dict
        Seconds spent in ``physics`` and ``render``.
    """
    cfg = setup.config
    seq = cfg.get("sequence", {})
    steps = seq.get("steps", 0) if steps is None else steps
    captures = seq.get("captures", 1) if captures is None else captures
    rng = scene_rng(cfg["seed"], index)
    instances = _instances(setup, rng)
    t = {"physics": 0.0, "render": 0.0}
    t0 = time.perf_counter()
    pile = simulate.Pile.drop(instances, cfg.get("layout", "bin"), cfg["bin"], cfg.get("table"), cfg["physics"], rng,
                              setup.bin_mesh)
    with pile:
        t["physics"] += time.perf_counter() - t0
        settle = dict(n_dropped=pile.n_dropped, settle_steps=pile.settle_steps, settled=pile.settled)
        t0 = time.perf_counter()
        frames = _shoot(setup, pile, index, 0, captures, rng, settle)
        t["render"] += time.perf_counter() - t0
        out = list(frames)
        for k in range(1, steps + 1):
            t0 = time.perf_counter()
            record = _change(setup, pile, frames, scene_rng(cfg["seed"], index, k))
            if record is None:
                break
            settle = dict(n_dropped=pile.n_dropped, settle_steps=pile.settle_steps, settled=pile.settled)
            t1 = time.perf_counter()
            frames = _shoot(setup, pile, index, k, captures, None, settle)
            for f in frames:
                f.change = record
            t["physics"] += t1 - t0
            t["render"] += time.perf_counter() - t1
            out.extend(frames)
    return out, t


def make_scene(setup, index):
    """Drop, shoot and annotate scene ``index``: the first capture of its first frame.

    Returns
    -------
    scene : Scene
    timings : dict
        Seconds spent in ``physics`` and ``render``.
    """
    frames, t = make_sequence(setup, index, steps=0, captures=1)
    return frames[0], t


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
        Of the first frame: ``parts``, ``n_dropped``, ``settled``, ``visib_fract`` (list); and
        ``frames`` (states shot) and ``changes`` (type -> count).
    timings : dict
        Seconds in ``physics``, ``render`` and ``write`` (compression, here in the worker).
    """
    frames, t = make_sequence(setup, index)
    t0 = time.perf_counter()
    data = shard_bytes(frames)
    t["write"] = time.perf_counter() - t0
    scene = frames[0]
    changes = {}
    for f in frames:
        if f.change and f.capture == 0:
            changes[f.change["type"]] = changes.get(f.change["type"], 0) + 1
    info = dict(parts=len(scene.gt_object), n_dropped=scene.attrs["n_dropped"], settled=scene.attrs["settled"],
                visib_fract=scene.visib_fract.tolist(), frames=frames[-1].frame + 1, changes=changes)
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
        Also write ``<ply_dir>/<index>.ply`` per scene (``<index>_<frame>_<capture>.ply`` per frame
        of a sequence).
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
        when ``out`` already held the whole run; ``mostly_dropped`` and ``none_visible``:
        the scenes (of this run) where more parts fell out than stayed, and where no
        part is at least :data:`MIN_VISIBLE` visible.
    """
    start = time.perf_counter()
    stats = {"scenes": 0, "resumed": 0, "parts": [], "dropped": 0, "visib": [], "physics": 0.0, "render": 0.0,
             "write": 0.0, "unsettled": 0, "frames": 0, "changes": {}, "mostly_dropped": [], "none_visible": []}
    with DatasetWriter(out, setup.config, setup.models, n_scenes, resume=resume, overwrite=overwrite) as writer:
        done = set(writer.done())
        stats["resumed"], stats["complete"] = len(done), writer.complete
        if ply_dir:
            Path(ply_dir).mkdir(parents=True, exist_ok=True)
        todo = [i for i in range(n_scenes) if i not in done]
        for index, (data, info, t) in parallel.imap_unordered(make_shard, setup, todo, workers, executor, address):
            t0 = time.perf_counter()
            if ply_dir:  # before the shard: a written shard means the scene is done, its PLY included
                frames = scenes_from_shard(data)
                for f in frames:
                    name = f"{index:06d}" if len(frames) == 1 else f"{index:06d}_{f.frame:03d}_{f.capture:02d}"
                    write_ply(Path(ply_dir) / f"{name}.ply", f)
            writer.write_shard(index, data)
            t["write"] += time.perf_counter() - t0
            for k in ("physics", "render", "write"):
                stats[k] += t[k]
            stats["scenes"] += 1
            stats["parts"].append(info["parts"])
            stats["dropped"] += info["n_dropped"]
            stats["unsettled"] += not info["settled"]
            stats["visib"].extend(info["visib_fract"])
            if info["n_dropped"] > info["parts"]:
                stats["mostly_dropped"].append(index)
            if not any(v >= MIN_VISIBLE for v in info["visib_fract"]):
                stats["none_visible"].append(index)
            stats["frames"] += info["frames"]
            for kind, n in info["changes"].items():
                stats["changes"][kind] = stats["changes"].get(kind, 0) + n
            if progress:
                progress(info, t)
        t0 = time.perf_counter()
        writer.finish()
        stats["write"] += time.perf_counter() - t0
    stats["size_bytes"] = Path(out).stat().st_size
    stats["wall"] = time.perf_counter() - start
    return stats
