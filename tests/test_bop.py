import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh
from scipy.spatial.distance import pdist

from binsim import bop_format, bop_read, bop_write, dataset
from binsim.cli import main as binsim_main
from binsim.config import DEFAULT_SCENE
from binsim.schema import load_yaml
from binsim.units import pose_from_bop
from binsim.generate import generate, make_setup
from binsim.objects import load_object
from conftest import point_mesh_distances, tiny_config
from evaluate import bench, report, results, runs, score
from evaluate.estimators.preprocess import crop_scene
from evaluate.cli import main as bench_main
from evaluate.estimators import estimator_params

# Quantisation of the depth PNG (half a step of 0.1 mm), plus float32 rounding of metres near 1.5 m.
DEPTH_TOL = 0.05e-3 + 2e-7
# Poses are written with all their digits; only the mm <-> m conversion rounds.
POSE_TOL = 1e-9


@pytest.fixture(scope="module")
def peg(tmp_path_factory):
    """A cylinder off its mesh origin (mm): symmetries whose translations are not zero."""
    folder = tmp_path_factory.mktemp("peg")
    mesh = trimesh.creation.cylinder(radius=10.0, height=30.0, sections=64)
    mesh.apply_translation([15.0, 5.0, 0.0])
    mesh.export(folder / "peg.stl")
    # 180 degrees about x through the centre (15, 5, 0): t = c - R c = (0, 10, 0).
    (folder / "peg.yaml").write_text(
        "name: peg\nmesh: peg.stl\nunits: mm\nsymmetries:\n"
        "  discrete: [[1, 0, 0, 0, 0, -1, 0, 10, 0, 0, -1, 0, 0, 0, 0, 1]]\n"
        "  continuous: [{axis: [0, 0, 1], offset: [15, 5, 0]}]\n")
    return folder / "peg.yaml"


def _export(tmp_path_factory, name, sets, parts):
    root = tmp_path_factory.mktemp(name)
    setup = make_setup(tiny_config("seed=1", *sets), [load_object(p, n_points=500) for p in parts])
    generate(setup, root / f"{name}.h5", 2)
    assert binsim_main(["export-bop", str(root / f"{name}.h5"), str(root / name), "--quiet"]) == 0
    return root / f"{name}.h5", root / name


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Two tiny scenes of conrods and pipes with the default (noisy) sensor, and their BOP export."""
    return _export(tmp_path_factory, "mixed", [], ["conrod", "pipe"])


@pytest.fixture(scope="module")
def ideal(tmp_path_factory, peg):
    """Noise-free scenes (depth = exact ray cast) with three parts, one with offset symmetries."""
    return _export(tmp_path_factory, "ideal", ["sensor=ideal"], ["conrod", "pipe", str(peg)])


def _json(path):
    return json.loads(Path(path).read_text())


def _symmetry_arrays(sym):
    return (np.reshape(sym["discrete"], (-1, 16)),
            np.reshape([c["axis"] + c["offset"] for c in sym["continuous"]], (-1, 6)))


def test_export_then_import_restores_the_dataset(exported, capsys):
    h5, root = exported
    with dataset.open(h5) as a, dataset.open(root) as b, dataset.open(root / "test") as c:
        assert isinstance(b, bop_read.BopDataset) and len(a) == len(b) == len(c) == 2
        assert b.image_ids == c.image_ids == [(0, 0), (1, 0)]
        assert b.config == a.config and b.attrs["seed"] == a.attrs["seed"] and b.attrs["split"] == "test"
        assert b.obj_ids == {"conrod": 1, "pipe": 2}
        for name, oa in a.objects.items():
            ob = b.objects[name]
            assert np.allclose(ob.mesh_vertices, oa.mesh_vertices, atol=1e-11, rtol=0)  # 8 decimals of mm
            assert np.array_equal(ob.mesh_faces, oa.mesh_faces)
            assert np.array_equal(ob.model_points, oa.model_points)
            assert np.array_equal(ob.model_normals, oa.model_normals)
            assert ob.diameter == pytest.approx(oa.diameter, abs=1e-12)
            assert (ob.units_in, ob.source_sha256) == (oa.units_in, oa.source_sha256)
            for x, y in zip(_symmetry_arrays(ob.symmetries), _symmetry_arrays(oa.symmetries)):
                assert x.shape == y.shape and np.allclose(x, y, atol=1e-12, rtol=0)
        seen = set()
        for i, (sa, sb) in enumerate(zip(a, b)):
            seen |= set(sa.gt_object)
            assert sb.index == i and sb.gt_object == sa.gt_object
            assert np.array_equal(sb.K, sa.K)
            assert np.allclose(sb.T_world_camera, sa.T_world_camera, atol=POSE_TOL, rtol=0)
            assert np.allclose(sb.gt_T_camera_object, sa.gt_T_camera_object, atol=POSE_TOL, rtol=0)
            assert np.allclose(sb.gt_T_world_object, sa.gt_T_world_object, atol=POSE_TOL, rtol=0)
            assert np.array_equal(sb.visib_fract, sa.visib_fract)
            assert np.array_equal(sb.px_visib, sa.px_visib) and np.array_equal(sb.px_all, sa.px_all)
            assert np.abs(sb.depth - sa.depth).max() <= DEPTH_TOL
            assert np.array_equal(sb.pixel, sa.pixel) and np.array_equal(sb.instance, sa.instance)
            # A point moves along its ray by the depth error: |ray| * |dz|, the ray having z = 1.
            ray = np.linalg.norm(sa.points / sa.points[:, 2:], axis=1)
            assert np.all(np.linalg.norm(sb.points - sa.points, axis=1) <= ray * DEPTH_TOL + 1e-7)
            assert sa.attrs.items() <= sb.attrs.items()
            assert (sb.attrs["scene_id"], sb.attrs["im_id"]) == (i, 0)
        assert seen == {"conrod", "pipe"}
    assert binsim_main(["info", str(root)]) == 0 and "object pipe" in capsys.readouterr().out


def test_files_follow_the_bop_format(ideal):
    h5, root = ideal
    rgb = sorted(root.rglob("rgb/*.png"))  # the colour image, registered to depth (ideal: its pixels)
    assert len(rgb) == len(list(root.rglob("depth/*.png"))) > 0
    info = _json(root / "models" / "models_info.json")
    assert _json(root / "models_eval" / "models_info.json") == info
    assert sorted(info) == ["1", "2", "3"]  # conrod, peg, pipe: sorted names
    with dataset.open(h5) as data:
        names = sorted(data.objects)
        scenes = list(data)
    assert _json(root / "binsim_info.json")["objects"]["2"]["name"] == "peg"
    for key, name in zip(sorted(info), names):
        m = info[key]
        header = (root / "models" / f"obj_{int(key):06d}.ply").read_text().split("end_header")[0]
        assert "format ascii" in header and "property float nx" in header
        mesh = trimesh.load(root / "models" / f"obj_{int(key):06d}.ply", process=False)
        v = np.asarray(mesh.vertices)
        assert m["diameter"] == pytest.approx(pdist(v).max(), abs=1e-6)
        assert m["diameter"] == pytest.approx(data.objects[name].diameter * 1000, rel=1e-12)  # mm
        for axis, lo, size in zip("xyz", v.min(axis=0), np.ptp(v, axis=0)):
            assert (m[f"min_{axis}"], m[f"size_{axis}"]) == pytest.approx((lo, size), abs=1e-6)
        scale = np.abs(v).max()
        for s in m.get("symmetries_discrete", []):
            assert len(s) == 16
            T = np.reshape(s, (4, 4))
            moved = v @ T[:3, :3].T + T[:3, 3]
            assert point_mesh_distances(moved, v, mesh.faces).max() < 1e-3 * scale, f"{name}: discrete"
        for c in m.get("symmetries_continuous", []):
            axis, offset = np.asarray(c["axis"]), np.asarray(c["offset"])
            R = trimesh.transformations.rotation_matrix(1.0, axis)[:3, :3]
            moved = (v - offset) @ R.T + offset
            # Off the facets by the tessellation only (a wrong axis or an offset in m would be mm off).
            assert point_mesh_distances(moved, v, mesh.faces).max() < 2e-3 * m["diameter"], f"{name}: continuous"
    assert info["2"]["symmetries_discrete"][0][7] == pytest.approx(10.0)  # the peg's 10 mm, not 0.01
    assert info["2"]["symmetries_continuous"][0]["offset"] == pytest.approx([15.0, 5.0, 0.0])

    targets = _json(root / "test_targets_bop19.json")
    camera = _json(root / "camera.json")
    assert (camera["width"], camera["height"], camera["depth_scale"]) == (320, 256, 0.1)
    for i, scene in enumerate(scenes):
        folder = root / "test" / f"{i:06d}"
        cam = _json(folder / "scene_camera.json")["0"]
        gts = _json(folder / "scene_gt.json")["0"]
        gt_info = _json(folder / "scene_gt_info.json")["0"]
        assert set(cam) == {"cam_K", "depth_scale", "cam_R_w2c", "cam_t_w2c"} and cam["depth_scale"] == 0.1
        K = np.reshape(cam["cam_K"], (3, 3))
        assert np.array_equal(K, scene.K)
        T_w2c = pose_from_bop(cam["cam_R_w2c"], cam["cam_t_w2c"])
        assert np.allclose(T_w2c @ scene.T_world_camera, np.eye(4), atol=1e-9)
        depth = cv2.imread(str(folder / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (256, 320)
        depth_mm = depth * cam["depth_scale"]
        counts = {}
        for k, (gt, gi) in enumerate(zip(gts, gt_info)):
            assert set(gt) == {"cam_R_m2c", "cam_t_m2c", "obj_id"} and len(gt["cam_R_m2c"]) == 9
            assert len(gt["cam_t_m2c"]) == 3 and isinstance(gt["obj_id"], int)
            assert set(gi) == {"bbox_obj", "bbox_visib", "px_count_all", "px_count_valid", "px_count_visib",
                               "visib_fract"}
            if gi["visib_fract"] >= 0.1:  # bop_toolkit's targets count the instances at least 10 % visible
                counts[gt["obj_id"]] = counts.get(gt["obj_id"], 0) + 1
            mask, visib = (cv2.imread(str(folder / sub / f"000000_{k:06d}.png"), cv2.IMREAD_UNCHANGED)
                           for sub in ("mask", "mask_visib"))
            for m in (mask, visib):
                assert m.dtype == np.uint8 and m.shape == (256, 320) and set(np.unique(m)) <= {0, 255}
            mask, visib = mask > 0, visib > 0
            assert not (visib & ~mask).any()
            assert gi["px_count_all"] == mask.sum() == scene.px_all[k]
            assert gi["px_count_visib"] == visib.sum() == scene.px_visib[k]
            assert gi["px_count_valid"] == (mask & (depth > 0)).sum()
            assert gi["visib_fract"] == pytest.approx(gi["px_count_visib"] / max(gi["px_count_all"], 1), abs=1e-6)
            for box, m in ((gi["bbox_obj"], mask), (gi["bbox_visib"], visib)):
                if m.any():
                    v, u = np.nonzero(m)
                    assert box == [u.min(), v.min(), u.max() - u.min() + 1, v.max() - v.min() + 1]
            # The model [mm] moved by R (row-major) and t [mm] and ray-cast through K meets the depth PNG.
            obj = trimesh.load(root / "models" / f"obj_{gt['obj_id']:06d}.ply", process=False)
            R, t = np.reshape(gt["cam_R_m2c"], (3, 3)), np.asarray(gt["cam_t_m2c"])
            cast = o3d.t.geometry.RaycastingScene()
            cast.add_triangles(o3d.core.Tensor((obj.vertices @ R.T + t).astype(np.float32)),
                               o3d.core.Tensor(np.asarray(obj.faces, np.uint32)))
            u, v = np.meshgrid(np.arange(320), np.arange(256))
            rays = np.stack([np.zeros_like(u), np.zeros_like(u), np.zeros_like(u), (u - K[0, 2]) / K[0, 0],
                             (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1).astype(np.float32)
            z = cast.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
            hit = np.isfinite(z)
            assert (hit & mask).sum() >= 0.99 * max(mask.sum(), 1) and (hit & ~mask).sum() <= 0.01 * hit.sum()
            if visib.any():
                assert np.abs(depth_mm[visib] - z[visib]).max() <= 0.05 + 1e-3
        mine = {t["obj_id"]: t["inst_count"] for t in targets if t["scene_id"] == i}
        assert mine == counts and all(t["im_id"] == 0 for t in targets)
        assert all(set(t) == {"im_id", "inst_count", "obj_id", "scene_id"} for t in targets)
    assert sum(t["inst_count"] for t in targets) == sum(int((s.visib_fract >= 0.1).sum()) for s in scenes)


def _table(capsys, argv):
    """Rows of ``bench score``'s table: {part: (top-1, total)}."""
    capsys.readouterr()
    assert bench_main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    start = next(i for i, r in enumerate(lines) if r.startswith("| estimator | part |"))
    end = next(i for i in range(start, len(lines)) if not lines[i].startswith("|"))  # the per-part table only
    rows = [r.split("|") for r in lines[start + 2:end]]
    return {r[2].strip(): (float(r[3]), float(r[4].split()[0]), float(r[5])) for r in rows}  # total: "x (lo–hi)"


def test_bench_runs_on_a_bop_dataset_and_scores_it_like_the_h5(exported, tmp_path, capsys):
    h5, root = exported
    assert bench_main(["run", "ppf", "--data", str(root), "--out", str(tmp_path), "--no-icp", "--quiet"]) == 0
    csv = tmp_path / "ppf_mixed-test.csv"
    rows = results.read_bop_csv(csv)
    assert {(r["scene_id"], r["im_id"]) for r in rows} == {(0, 0), (1, 0)}
    assert {r["obj_id"] for r in rows} == {1, 2}
    sidecar = _json(csv.with_suffix(".json"))
    assert sidecar["image_ids"] == {"0": [0, 0], "1": [1, 0]} and len(sidecar["dataset_sha256"]) == 64
    on_bop = _table(capsys, ["score", str(csv), "--data", str(root)])
    on_h5 = _table(capsys, ["score", str(csv), "--data", str(h5)])
    assert on_bop == on_h5 and set(on_bop) == {"conrod", "pipe"}
    assert any(r[1] > 0 for r in on_bop.values())  # PPF finds parts in clean tiny scenes
    # A report reads the run's estimates back by (scene_id, im_id) and finds its dataset by hash.
    run = runs.load_run(tmp_path)
    assert len(run.hypotheses("ppf", 1)) == sum((r["scene_id"], r["im_id"]) == (1, 0) for r in rows) > 0
    assert len(report.scene_overlay_figure(run, 1).axes) >= 1


def _merge_into_one_scene(root, out):
    """The export as a published BOP dataset would hold it: both images in scene 000000, no binsim files."""
    shutil.copytree(root, out)
    shutil.rmtree(out / "binsim_model_points")
    (out / "binsim_info.json").unlink()
    first, second = out / "test" / "000000", out / "test" / "000001"
    for name in bop_format.SCENE_FILES:
        merged = {**_json(first / name), "1": _json(second / name)["0"]}
        (first / name).write_text(json.dumps(merged))
    for sub in ("depth", "mask", "mask_visib"):
        for p in (second / sub).iterdir():
            p.rename(first / sub / p.name.replace("000000", "000001", 1))
    shutil.rmtree(second)
    targets = _json(out / bop_format.TARGETS)
    (out / bop_format.TARGETS).write_text(json.dumps([{**t, "scene_id": 0, "im_id": t["scene_id"]} for t in targets]))
    return out


def test_a_plain_bop_dataset_with_many_images_per_scene(exported, tmp_path, capsys):
    h5, root = exported
    plain = _merge_into_one_scene(root, tmp_path / "plain")
    with dataset.open(h5) as a, dataset.open(plain) as b:
        assert b.image_ids == [(0, 0), (0, 1)] and b.config == {}
        assert b.obj_ids == {"obj_000001": 1, "obj_000002": 2}
        # Sampled on the mesh, as many as binsim's default.
        assert len(b.objects["obj_000001"].model_points) == load_yaml(DEFAULT_SCENE)["model_points"]
        d = point_mesh_distances(b.objects["obj_000001"].model_points, a.objects["conrod"].mesh_vertices,
                                 a.objects["conrod"].mesh_faces)
        assert np.median(d) < 1e-6 and d.max() < 1e-4  # on the surface (Open3D's distance is float32)
        names = {"conrod": "obj_000001", "pipe": "obj_000002"}
        for sa, sb in zip(a, b):
            assert sb.gt_object == [names[g] for g in sa.gt_object]
            assert np.allclose(sb.gt_T_camera_object, sa.gt_T_camera_object, atol=POSE_TOL, rtol=0)
            assert np.allclose(sb.T_world_camera, sa.T_world_camera, atol=POSE_TOL, rtol=0)
            assert len(crop_scene(sb, b.config).points) == len(sb.points)  # no bin: every point
            assert sb.attrs == {"scene_id": 0, "im_id": sb.index}
        # Estimators configured per part name fall back to their defaults for BOP's names.
        assert estimator_params("ppf", "obj_000001") == estimator_params("ppf")
        # A results CSV as any BOP tool writes it: the ground truth as estimates, time -1.
        lines = ["scene_id,im_id,obj_id,score,R,t,time"]
        for i, sa in enumerate(a):
            for name, T in zip(sa.gt_object, sa.gt_T_camera_object):
                R = " ".join(str(x) for x in T[:3, :3].ravel())
                t = " ".join(str(x) for x in T[:3, 3] * 1000)
                lines.append(f"0,{i},{b.obj_ids[names[name]]},1.0,{R},{t},-1")
    csv = tmp_path / "gt_plain-test.csv"
    csv.write_text("\n".join(lines))
    scored = _table(capsys, ["score", str(csv), "--data", str(plain)])
    assert scored == {"obj_000001": (1.0, 1.0, 1.0), "obj_000002": (1.0, 1.0, 1.0)}


def test_an_interrupted_export_leaves_nothing(exported, tmp_path, monkeypatch):
    h5, _ = exported
    out = tmp_path / "out"
    calls = []

    def fail_second(*args):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args)

    real = bop_write._write_image
    monkeypatch.setattr(bop_write, "_write_image", fail_second)
    with pytest.raises(KeyboardInterrupt):
        bop_write.export(h5, out)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    out.mkdir()
    (out / "precious").write_text("x")
    assert binsim_main(["export-bop", str(h5), str(out), "--quiet"]) == 2 and (out / "precious").exists()
    assert binsim_main(["export-bop", str(h5), str(out), "--quiet", "--overwrite"]) == 0
    assert not (out / "precious").exists() and (out / "models" / "models_info.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _broken(root, tmp_path, what):
    out = shutil.copytree(root, tmp_path / "broken")
    {"gt_info": lambda: (out / "test" / "000001" / "scene_gt_info.json").unlink(),
     "mask": lambda: (out / "test" / "000000" / "mask_visib" / "000000_000001.png").unlink(),
     "models": lambda: (shutil.rmtree(out / "models"), shutil.rmtree(out / "models_eval"))}[what]()
    return out


@pytest.mark.parametrize("what, words", [("gt_info", "scene_gt_info.json is missing"),
                                         ("mask", "000000_000001.png is missing"),
                                         ("models", "is not a BOP dataset")])
def test_broken_bop_datasets_are_one_line_and_exit_2(exported, tmp_path, capsys, what, words):
    h5, root = exported
    data = _broken(root, tmp_path, what)
    csv = tmp_path / "x_y-test.csv"
    csv.write_text("scene_id,im_id,obj_id,score,R,t,time\n")
    assert bench_main(["score", str(csv), "--data", str(data)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and words in err and "\n" not in err


@pytest.mark.parametrize("argv, words", [
    (["bench", "run", "ppf", "--data", "{tmp}"], "is not a BOP dataset"),
    (["bench", "score", "{csv}", "--data", "{root}"], "scene_id 5, im_id 0 is not an image"),
    (["binsim", "info", "{tmp}"], "is not a BOP dataset"),
    (["binsim", "export-bop", "{h5}", "{tmp}/new", "--split", "testing"], "--split 'testing'"),
    (["binsim", "export-bop", "{root}", "{tmp}/new"], "reads a binsim dataset file"),
    (["binsim", "export-bop", "{h5}", "{root}"], "--overwrite"),
])
def test_bad_input_is_one_line_and_exit_2(exported, tmp_path, capsys, monkeypatch, argv, words):
    h5, root = exported
    monkeypatch.chdir(tmp_path)
    csv = tmp_path / "x_y-test.csv"
    csv.write_text("scene_id,im_id,obj_id,score,R,t,time\n5,0,1,1,1 0 0 0 1 0 0 0 1,0 0 0,-1\n")
    argv = [a.format(tmp=tmp_path, csv=csv, root=root, h5=h5) for a in argv]
    main = {"bench": bench_main, "binsim": binsim_main}[argv[0]]
    assert main(argv[1:]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{argv[0]}: error:") and words in err and "\n" not in err


def test_test_targets_count_only_instances_at_least_10_percent_visible(tmp_path):
    """As bop_toolkit's enumerate_test_targets.py: a crowded pile's buried parts are not targets."""
    from binsim.generate import generate, make_setup
    from binsim.objects import load_object
    from conftest import tiny_config

    h5 = tmp_path / "crowded.h5"
    generate(make_setup(tiny_config("seed=2", "bin.inner=[0.3, 0.25, 0.2]", "rgb=false", count=(30, 30)),
                        [load_object("conrod", n_points=256)]), h5, 2)
    bop_write.export(h5, tmp_path / "bop")
    targets = _json(tmp_path / "bop" / "test_targets_bop19.json")
    with dataset.open(h5) as data:
        visib = [data[i].visib_fract for i in range(len(data))]
    assert any((v < 0.1).any() for v in visib)  # the case this test is about
    assert {(t["scene_id"], t["inst_count"]) for t in targets} == {(i, int((v >= 0.1).sum())) for i, v in enumerate(visib)}


def test_bop19_scores_equal_bop_toolkits_on_the_reference_export(tmp_path):
    """tests/bop_toolkit_reference.json: bop_toolkit's eval_bop19_pose on this export and these hypotheses."""
    import bop_toolkit_reference as ref

    stored = _json(ref.REFERENCE)
    h5, root, csv = ref.make_case(tmp_path)
    assert ref.scene_gt_digest(root) == stored["scene_gt_sha256"], (
        "the regenerated export is not the one bop_toolkit scored (did generation change?): rerun "
        "python tests/bop_toolkit_reference.py BOP_TOOLKIT PYTHON")
    summary = bench.score_results(root, {"ref": csv})
    ours, theirs = summary["variants"]["ref"]["bop19"], stored["scores"]
    assert ours["ar_mssd"] == pytest.approx(theirs["bop19_average_recall_mssd"], abs=1e-6)
    assert ours["ar_mspd"] == pytest.approx(theirs["bop19_average_recall_mspd"], abs=1e-6)
    # VSD renders in bop_toolkit's pixel convention (evaluate.vsd.BOP_RENDER_SHIFT); in binsim's, 0.646.
    assert ours["ar_vsd"] == pytest.approx(theirs["bop19_average_recall_vsd"], abs=1e-6)
    assert 0.2 < ours["ar_mssd"] < 0.95 and 0.2 < ours["ar_vsd"] < 0.95  # the hypotheses span the thresholds
    # The intervals' AR, from per-object counts merged scene by scene (two parts per scene), is the pooled AR.
    assert summary["variants"]["ref"]["intervals"]["ar"] == pytest.approx(ours["ar"], abs=1e-12)
    # The .h5 scores as its export does.
    assert bench.score_results(h5, {"ref": csv})["variants"]["ref"]["bop19"] == ours
    # Every pair bop_toolkit computed, to rounding: MSSD on the mesh vertices, MSPD at 640 px width.
    with dataset.open(root) as data:
        ids, images = results.dataset_ids(data)
        hyps = results.read_hypotheses(csv, ids, {im: i for i, im in enumerate(images)})
        tables = score.object_tables(data.objects)
        recs = {(i, ids[r["object"]]): (r, [k for k, g in enumerate(data[i].gt_object) if g == r["object"]])
                for i in range(len(data)) for r in score.scene_records(data[i], hyps.get(i, []), tables)}
    checked = 0
    for kind, limit in (("mssd", "mssd_max"), ("mspd", "mspd_max")):
        for scene_id, im_id, obj_id, est_id, errors in stored["errors"][kind]:
            rec, gt_rows = recs[(images.index((scene_id, im_id)), obj_id)]
            row = list(rec["bop_top"]).index(est_id)
            for gt_id, theirs_e in errors.items():
                mine = (rec["mssd"][est_id] if kind == "mssd" else rec["mspd"][row])[gt_rows.index(int(gt_id))]
                if theirs_e is not None and theirs_e < rec[limit]:
                    assert mine == pytest.approx(theirs_e, rel=1e-6, abs=1e-9)
                    checked += 1
                else:
                    assert np.isinf(mine)
    assert checked >= 15


@pytest.mark.parametrize("count, bin_inner", [((3, 3), None), ((30, 30), "[0.3, 0.25, 0.2]")])
def test_exact_ground_truth_scores_one_on_every_metric(tmp_path, count, bin_inner):
    """Also in a crowded bin, where parts less than 10 % visible are no BOP targets. As bop_toolkit's
    create_pose_results_file_from_gt.py with --min_visib_gt 0.1: the targets' poses, score 1; or every
    instance's pose scored by its visibility (BOP keeps the n best-scored per image and object)."""
    sets = ["seed=2"] + ([f"bin.inner={bin_inner}"] if bin_inner else [])
    setup = make_setup(tiny_config(*sets, count=count), [load_object("conrod", n_points=300)])
    generate(setup, tmp_path / "c.h5", 1)
    with dataset.open(tmp_path / "c.h5") as data:
        s, ids = data[0], data.obj_ids
        rows = [{"scene_id": 0, "im_id": 0, "obj_id": ids[o], "score": 1.0, "T": T, "time": 1.0}
                for o, T, v in zip(s.gt_object, s.gt_T_camera_object, s.visib_fract) if v >= 0.1]
        ranked = [{"scene_id": 0, "im_id": 0, "obj_id": ids[o], "score": float(v), "T": T, "time": 1.0}
                  for o, T, v in zip(s.gt_object, s.gt_T_camera_object, s.visib_fract)]
        hidden = int((s.visib_fract < 0.1).sum())
    assert hidden > 0 if bin_inner else hidden == 0
    results.write_bop_csv(tmp_path / "gt_c-test.csv", rows)
    results.write_bop_csv(tmp_path / "ranked_c-test.csv", ranked)
    summary = bench.score_results(tmp_path / "c.h5", {"gt": tmp_path / "gt_c-test.csv",
                                                      "ranked": tmp_path / "ranked_c-test.csv"})
    for r in summary["variants"].values():
        assert r["bop19"] == {"ar_vsd": 1.0, "ar_mssd": 1.0, "ar_mspd": 1.0, "ar": 1.0}
        assert [r["objects"]["conrod"][k] for k in ("top1", "total", "total_greedy", "ar")] == [1.0] * 4


def test_export_writes_the_bop_toolkit_registration(exported):
    _, root = exported
    entry = (root / bop_write.ENTRY).read_text()
    assert '"mixed": [1, 2],' in entry and 'elif dataset_name == "mixed":' in entry
    assert 'p["im_size"] = (320, 256)' in entry and '"mixed": 15,' in entry
    assert bop_write.bop_name("my_bin-2") == "mybin2"
