"""The ``binsim`` command: list parts, build the built-in CAD, generate datasets."""

import logging
import os
import sys
from pathlib import Path

from .errors import Parser, UsageError, dispatch
from . import parallel


# A million scenes is terabytes of data; beyond that the run's to-do list alone would exhaust memory.
MAX_SCENES = 1_000_000


def _parser():
    p = Parser(prog="binsim", description="Synthetic bin-picking scenes with exact 6D ground truth.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    g = sub.add_parser("generate", help="drop parts into a bin (or onto a table), shoot them, write an HDF5 dataset",
                       description="Drop parts into a bin (or lay them on a table) with pybullet, ray-cast a "
                                   "range camera and a colour camera, and write noisy scenes with exact ground "
                                   "truth to an HDF5 dataset; with --steps, change each scene (pick, assemble) "
                                   "and shoot it again, recording every change.")
    g.add_argument("--object", action="append", required=True, metavar="PART",
                   help="built-in part or set name (see 'binsim objects'; gearset = its seven parts), a sidecar "
                        ".yaml or a mesh file; repeat for mixed bins")
    g.add_argument("--scenes", type=int, default=50, help="number of scenes (default 50)")
    g.add_argument("--out", help="dataset path (default datasets/<part>.h5)")
    g.add_argument("--seed", type=int, help="dataset seed (default from the config: 0)")
    g.add_argument("--config", type=Path, help="scene config YAML (fields of configs/scene/default.yaml)")
    g.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config field, e.g. --set camera.width=640 (repeatable)")
    g.add_argument("--sensor", metavar="NAME", help="sensor preset (see 'binsim sensors') or a preset .yaml "
                                                    "(default from the config: gaussian)")
    g.add_argument("--layout", choices=["bin", "table"],
                   help="bin: dropped into a bin (default); table: laid apart on a table (configs/scene/table.yaml)")
    g.add_argument("--steps", type=int, metavar="N",
                   help="sequence: after the first frame, N changes (pick, assemble, none; sequence.changes), "
                        "each settled and shot again (default 0)")
    g.add_argument("--captures", type=int, metavar="K", help="noisy captures of every state (default 1)")
    g.add_argument("--units", choices=["m", "mm", "cm", "inch"],
                   help="unit of a mesh file (needed without a sidecar; overrides the sidecar's units)")
    g.add_argument("--ply", type=Path, metavar="DIR", help="also write each scene cloud as PLY into DIR")
    g.add_argument("--resume", action="store_true",
                   help="finish an interrupted run (same objects, config, seed, --scenes)")
    g.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parallel.add_arguments(g, "parallel scene processes, one CPU each (default: all CPUs; with Ray: all "
                              "cluster CPUs)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")

    o = sub.add_parser("objects", help="list the built-in parts (or describe given ones)")
    o.add_argument("--object", action="append", metavar="PART", help="describe this part instead")
    o.add_argument("--units", choices=["m", "mm", "cm", "inch"],
                   help="unit of a mesh file (needed without a sidecar; overrides the sidecar's units)")
    o.add_argument("--detect-symmetries", action="store_true",
                   help="detect the given parts' symmetries from their meshes and print them as sidecar YAML")
    o.add_argument("--write-sidecar", action="store_true",
                   help="with --detect-symmetries: write them into <mesh>.yaml beside a bare mesh")
    o.add_argument("--simplify", type=int, metavar="N",
                   help="write a copy of each given mesh decimated to N triangles, <mesh>-<N>.<suffix> beside it")

    b = sub.add_parser("build-cad", help="rebuild the parametric built-in parts into cad/")
    b.add_argument("out_dir", nargs="?", type=Path, help="output folder (default: the repository's cad/)")

    i = sub.add_parser("info", help="summarise a dataset file")
    i.add_argument("dataset", type=Path)

    sub.add_parser("sensors", help="list the sensor presets (configs/sensor/*.yaml)")

    v = sub.add_parser("view", help="write one self-contained HTML page showing a scene (cloud, models, rgb, depth)")
    v.add_argument("dataset", type=Path)
    v.add_argument("--scene", type=int, default=0, help="scene (sequence) number (default 0)")
    v.add_argument("--frame", type=int, default=0, help="frame of the scene's sequence (default 0)")
    v.add_argument("--capture", type=int, default=0, help="capture of that frame (default 0)")
    v.add_argument("--out", type=Path, help="HTML file (default <dataset>_<scene>_<frame>.html beside the dataset)")

    e = sub.add_parser("export-bop", help="write a dataset in the BOP format (models, depth, masks, ground truth)",
                       description="Write a binsim dataset as a BOP dataset (bop_toolkit's "
                                   "docs/bop_datasets_format.md): PLY models and models_info.json in mm, and per "
                                   "scene a uint16 depth PNG, masks and ground truth. See docs/bop.md.")
    e.add_argument("dataset", type=Path, help="binsim dataset (.h5)")
    e.add_argument("out_dir", type=Path, metavar="OUT_DIR", help="BOP dataset folder to make")
    e.add_argument("--split", default="test", help="split folder: train, val or test[_TYPE] (default test)")
    e.add_argument("--overwrite", action="store_true", help="replace an existing OUT_DIR")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _describe_symmetries(sym):
    parts = []
    if sym["discrete"]:
        parts.append(f"{len(sym['discrete'])} discrete")
    parts += [f"continuous about {[round(a, 3) for a in c['axis']]}" for c in sym["continuous"]]
    return ", ".join(parts) or "none"


_GROUP_TITLES = {"thesis": "thesis parts (Lef 2019)", "gearset": "Siemens gear set (IAOD report)"}


def cmd_objects(args):
    from .objects import builtin_groups, load_object

    if (args.detect_symmetries or args.write_sidecar) and not args.object:
        raise UsageError("--detect-symmetries: give the parts with --object")
    if args.write_sidecar and not args.detect_symmetries:
        raise UsageError("--write-sidecar: only with --detect-symmetries")
    if args.simplify is not None and (not args.object or args.simplify < 4):
        raise UsageError(f"--simplify {args.simplify}: give the meshes with --object, and at least 4 triangles")
    groups = {"given": args.object} if args.object else builtin_groups()
    for title, names in groups.items():
        models = [load_object(name, units=args.units, n_points=16, detect=not args.detect_symmetries)
                  for name in names]
        if args.detect_symmetries:
            _detect_symmetries(models, args)
            return
        if not args.object:
            print(f"{_GROUP_TITLES.get(title, title)} (--object {'NAME' if title == 'thesis' else title + ' or NAME'}):")
        print(f"  {'part':<14} {'size m (x y z)':>21} {'diameter mm':>11} {'triangles':>9} {'max/scene':>9}  "
              "symmetries")
        for m in models:
            mounts = f"; mounts onto {', '.join(a['onto'] for a in m.assemblies)}" if m.assemblies else ""
            print(f"  {m.name:<14} {_size(m):>21} {m.diameter * 1000:>11.1f} {len(m.mesh.faces):>9} {m.max_count:>9}  "
                  f"{_describe_symmetries(m.symmetries)}{mounts}")
            for note in m.notes:
                print(f"  {'':<14} note: {note}")
        if args.simplify is not None:
            _simplify(models, args.simplify)


def _detect_symmetries(models, args):
    import yaml

    from .objects import scale_symmetries
    from .symmetry_detect import describe, detect_symmetries, to_yaml

    for m in models:
        found = scale_symmetries(detect_symmetries(m.mesh), 1.0 / m.scale)  # the sidecar is in file units
        print(f"# {m.name}: {describe(found)}\n{to_yaml(found)}", end="")
        if args.write_sidecar:
            sidecar = m.source_path.with_suffix(".yaml")
            if sidecar.exists():
                raise UsageError(f"--write-sidecar: {sidecar} exists; add the symmetries above to it by hand")
            sidecar.write_text(f"# Written by binsim objects --detect-symmetries\n"
                               + yaml.safe_dump({"name": m.name, "mesh": m.source_path.name, "units": m.units_in},
                                                sort_keys=False)
                               + to_yaml(found))
            print(f"wrote {sidecar}")


def _size(model):
    """A part's bounding-box extents in metres, as both the objects table and generate's summary print them."""
    return " x ".join(f"{v:.3f}" for v in model.mesh.extents)


def _simplify(models, n):
    from .objects import read_mesh, simplify

    for m in models:
        path = m.source_path
        out = path.with_name(f"{path.stem}-{n}{path.suffix}")
        small = simplify(read_mesh(path), n)
        small.export(out)
        print(f"wrote {out}: {len(small.faces):,} triangles (units of {path.name}); give it to --object "
              f"with the same --units or a sidecar")


def _describe_workers(workers, executor):
    n = workers or "all cluster CPUs as"
    return f"{n} {executor} worker{'' if n == 1 else 's'}"


def cmd_generate(args):
    import numpy as np
    from tqdm import tqdm

    from .dataset import WriteError
    from .generate import MIN_VISIBLE, generate, prepare

    if not 1 <= args.scenes <= MAX_SCENES:
        raise UsageError(f"--scenes {args.scenes}: must be in 1..{MAX_SCENES:,} (more than any disk holds at "
                         "about 2 MB a scene)")
    if args.resume and args.overwrite:
        raise UsageError("--resume and --overwrite exclude each other")
    parallel.check_executor(args.executor, args.workers, args.address)
    workers = args.workers or (parallel.available_cpus() if args.executor == "local" else None)
    sets = list(args.set)
    for flag, field in (("steps", "sequence.steps"), ("captures", "sequence.captures")):
        if getattr(args, flag) is not None:
            sets.append(f"{field}={getattr(args, flag)}")
    setup = prepare(args.object, args.config, sets, seed=args.seed, sensor=args.sensor, units=args.units,
                    layout=args.layout)
    name = f"{'+'.join(m.name for m in setup.models)}.h5"
    if args.out and args.out.endswith(("/", os.sep)):  # a folder was meant; Path() would drop the slash
        raise UsageError(f"--out {args.out!r}: must be a file path, e.g. {args.out}{name}")
    out = Path(args.out) if args.out is not None else Path("datasets") / name
    bar = tqdm(total=args.scenes, unit="scene", disable=args.quiet, desc=f"generate {out.name}")

    def progress(info, t):
        bar.set_postfix(parts=info["parts"], s=f"{sum(t.values()):.2f}")
        bar.update()

    try:
        stats = generate(setup, out, args.scenes, resume=args.resume, overwrite=args.overwrite,
                         ply_dir=args.ply, progress=progress, workers=workers, executor=args.executor,
                         address=args.address)
    except WriteError as e:
        parts = out.with_name(out.name + ".parts")
        then = (f"finished scenes are kept in {parts}: make room, then rerun with --resume" if parts.exists()
                else "nothing was written: make room and run again")
        raise UsageError(f"cannot write {e.filename}: {e.strerror}; {then}") from None
    finally:
        bar.close()
    if stats["complete"]:
        print(f"{out} already holds this run, complete ({args.scenes} scenes); nothing written")
        return
    n = max(stats["scenes"], 1)
    parts = np.array(stats["parts"] or [0])
    print(f"wrote {out} ({stats['size_bytes'] / 1e6:.1f} MB): {args.scenes} scene{'s' * (args.scenes != 1)}"
          + (f" ({stats['resumed']} from the interrupted run)" if stats["resumed"] else ""))
    if stats["scenes"]:
        sizes = ", ".join(f"{m.name} {_size(m)} m" for m in setup.models)
        print(f"  part size        {sizes}")
        print(f"  parts per scene  {parts.mean():.1f} (min {parts.min()}, max {parts.max()}); "
              f"{stats['dropped']} dropped outside the {'table' if setup.config['layout']['type'] == 'table' else 'bin'}"
              + (f"; {stats['unsettled']} scenes hit physics.max_time" if stats["unsettled"] else ""))
        if stats["frames"] > stats["scenes"]:
            changes = ", ".join(f"{n} {kind}" for kind, n in sorted(stats["changes"].items()))
            captures = setup.config["sequence"]["captures"]
            print(f"  frames           {stats['frames']} states ({changes}), {captures} capture"
                  f"{'s' * (captures != 1)} each")
        for key, what in (("mostly_dropped", "more parts fell outside than stayed"),
                          ("none_visible", f"no part is at least {MIN_VISIBLE:.0%} visible")):
            if stats[key]:
                shown = ", ".join(map(str, sorted(stats[key])[:5])) + (", ..." if len(stats[key]) > 5 else "")
                logging.getLogger("binsim").warning("scenes %s (%d of %d): %s; check the parts' size and units "
                                                    "(binsim objects), the bin and the camera", shown,
                                                    len(stats[key]), stats["scenes"], what)
        vis = np.array(stats["visib"] or [0.0])
        print(f"  visibility       mean {vis.mean():.2f}; {np.mean(vis >= 0.1) * 100:.0f}% of parts >= 0.1")
        print(f"  seconds/scene    {(stats['physics'] + stats['render'] + stats['write']) / n:.2f} "
              f"(physics {stats['physics'] / n:.2f}, render {stats['render'] / n:.2f}, "
              f"write {stats['write'] / n:.2f}); wall {stats['wall'] / n:.2f} with "
              f"{_describe_workers(min(workers, n) if workers else None, args.executor)}")


def cmd_build_cad(args):
    from . import cad
    from .paths import CAD_DIR

    out = args.out_dir or CAD_DIR
    cad.build(out)
    print(f"wrote the built-in parts to {out}")


def cmd_info(args):
    import numpy as np

    from . import dataset

    with dataset.open(args.dataset) as ds:
        n_scenes = ds.n_scenes if isinstance(ds, dataset.Dataset) else len(ds)
        print(f"{args.dataset}: {n_scenes} scenes, created {ds.attrs.get('created', '?')}, "
              f"seed {ds.attrs.get('seed', '?')}, binsim {ds.attrs.get('binsim_version', '?')}, "
              f"format_version {ds.attrs.get('format_version', '?')}")
        for name, obj in ds.objects.items():
            print(f"  object {name}: diameter {obj.diameter * 1000:.1f} mm, {len(obj.mesh_faces)} triangles, "
                  f"symmetries {_describe_symmetries(obj.symmetries)}")
        counts = [len(s.gt_object) for s in ds]
        if isinstance(ds, dataset.Dataset) and (len(ds) != ds.n_scenes or ds.n_captures > 1):
            print(f"  sequences: {ds.n_scenes} scenes, {len(ds)} frames, {ds.n_captures} capture(s) each")
        print(f"  parts per frame {np.mean(counts):.1f} (min {min(counts)}, max {max(counts)})")
        if isinstance(ds, dataset.Dataset) and len(ds):  # a BOP directory has no HDF5 arrays
            sizes = ds.scene_bytes()
            print(f"  bytes per frame {sum(sizes.values()) / 1e6:.2f} MB: "
                  + ", ".join(f"{k} {v / 1e3:,.1f} kB" for k, v in sizes.items()))


def cmd_sensors(args):
    import re

    from . import presets
    from .sensors import depth_sigma

    print(f"{'preset':<15} {'class':<29} {'range m':>11} {'noise@1m mm':>11}  source")
    for name in presets.builtin_names():
        p = presets.resolve(name)
        lo_hi = p["geometry"]["range"]
        reach = f"{lo_hi[0]:.2f}-{lo_hi[1]:.2f}" if lo_hi else "any"
        # "Authors (year)" of the first source, else its title
        source = p["sources"][0].split(":")[0] if p["sources"] else "-"
        source = source[:source.find(")") + 1] if re.search(r"\(\d{4}\)", source) else source
        print(f"{name:<15} {p['class']:<29} {reach:>11} {depth_sigma(p, 1.0) * 1000:>11.2f}  {source}")


def cmd_export_bop(args):
    from tqdm import tqdm

    from .bop_write import DEPTH_SCALE, ENTRY, export

    bars = []  # made at the first scene, so that refused input prints no bar

    def progress(done, total):
        if not bars:
            bars.append(tqdm(total=total, unit="scene", disable=args.quiet, desc=f"export {args.out_dir.name}"))
        bars[0].update()

    try:
        stats = export(args.dataset, args.out_dir, args.split, args.overwrite, progress)
    except KeyboardInterrupt:
        # Not dispatch's "rerun with --resume": an export starts again.
        print(f"binsim: interrupted; nothing was written to {args.out_dir}", file=sys.stderr)
        raise SystemExit(130) from None
    finally:
        for bar in bars:
            bar.close()
    print(f"wrote {args.out_dir} ({stats['size_bytes'] / 1e6:.1f} MB, {stats['files']} files): "
          f"{stats['scenes']} scenes, {stats['images']} images with {stats['instances']} instances in "
          f"{args.split}/; depth_scale {DEPTH_SCALE} mm, {'rgb' if stats['rgb'] else 'no rgb'}")
    print(f"\nbop_toolkit knows it as {stats['bop_name']!r} once these lines are added to its dataset_params.py "
          f"(also in {args.out_dir / ENTRY}):\n\n{stats['dataset_params']}")


def cmd_view(args):
    from . import dataset, view

    with dataset.open(args.dataset) as ds:
        frames = ds.sequences() if hasattr(ds, "sequences") else [[i] for i in range(len(ds))]
        if not 0 <= args.scene < len(frames):
            raise UsageError(f"--scene {args.scene}: must be in 0..{len(frames) - 1} ({args.dataset} has "
                             f"{len(frames)} scenes)")
        if not 0 <= args.frame < len(frames[args.scene]):
            raise UsageError(f"--frame {args.frame}: must be in 0..{len(frames[args.scene]) - 1} (scene "
                             f"{args.scene} has {len(frames[args.scene])} frames)")
        i = frames[args.scene][args.frame]
        n_captures = getattr(ds, "n_captures", 1)
        if not 0 <= args.capture < n_captures:
            raise UsageError(f"--capture {args.capture}: must be in 0..{n_captures - 1}")
        scene = ds.capture(i, args.capture) if n_captures > 1 else ds[i]
        out = args.out or args.dataset.with_name(f"{args.dataset.stem}_{args.scene:06d}_{args.frame:03d}.html")
        view.write_page(scene, ds.objects, out, title=f"{args.dataset.name}: scene {args.scene}, frame {args.frame}"
                        + (f", capture {args.capture}" if n_captures > 1 else ""))
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB); open it in a browser")


COMMANDS = {"generate": cmd_generate, "objects": cmd_objects, "build-cad": cmd_build_cad, "info": cmd_info,
            "export-bop": cmd_export_bop, "sensors": cmd_sensors, "view": cmd_view}


def main(argv=None):
    logging.basicConfig(level=logging.INFO, format="binsim: %(message)s")
    return dispatch("binsim", _parser(), COMMANDS, argv)

if __name__ == "__main__":
    sys.exit(main())
