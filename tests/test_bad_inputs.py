"""The bad-input corpus (issue 17): every case ends with exit code 2 and ONE line on stderr that names
the field or value, with no traceback, and changes or leaves no file.

Cases come from tables: CLI flags of ``binsim generate/info/export-bop/objects`` and ``bench
run/score/tune/report``, config fields (scene config, ``--set``, sensor presets, the bench config,
estimator parameter files, tune grids), meshes, damaged datasets and results CSVs. The CLIs run
in-process (``main(argv)``); the inputs are made once per module. Each case runs in its own empty
working directory, so a default output (``datasets/``, ``results/``) would be seen as left behind.
"""

import hashlib
import shutil

import h5py
import numpy as np
import pytest
import trimesh

from binsim.cli import main as binsim_main
from binsim.schema import MAX_YAML_BYTES
from conftest import TINY_CAMERA
from evaluate.cli import main as bench_main

GOOD_ROW = "0,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500,0.1"
CSV_HEAD = "scene_id,im_id,obj_id,score,R,t,time"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, tiny_data):
    """Every bad input, written once: ``{name: path}`` (``data`` is a good tiny dataset)."""
    d = tmp_path_factory.mktemp("inputs")
    p = {"data": d / "conrod.h5", "dir": d}
    shutil.copy(tiny_data, p["data"])

    def text(name, body):
        p[name] = d / name
        p[name].write_text(body)

    # YAML files: scene config, bench config, sensor preset, estimator parameters, tune grid
    (d / "binary.yaml").write_bytes(bytes(range(128, 256)) * 8)
    p["binary.yaml"] = d / "binary.yaml"
    text("big.yaml", "a: 1\n" + "#" * (MAX_YAML_BYTES + 1) + "\n")
    text("list.yaml", "- 1\n- 2\n")
    text("broken.yaml", "camera: {width: [\n")
    for name, body in {
        "scene-unknown.yaml": "camera:\n  widht: 640\n",
        "scene-wall.yaml": "bin:\n  wall: -0.02\n",
        "scene-timestep.yaml": "physics:\n  timestep: 0\n",
        "scene-seed.yaml": "seed: 99999999999999999999999\n",
        "scene-sensor.yaml": "sensor: nosuch\n",
        "sensor-unknown.yaml": "name: s\nclass: generic\ngeometry: {}\neffects: {range_noise: {sigma: 0.001}}\n"
                               "colour: red\n",
        "sensor-effect.yaml": "name: s\nclass: generic\ngeometry: {}\neffects: {sparkle: {rate: 1}}\n",
        "sensor-sigma.yaml": "name: s\nclass: generic\ngeometry: {}\neffects: {range_noise: {sigma: -1}}\n",
        "sensor-param.yaml": "name: s\nclass: generic\ngeometry: {}\neffects: {range_noise: {sgima: 0.001}}\n",
        "sensor-notmap.yaml": "name: s\nclass: generic\ngeometry: {}\neffects: {range_noise: 0.001}\n",
        "bench-unknown.yaml": "tau_trans: 40\ntau_rott: 30\n",
        "bench-tau.yaml": "tau_trans: -40\n",
        "bench-rot.yaml": "tau_rot: 0\n",
        "bench-visib.yaml": "min_visib: 2\n",
        "bench-workers.yaml": "workers: 0\n",
        "bench-timeout.yaml": "timeout: -1\n",
        "bench-step.yaml": "max_sym_disc_step: 0\n",
        "params-unknown.yaml": "defaults:\n  voxel_sise: 0.05\n",
        "params-value.yaml": "defaults: 0.05\n",
        "params-section.yaml": "default:\n  voxel_size: 0.05\n",
        "params-part.yaml": "parts:\n  conrod:\n    voxel_sise: 0.05\n",
        "grid-unknown.yaml": "stages: [{name: a, defaults: {voxel_size: [0.05]}}]\nobjectiv: total\n",
        "grid-empty.yaml": "stages: []\n",
        "grid-objective.yaml": "objective: best\nstages: [{name: a, defaults: {voxel_size: [0.05]}}]\n",
        "grid-values.yaml": "stages: [{name: a, defaults: {voxel_size: 0.05}}]\n",
        "grid-stage.yaml": "stages: [{name: a, defaults: {voxel_size: [0.05]}, colour: red}]\n",
        "grid-param.yaml": "stages: [{name: a, defaults: {voxel_sise: [0.05]}}]\n",
    }.items():
        text(name, body)
    # Meshes
    (d / "empty.stl").write_bytes(b"")
    (d / "random.stl").write_bytes(np.random.default_rng(0).bytes(4096))
    trimesh.Trimesh([[0, 0, 0], [50, 0, 0], [0, 50, 0]], [[0, 1, 2]]).export(d / "triangle.stl")
    box = trimesh.creation.box([30, 20, 10])
    v = box.vertices.copy()
    v[0] = np.nan
    trimesh.Trimesh(v, box.faces, process=False).export(d / "nan.stl")
    trimesh.creation.box([30, 20, 10]).export(d / "box.stl")
    trimesh.creation.box([0.01, 0.01, 0.01]).export(d / "tiny.stl")  # 0.01 mm: implausible
    # Damaged datasets
    for name, edit in {
        "no-objects.h5": lambda f: f.__delitem__("objects"),
        "no-scenes.h5": lambda f: f.__delitem__("scenes"),
        "gap.h5": lambda f: f.__delitem__("scenes/000001"),
        "version.h5": lambda f: f.attrs.__setitem__("format_version", 999),
        "foreign.h5": lambda f: f.attrs.__setitem__("format", "other"),
        "nan-gt.h5": lambda f: f["scenes/000001/frames/000/gt_T_camera_object"].__setitem__((0, 0, 0), np.nan),
    }.items():
        shutil.copy(tiny_data, d / name)
        with h5py.File(d / name, "r+") as f:
            edit(f)
    raw = bytearray(p["data"].read_bytes())
    raw[: 8] = b"\x00" * 8  # the HDF5 signature
    (d / "signature.h5").write_bytes(raw)
    raw = bytearray(p["data"].read_bytes())
    for i in range(0, len(raw), 97):  # bit flips everywhere past the superblock
        if i > 512:
            raw[i] ^= 0x10
    (d / "bitflip.h5").write_bytes(raw)
    (d / "empty.h5").write_bytes(b"")
    text("text.h5", "not a dataset\n")
    # Results CSVs
    for name, rows in {
        "nocols.csv": ["scene_id,im_id,score", "0,0,1.0"],
        "objid.csv": [CSV_HEAD, "0,0,7,1.0,1 0 0 0 1 0 0 0 1,0 0 500,0.1"],
        "scene.csv": [CSV_HEAD, "9,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500,0.1"],
        "imid.csv": [CSV_HEAD, "0,3,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500,0.1"],
        "sceneword.csv": [CSV_HEAD, GOOD_ROW, "one,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500,0.1"],
        "short.csv": [CSV_HEAD, GOOD_ROW, "0,0"],
        "empty.csv": [],
        "good.csv": [CSV_HEAD, GOOD_ROW],
    }.items():
        text(name, "\n".join(rows) + "\n")
    (d / "binary.csv").write_bytes(bytes(range(256)) * 4)
    # A run folder without a summary, and one whose summary is not JSON
    (d / "run-empty").mkdir()
    (d / "run-badjson").mkdir()
    (d / "run-badjson" / "summary.json").write_text("{not json")
    return p


def _tree(*roots):
    """Every file under ``roots`` with its size, mtime and digest: what a case must leave as it found."""
    out = {}
    for root in roots:
        for f in sorted(root.rglob("*")):
            if f.is_file():
                out[str(f)] = (f.stat().st_size, f.stat().st_mtime_ns, hashlib.md5(f.read_bytes()).hexdigest())
            else:
                out[str(f)] = "dir"
    return out


SETS = [a for s in TINY_CAMERA + ["count=[1, 1]"] for a in ("--set", s)]


def generate(*extra):
    return ("binsim", ["generate", "--object", "conrod", "--scenes", "1", "--out", "{out}/d.h5", "--quiet",
                       "--workers", "1", *SETS, *extra])


def gen_set(item):
    return generate("--set", item)


def run(*extra, est="fgr"):
    return ("bench", ["run", *([est] if est else []), "--data", "{data}", "--out", "{out}/run", "--quiet",
                      "--workers", "1", "--no-icp", *extra])


def score(csv, *extra):
    return ("bench", ["score", csv, "--data", "{data}", *extra])


def tune(*extra, est="fgr"):
    return ("bench", ["tune", est, "--data", "{data}", "--out", "{out}/tune", "--quiet", "--workers", "1",
                      "--scenes", "0:1", *extra])


# (case id, (program, argv), words the one line must hold)
CASES = [
    # binsim generate: flags
    ("scenes-0", generate("--scenes", "0"), "--scenes 0"),
    ("scenes-neg", generate("--scenes", "-3"), "--scenes -3"),
    ("scenes-word", generate("--scenes", "many"), "'many'"),
    ("scenes-float", generate("--scenes", "1.5"), "'1.5'"),
    ("seed-neg", generate("--seed", "-1"), "'seed' = -1"),
    ("seed-huge", generate("--seed", "99999999999999999999999"), "99999999999999999999999"),
    ("seed-word", generate("--seed", "x"), "'x'"),
    ("workers-0", generate("--workers", "0"), "--workers 0"),
    ("workers-word", generate("--workers", "all"), "'all'"),
    ("executor", generate("--executor", "dask"), "'dask'"),
    ("address-local", generate("--address", "ray://head:10001"), "--address"),
    ("ray-client", generate("--executor", "ray", "--address", "ray://127.0.0.1:10001"), "ray[client]"),
    ("units", generate("--units", "parsec"), "'parsec'"),
    ("object-unknown", ("binsim", ["generate", "--object", "conrad", "--out", "{out}/d.h5"]), "conrad"),
    ("object-twice", generate("--object", "conrod"), "distinct names"),
    ("object-missing", ("binsim", ["generate", "--out", "{out}/d.h5"]), "--object"),
    ("flag-unknown", generate("--colour", "red"), "--colour"),
    ("out-empty", generate("--out", ""), "'.' is a directory"),
    ("out-folder", generate("--out", "{out}/newdir/"), "must be a file path"),
    ("out-is-dir", generate("--out", "{dir}"), "is a directory"),
    ("resume-overwrite", generate("--resume", "--overwrite"), "--resume and --overwrite"),
    ("sensor-unknown", generate("--sensor", "kinect-v9"), "kinect-v9"),
    ("sensor-missing-file", generate("--sensor", "{dir}/nosuch.yaml"), "nosuch.yaml"),
    ("sensor-binary", generate("--sensor", "{dir}/binary.yaml"), "binary.yaml"),
    ("sensor-big", generate("--sensor", "{dir}/big.yaml"), "big.yaml"),
    ("sensor-list", generate("--sensor", "{dir}/list.yaml"), "list.yaml"),
    ("sensor-broken", generate("--sensor", "{dir}/broken.yaml"), "broken.yaml"),
    ("sensor-field", generate("--sensor", "{dir}/sensor-unknown.yaml"), "colour"),
    ("sensor-effect", generate("--sensor", "{dir}/sensor-effect.yaml"), "sparkle"),
    ("sensor-sigma", generate("--sensor", "{dir}/sensor-sigma.yaml"), "sigma"),
    ("sensor-param", generate("--sensor", "{dir}/sensor-param.yaml"), "sgima"),
    ("sensor-notmap", generate("--sensor", "{dir}/sensor-notmap.yaml"), "range_noise"),
    ("config-missing", generate("--config", "{dir}/nosuch.yaml"), "nosuch.yaml"),
    ("config-binary", generate("--config", "{dir}/binary.yaml"), "binary.yaml"),
    ("config-big", generate("--config", "{dir}/big.yaml"), "big.yaml"),
    ("config-list", generate("--config", "{dir}/list.yaml"), "list.yaml"),
    ("config-broken", generate("--config", "{dir}/broken.yaml"), "broken.yaml"),
    ("config-dir", generate("--config", "{dir}"), "directory"),
    ("config-unknown", generate("--config", "{dir}/scene-unknown.yaml"), "camera.widht"),
    ("config-wall", generate("--config", "{dir}/scene-wall.yaml"), "'bin.wall' = -0.02"),
    ("config-timestep", generate("--config", "{dir}/scene-timestep.yaml"), "physics.timestep"),
    ("config-seed", generate("--config", "{dir}/scene-seed.yaml"), "seed"),
    ("config-sensor", generate("--config", "{dir}/scene-sensor.yaml"), "nosuch"),
    ("ply-is-file", generate("--ply", "{dir}/box.stl"), "box.stl"),
    # binsim generate: meshes
    *[(f"mesh-{m}", generate("--object", f"{{dir}}/{m}.stl", "--units", "mm"), f"{m}.stl")
      for m in ("empty", "random", "triangle", "nan", "tiny")],
    ("mesh-missing", generate("--object", "{dir}/nosuch.stl", "--units", "mm"), "nosuch.stl"),
    ("mesh-no-units", ("binsim", ["generate", "--object", "{dir}/box.stl", "--out", "{out}/d.h5"]), "units"),
    ("mesh-suffix", generate("--object", "{dir}/list.yaml"), "list.yaml"),
    # binsim generate --set: one table of fields and values
    *[(f"set-{item}", gen_set(item), words) for item, words in [
        ("camera.width=0", "'camera.width' = 0"),
        ("camera.width=-5", "'camera.width' = -5"),
        ("camera.width=wide", "'camera.width' = 'wide'"),
        ("camera.width=1.5", "'camera.width' = 1.5"),
        ("camera.width=true", "'camera.width' = True"),
        ("camera.width=null", "'camera.width' = None"),
        ("camera.height=99999999", "'camera.height' = 99999999"),
        ("camera.fx=0", "'camera.fx' = 0"),
        ("camera.fy=-1", "'camera.fy' = -1"),
        ("camera.fx=.nan", "'camera.fx' = nan"),
        ("camera.fx=.inf", "'camera.fx' = inf"),
        ("camera.cx=-10", "camera.cx"),
        ("camera.cy=100000", "camera.cy"),
        ("camera.look_at=[0,0,1.5]", "look_at must differ from position"),
        ("camera.up=[0,0,1]", "up must not be zero or parallel"),
        ("camera.position=[1,2]", "camera.position"),
        ("camera.position=[0,0,0]", "look_at must differ from position"),
        ("camera.position=far", "camera.position"),
        ("camera.widht=640", "camera.widht"),
        ("count=[3,1]", "count"),
        ("count=[0,0]", "count"),
        ("count=[1,2,3]", "count"),
        ("count=many", "count"),
        ("count=[-1,2]", "count"),
        ("bin.inner=[0,1,1]", "bin.inner"),
        ("bin.inner=[1,1]", "bin.inner"),
        ("bin.wall=-1", "'bin.wall' = -1"),
        ("bin.friction=-1", "bin.friction"),
        ("bin.reflectance=2", "bin.reflectance"),
        ("bin.specular=-0.1", "bin.specular"),
        ("bin.mesh=/nonexistent/bin.stl", "bin.stl"),
        ("bin.inner.x=1", "bin.inner"),
        ("bin.colour=red", "bin.colour"),
        ("physics.timestep=0", "physics.timestep"),
        ("physics.max_time=-1", "physics.max_time"),
        ("physics.solver_iterations=0", "physics.solver_iterations"),
        ("physics.settle_window=0", "physics.settle_window"),
        ("physics.freeze_at_rest=maybe", "physics.freeze_at_rest"),
        ("physics.spawn_clearance=-1", "physics.spawn_clearance"),
        ("physics.max_spawn_attempts=0", "physics.max_spawn_attempts"),
        ("seed=-1", "'seed' = -1"),
        ("seed=1.5", "'seed' = 1.5"),
        ("model_points=0", "model_points"),
        ("nosuch=1", "nosuch"),
        ("=5", "'=5'"),
        ("camera.width", "'camera.width'"),
        ("camera.width=[", "'camera.width=['"),
        ("sensor=nosuch", "nosuch"),
        ("sensor.effects.range_noise.sigma=-1", "sigma"),
        ("sensor.effects.range_noise.sigma=x", "sigma"),
        ("sensor.effects.nosuch.x=1", "nosuch"),
        ("sensor.effects.range_noise.sgima=1", "sgima"),
        ("sensor.colour=red", "colour"),
        ("camera=640", "camera"),
    ]],
    ("set-effect-then-field", generate("--set", "sensor.effects.range_noise=false",
                                       "--set", "sensor.effects.range_noise.sigma=0.1"),
     "'sensor.effects.range_noise' = False"),
    # binsim info / export-bop / objects: damaged datasets and meshes
    *[(f"info-{name}", ("binsim", ["info", f"{{dir}}/{name}"]), name) for name in (
        "no-objects.h5", "no-scenes.h5", "gap.h5", "version.h5", "foreign.h5", "nan-gt.h5", "signature.h5",
        "bitflip.h5", "empty.h5", "text.h5", "nosuch.h5")],
    *[(f"export-{name}", ("binsim", ["export-bop", f"{{dir}}/{name}", "{out}/bop", "--quiet"]), name)
      for name in ("no-objects.h5", "gap.h5", "version.h5", "nan-gt.h5", "signature.h5", "bitflip.h5",
                   "empty.h5", "text.h5", "nosuch.h5")],
    ("export-split", ("binsim", ["export-bop", "{data}", "{out}/bop", "--split", "Test set"]), "Test set"),
    ("export-exists", ("binsim", ["export-bop", "{data}", "{dir}/run-empty", "--quiet"]), "run-empty"),
    *[(f"objects-{m}", ("binsim", ["objects", "--object", f"{{dir}}/{m}.stl", "--units", "mm"]), f"{m}.stl")
      for m in ("empty", "random", "triangle", "nan", "tiny", "nosuch")],
    ("objects-unknown", ("binsim", ["objects", "--object", "crankshift"]), "crankshift"),
    ("objects-units", ("binsim", ["objects", "--units", "feet"]), "'feet'"),
    ("command-unknown", ("binsim", ["frobnicate"]), "frobnicate"),
    # bench run
    ("run-estimator", run(est="ppff"), "ppff"),
    ("run-no-data", run("--data", "{dir}/nosuch.h5"), "nosuch.h5"),
    *[(f"run-{name}", run("--data", f"{{dir}}/{name}"), name)
      for name in ("no-objects.h5", "gap.h5", "version.h5", "signature.h5", "text.h5", "empty.h5")],
    ("run-nan-gt", run("--data", "{dir}/nan-gt.h5"), "nan-gt.h5"),
    *[(f"run-scenes-{s}", run("--scenes", s), s) for s in ("x", "0:99", "5", "-1", "2-0-1", "a:b")],
    ("run-workers-0", run("--workers", "0"), "--workers 0"),
    ("run-timeout-word", run("--timeout", "soon"), "'soon'"),
    ("run-timeout-0", run("--timeout", "0"), "'--timeout' = 0.0"),
    ("run-timeout-neg", run("--timeout", "-5"), "'--timeout' = -5.0"),
    ("run-timeout-nan", run("--timeout", "nan"), "'--timeout' = nan"),
    ("run-executor", run("--executor", "spark"), "'spark'"),
    ("run-address", run("--address", "ray://head:10001"), "--address"),
    ("run-resume-overwrite", run("--resume", "--overwrite"), "--resume and --overwrite"),
    *[(f"run-config-{name}", run("--config", f"{{dir}}/{name}"), words) for name, words in [
        ("nosuch.yaml", "nosuch.yaml"), ("binary.yaml", "binary.yaml"), ("big.yaml", "big.yaml"),
        ("list.yaml", "list.yaml"), ("broken.yaml", "broken.yaml"), ("bench-unknown.yaml", "tau_rott"),
        ("bench-tau.yaml", "'tau_trans' = -40"), ("bench-rot.yaml", "'tau_rot' = 0"),
        ("bench-visib.yaml", "'min_visib' = 2"), ("bench-workers.yaml", "'workers' = 0"),
        ("bench-timeout.yaml", "'timeout' = -1"), ("bench-step.yaml", "max_sym_disc_step")]],
    *[(f"run-params-{name}", run("--params", f"{{dir}}/{name}"), words) for name, words in [
        ("nosuch.yaml", "nosuch.yaml"), ("binary.yaml", "binary.yaml"), ("big.yaml", "big.yaml"),
        ("list.yaml", "list.yaml"), ("params-unknown.yaml", "voxel_sise"), ("params-value.yaml", "defaults"),
        ("params-section.yaml", "default"), ("params-part.yaml", "voxel_sise"), ("box.stl", "box.stl")]],
    ("run-params-name", run("--params", "ppf={dir}/params-value.yaml"), "'ppf'"),
    # bench score
    *[(f"score-{name}", score(f"{{dir}}/{name}"), words) for name, words in [
        ("nosuch.csv", "nosuch.csv"), ("nocols.csv", "missing columns"), ("objid.csv", "obj_id 7"),
        ("scene.csv", "scene_id 9"), ("imid.csv", "im_id 3"), ("sceneword.csv", "'one'"),
        ("empty.csv", "empty.csv"), ("binary.csv", "binary.csv")]],
    *[(f"score-data-{name}", score(f"{{dir}}/objid.csv", "--data", f"{{dir}}/{name}"), name)
      for name in ("no-objects.h5", "gap.h5", "version.h5", "signature.h5", "nosuch.h5")],
    ("score-nan-gt", ("bench", ["score", "{dir}/good.csv", "--data", "{dir}/nan-gt.h5"]), "nan-gt.h5"),
    ("score-config", score("{dir}/short.csv", "--config", "{dir}/bench-tau.yaml"), "tau_trans"),
    ("score-config-binary", score("{dir}/short.csv", "--config", "{dir}/binary.yaml"), "binary.yaml"),
    ("score-no-data", ("bench", ["score", "{dir}/short.csv"]), "--data"),
    ("score-same-method", ("bench", ["score", "{dir}/short.csv", "{dir}/short.csv", "--data", "{data}"]),
     "both name method 'short'"),
    # bench tune
    ("tune-estimator", tune(est="fgrr"), "fgrr"),
    ("tune-variant", tune(est="fgr+icp"), "fgr+icp"),
    ("tune-part", tune("--part", "pipe"), "pipe"),
    ("tune-objective", tune("--objective", "best"), "best"),
    ("tune-scenes", tune("--scenes", "0:99"), "0:99"),
    ("tune-data", tune("--data", "{dir}/gap.h5"), "gap.h5"),
    ("tune-workers", tune("--workers", "0"), "--workers 0"),
    ("tune-resume-overwrite", tune("--resume", "--overwrite"), "--resume and --overwrite"),
    ("tune-config", tune("--config", "{dir}/bench-rot.yaml"), "tau_rot"),
    *[(f"tune-grid-{name}", tune("--grid", f"{{dir}}/{name}"), words) for name, words in [
        ("nosuch.yaml", "nosuch.yaml"), ("binary.yaml", "binary.yaml"), ("big.yaml", "big.yaml"),
        ("list.yaml", "list.yaml"), ("grid-unknown.yaml", "objectiv"), ("grid-empty.yaml", "stages"),
        ("grid-objective.yaml", "'best'"), ("grid-values.yaml", "voxel_size"), ("grid-stage.yaml", "colour"),
        ("grid-param.yaml", "voxel_sise")]],
    # bench report
    ("report-missing", ("bench", ["report", "{dir}/nosuch-run", "--out", "{out}/rep"]), "nosuch-run"),
    ("report-not-run", ("bench", ["report", "{dir}/run-empty", "--out", "{out}/rep"]), "run-empty"),
    ("report-bad-json", ("bench", ["report", "{dir}/run-badjson", "--out", "{out}/rep"]), "summary.json"),
    ("report-formats", ("bench", ["report", "{dir}/run-empty", "--formats", "gif", "--out", "{out}/rep"]),
     "gif"),
    ("report-scenes", ("bench", ["report", "{dir}/run-empty", "--scenes", "x", "--out", "{out}/rep"]), "'x'"),
    ("bench-command", ("bench", ["frobnicate"]), "frobnicate"),
]


@pytest.mark.parametrize("argv, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(argv, words, inputs, tmp_path, monkeypatch, capsys):
    prog, args = argv
    out = tmp_path / "out"
    out.mkdir()
    args = [a.format(out=out, dir=inputs["dir"], data=inputs["data"]) for a in args]
    monkeypatch.chdir(tmp_path)
    before = _tree(inputs["dir"], tmp_path)
    capsys.readouterr()
    code = (binsim_main if prog == "binsim" else bench_main)(args)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"{prog}") and ": error: " in lines[0], err
    assert words in lines[0], err
    assert _tree(inputs["dir"], tmp_path) == before


def test_the_corpus_has_at_least_150_cases():
    assert len(CASES) >= 150
    assert len({c[0] for c in CASES}) == len(CASES)
