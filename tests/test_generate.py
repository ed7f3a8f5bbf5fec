import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import open3d as o3d
import pytest

from binsim import dataset, sensors
from binsim.cli import main
from binsim.generate import generate, make_scene, make_setup
from binsim.objects import load_object
from conftest import TINY_CAMERA, point_mesh_distances, tiny_config
from test_simulate import check_pile

# Few parts of each built-in part keep this fast; the crankshaft is 555 mm long.
COUNTS = {"conrod": 6, "brake_disc": 4, "pipe": 6, "crankshaft": 3}


@pytest.mark.parametrize("part", sorted(COUNTS))
def test_ground_truth_is_exact_and_the_pile_sane(part):
    cfg = tiny_config(count=(COUNTS[part], COUNTS[part]))
    model = load_object(part, n_points=256)
    setup = make_setup(cfg, [model])
    scene, _ = make_scene(setup, 0)
    assert len(scene.gt_object) + scene.attrs["n_dropped"] == COUNTS[part]
    assert np.allclose(scene.gt_T_world_object, scene.T_world_camera @ scene.gt_T_camera_object)
    check_pile([model] * len(scene.gt_object), scene.gt_T_world_object, cfg)
    check_points_on_parts(scene, model, cfg["sensor"])


def check_points_on_parts(scene, model, preset):
    """Points labelled k (for parts at least 10 % visible) lie on part k's mesh, within the sensor's noise.

    Returns the median distance of each checked part, metres.
    """
    labels = scene.instance.ravel()[scene.pixel]
    medians = []
    for k in range(len(scene.gt_object)):
        if scene.visib_fract[k] < 0.1:
            continue
        mine = scene.points[labels == k]
        T_object_camera = np.linalg.inv(scene.gt_T_camera_object[k])
        d = point_mesh_distances(mine @ T_object_camera[:3, :3].T + T_object_camera[:3, 3],
                                 model.mesh.vertices, model.mesh.faces)
        allowed = 0.0005 + sensors.depth_sigma(preset, np.median(mine[:, 2]))
        assert np.median(d) <= allowed, f"instance {k}: median {np.median(d) * 1e3:.2f} mm > {allowed * 1e3:.2f}"
        # Every point: no farther than the sensor's noise at normal incidence from the point it
        # sampled on the part (sensors.off_surface), which bounds its distance to the part.
        z = mine[:, 2].astype(np.float64)
        jitter = preset["effects"].get("lateral_jitter")
        lateral = jitter["sigma_px"] * z / preset["geometry"]["focal_px"] if jitter else 0.0
        axial = sensors.depth_sigma(preset, z, model.reflectance)
        bound = 1.05 * sensors.OFF_SURFACE_SIGMAS * np.hypot(axial, np.sqrt(2) * lateral)
        worst = int(np.argmax(d - bound))
        assert d[worst] <= bound[worst] + 2e-4, (f"instance {k}: a point {d[worst] * 1e3:.1f} mm off its part "
                                                 f"(allowed {bound[worst] * 1e3:.1f} mm)")
        medians.append(np.median(d))
    assert medians
    assert np.all((scene.visib_fract >= 0) & (scene.visib_fract <= 1))
    assert np.all(scene.px_visib <= scene.px_all)
    return medians


def _arrays(scene):
    return {k: v for k, v in vars(scene).items() if isinstance(v, np.ndarray)}


def test_same_seed_same_arrays_other_seed_other_arrays():
    model = load_object("conrod", n_points=256)
    a, _ = make_scene(make_setup(tiny_config(), [model]), 1)
    b, _ = make_scene(make_setup(tiny_config(), [model]), 1)
    c, _ = make_scene(make_setup(tiny_config("seed=9"), [model]), 1)
    for name, value in _arrays(a).items():
        assert np.array_equal(value, getattr(b, name)), name
    assert not np.array_equal(a.gt_T_world_object, c.gt_T_world_object)


def test_dataset_file_follows_the_layout(tmp_path):
    model = load_object("conrod", n_points=300)
    setup = make_setup(tiny_config(count=(2, 3)), [model])
    out = tmp_path / "d.h5"
    stats = generate(setup, out, 2, ply_dir=tmp_path / "ply")
    assert stats["scenes"] == 2 and not (tmp_path / "d.h5.parts").exists()
    with h5py.File(out, "r") as f:
        assert f.attrs["format"] == "binsim-dataset" and f.attrs["format_version"] == 3
        assert "camera" in f.attrs["config"] and f.attrs["seed"] == 0
        o = f["objects/conrod"]
        assert o["mesh_vertices"].dtype == np.float64 and o["mesh_faces"].dtype == np.int32
        assert o["model_points"].shape == (300, 3) and o["model_points"].dtype == np.float32
        assert np.isclose(o.attrs["diameter"], model.diameter)
        g = f["scenes/000001"]
        assert g.attrs["n_frames"] == 1 and g.attrs["n_captures"] == 1
        assert {"seed", "sensor", "layout"} <= set(g.attrs) and g.attrs["sensor"] == "gaussian"
        fr = g["frames/000"]
        s = fr["captures/00"]
        H, W = 256, 320
        assert s["depth"].shape == (H, W) and s["depth"].dtype == np.float32
        assert s["depth"].chunks == (H, W) and s["depth"].shuffle
        assert fr["depth_clean"].shape == (H, W) and fr["depth_clean"].dtype == np.float32
        assert s["instance"].shape == (H, W) and s["instance"].dtype == np.int16
        assert s["rgb"].shape == (H, W, 3) and s["rgb"].dtype == np.uint8
        assert "points" not in s and "pixel" not in s  # since format 2: derived from depth on read
        n, k = int((s["depth"][()] > 0).sum()), fr["gt_object"].shape[0]
        assert fr["gt_T_camera_object"].shape == (k, 4, 4) and s["visib_fract"].dtype == np.float32
        assert fr["gt_id"][()].tolist() == list(range(k)) and fr.attrs["change"] == ""
        assert {"n_dropped", "settle_steps", "settled"} <= set(fr.attrs)
    with dataset.open(out) as ds:
        assert len(ds) == 2 and set(ds.objects) == {"conrod"}
        again, _ = make_scene(setup, 1)
        for name, value in _arrays(again).items():
            assert np.array_equal(value, getattr(ds[1], name)), name
        assert ds[1].gt_object == again.gt_object and ds[1].points.shape == (n, 3)
    cloud = o3d.t.io.read_point_cloud(str(tmp_path / "ply" / "000001.ply"))
    assert cloud.point.positions.shape[0] == n
    assert np.array_equal(cloud.point["instance"].numpy().ravel(), again.instance.ravel()[again.pixel])


def _cli(tmp_path, *extra):
    return [sys.executable, "-m", "binsim.cli", "generate", "--object", "conrod", "--quiet",
            "--out", str(tmp_path / "run.h5"), "--set", "count=[2, 2]",
            *[a for s in TINY_CAMERA for a in ("--set", s)], *extra]


def test_killed_run_leaves_no_dataset_and_resumes(tmp_path):
    n = 6
    proc = subprocess.Popen(_cli(tmp_path, "--scenes", str(n)), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    parts = tmp_path / "run.h5.parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("scene_*.h5"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "run.h5").exists()
    written = len(list(parts.glob("scene_*.h5")))
    assert 2 <= written < n
    for shard in parts.glob("scene_*.h5"):  # every shard left behind is complete
        with h5py.File(shard, "r") as f:
            assert "depth" in f["scenes"][shard.stem.split("_")[1]]["frames/000/captures/00"]
    # Without --resume the user is told what to do, exit 2.
    again = subprocess.run(_cli(tmp_path, "--scenes", str(n)), capture_output=True, text=True)
    assert again.returncode == 2 and "--resume" in again.stderr
    done = subprocess.run(_cli(tmp_path, "--scenes", str(n), "--resume"), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"({written} from the interrupted run)" in done.stdout
    with dataset.open(tmp_path / "run.h5") as ds:
        assert len(ds) == n
        model = load_object("conrod", n_points=ds.config["model_points"])
        setup = make_setup(ds.config, [model])
        fresh, _ = make_scene(setup, n - 1)
        assert np.array_equal(ds[n - 1].depth, fresh.depth)


@pytest.mark.parametrize("argv, words", [
    (["generate", "--object", "conrd"], "did you mean 'conrod'"),
    (["generate", "--object", "conrod", "--set", "camera.width=0"], "camera.width"),
    (["generate", "--object", "conrod", "--scenes", "0"], "--scenes"),
    (["generate", "--object", "conrod", "--config", "nope.yaml"], "not found"),
    (["objects", "--object", "nope.stl"], "no such part or file"),
])
def test_bad_input_is_one_line_and_exit_2(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("binsim: error:") and words in err and "\n" not in err


def test_existing_dataset_is_not_overwritten_silently(tmp_path, capsys):
    out = tmp_path / "x.h5"
    out.write_bytes(b"precious")
    assert main(["generate", "--object", "conrod", "--out", str(out), "--scenes", "1"]) == 2
    assert out.read_bytes() == b"precious" and "--overwrite" in capsys.readouterr().err
