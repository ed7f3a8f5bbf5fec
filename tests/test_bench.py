import json
from pathlib import Path

import numpy as np
import pytest

from binsim import dataset
from evaluate import bench, results
from evaluate.cli import main

PLUGINS = Path(__file__).parent / "plugins"


@pytest.fixture
def plugins(monkeypatch):
    """The test estimators' entry points on sys.path; the registry they join is restored after."""
    import evaluate.estimators as est_mod

    monkeypatch.syspath_prepend(str(PLUGINS))
    monkeypatch.setattr(est_mod, "_REGISTRY", dict(est_mod._REGISTRY))


@pytest.mark.parametrize("name, status", [("faulty", "error"), ("crashing", "error"), ("hanging", "timeout")])
def test_a_bad_scene_costs_one_scene_not_the_run(tiny_data, tmp_path, plugins, name, status):
    summary = bench.run_benchmark([name], tiny_data, tmp_path, timeout=6, with_icp=False)
    sidecar = json.loads(next(tmp_path.glob(f"{name}_*.json")).read_text())
    assert {i: s["status"] for i, s in sidecar["scenes"].items()} == {"0": "ok", "1": status, "2": "ok"}
    assert summary["variants"][name]["scenes"] == {"ok": 2, "no pose": 0, "error": int(status == "error"),
                                                   "timeout": int(status == "timeout")}
    if name == "faulty":
        assert "estimator exploded" in sidecar["scenes"]["1"]["error"]
    rows = results.read_bop_csv(next(tmp_path.glob(f"{name}_*.csv")))
    assert sorted({r["scene_id"] for r in rows}) == [0, 2]


def test_a_scene_answered_without_any_pose_is_counted_as_no_pose(tiny_data, tmp_path, plugins):
    summary = bench.run_benchmark(["blind"], tiny_data, tmp_path, with_icp=False)
    figures = summary["variants"]["blind"]
    assert figures["scenes"] == {"ok": 0, "no pose": 3, "error": 0, "timeout": 0}
    assert figures["misses"]["conrod"] == 9  # pick-and-remove asks once per part: 3 parts a scene
    assert "| 0/3/0/0 |" in (tmp_path / "summary.md").read_text()


def test_run_writes_bop_results_scores_and_resumes(tiny_data, tmp_path):
    first = bench.run_benchmark(["ppf"], tiny_data, tmp_path, scenes="0:2")
    assert first["scenes"] == [0, 1]
    with pytest.raises(Exception, match="--resume"):
        bench.run_benchmark(["ppf"], tiny_data, tmp_path)
    full = bench.run_benchmark(["ppf"], tiny_data, tmp_path, resume=True)
    progress = (tmp_path / "ppf.progress.jsonl").read_text().splitlines()
    assert len(progress) == 3  # scenes 0 and 1 were not estimated again
    # A resume with nothing left re-scores and keeps what the sidecars recorded (no fit happens).
    sidecar = json.loads((tmp_path / "ppf_conrod-test.json").read_text())
    assert sidecar["fit_time"]["conrod"] > 0
    bench.run_benchmark(["ppf"], tiny_data, tmp_path, resume=True)
    assert json.loads((tmp_path / "ppf_conrod-test.json").read_text())["fit_time"] == sidecar["fit_time"]
    for variant in ("ppf", "ppf+icp"):
        r = full["variants"][variant]
        assert r["scenes"] == {"ok": 3, "no pose": 0, "error": 0, "timeout": 0}
        assert 0.5 <= r["objects"]["conrod"]["total"] <= 1.0  # clean, fully visible parts
    csv = tmp_path / "ppf_conrod-test.csv"
    header = csv.read_text().splitlines()[0]
    assert header == "scene_id,im_id,obj_id,score,R,t,time"
    rows = results.read_bop_csv(csv)
    R = np.array([r["T"][:3, :3] for r in rows])
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-6)
    # A fresh run gives the same numbers: the estimates are deterministic.
    again = bench.run_benchmark(["ppf"], tiny_data, tmp_path / "again", with_icp=False)
    figures = ("top1", "total", "ar_mssd", "median_te", "median_re")
    a, b = again["variants"]["ppf"]["objects"]["conrod"], full["variants"]["ppf"]["objects"]["conrod"]
    assert [a[k] for k in figures] == [b[k] for k in figures]
    # Scenes without estimates score zero.
    empty = bench.score_variants(tiny_data, {"none": {i: [] for i in range(3)}})
    assert empty["variants"]["none"]["objects"]["conrod"]["total"] == 0.0
    assert full["vsd_delta_mm"] == 15.0 and "VSD with delta 15 mm" in (tmp_path / "summary.md").read_text()


def test_a_dataset_named_itodd_is_scored_with_bop_toolkits_vsd_delta_of_5_mm(tiny_data, tmp_path):
    import shutil

    from evaluate.score import object_tables, scene_records

    itodd = tmp_path / "itodd.h5"
    shutil.copy(tiny_data, itodd)
    with dataset.open(itodd) as data:
        scene = data[0]
        # Every instance's pose pushed 10 mm away from the camera: its surface is 10 mm behind the
        # test depth, within a 15 mm tolerance but not within 5 mm, so VSD differs.
        T = scene.gt_T_camera_object.copy()
        T[:, 2, 3] += 0.010
        hyps = [("conrod", t, 1.0) for t in T]
        tables = object_tables(data.objects)
        vsd = {delta: np.concatenate([r["vsd"].ravel() for r in scene_records(scene, hyps, tables, vsd_delta=delta)])
               for delta in (5.0, 15.0)}
    assert np.abs(vsd[5.0] - vsd[15.0]).max() > 0.01  # the visibility masks, and so the errors, differ
    rows = [{"scene_id": 0, "im_id": 0, "obj_id": 1, "score": 1.0, "T": t, "time": 1.0} for t in T]
    results.write_bop_csv(tmp_path / "pushed_itodd-test.csv", rows)
    scored = bench.score_results(itodd, {"pushed": tmp_path / "pushed_itodd-test.csv"}, scenes=[0])
    assert scored["vsd_delta_mm"] == 5.0 and "VSD with delta 5 mm" in bench.summary_table(scored)


def test_score_cli_matches_run(tiny_data, tmp_path, capsys):
    bench.run_benchmark(["ppf"], tiny_data, tmp_path, with_icp=False)
    table = (tmp_path / "summary.md").read_text().splitlines()[2]
    capsys.readouterr()
    assert main(["score", str(tmp_path / "ppf_conrod-test.csv"), "--data", str(tiny_data)]) == 0
    out = capsys.readouterr().out.splitlines()
    # It says what it scored: the scenes the sidecar holds, and the ground truth they were checked against.
    assert out[0].startswith(f"ppf: scored scenes 0..2 (3 scenes) of {tiny_data} (sidecar)")
    scored = out[out.index("") + 3].split("|")
    # Same estimator, part, top-1 and recalls as the run's summary.md (the terminal's table is the compact one).
    full = table.split("|")
    assert scored[1:4] == full[1:4] and scored[4].split()[0] == full[4].strip() and scored[5] == full[5]
    table_lines = out[out.index("") + 1:-1]  # the last line names where the full table is
    assert out[-1].startswith("Every column: ") and all(len(x) <= bench.summary.COMPACT_WIDTH for x in table_lines)
    # The progress callback (the bar of bench score) hears of every scene, chunk by chunk, in order of ending.
    heard = []
    bench.score_results(tiny_data, {"ppf": tmp_path / "ppf_conrod-test.csv"}, progress=lambda n, t: heard.append((n, t)))
    assert sum(n for n, _ in heard) == 3 and {t for _, t in heard} == {3} and len(heard) == 3


@pytest.mark.parametrize("argv, words", [
    (["run", "pff", "--data", "x.h5"], "did you mean 'ppf'"),
    (["run", "ppf", "--data", "missing.h5"], "dataset not found"),
    (["score", "missing.csv", "--data", "missing.h5"], "not found"),
])
def test_bad_input_is_one_line_and_exit_2(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("x.h5").write_bytes(b"")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and words in err and "\n" not in err


def test_a_parameter_the_estimator_refuses_is_one_line_and_exit_2(tiny_data, tmp_path, capsys):
    params = tmp_path / "bad.yaml"
    params.write_text("defaults:\n  n_angles: 100\n")
    argv = ["run", "ppf", "--data", str(tiny_data), "--out", str(tmp_path / "run"), "--params", str(params),
            "--no-icp", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == "bench: error: ppf: n_angles 100: must be an integer in 2..64"


def test_scene_ranges():
    assert bench.parse_scenes("0:3", 10) == [0, 1, 2]
    assert bench.parse_scenes("2-4,7", 10) == [2, 3, 4, 7]
    assert bench.parse_scenes(None, 2) == [0, 1]
    with pytest.raises(Exception, match="out of range"):
        bench.parse_scenes("12", 10)


@pytest.mark.parametrize("mutual", [True, False])
def test_pick_and_remove_goes_on_until_no_instance_is_left(tiny_data, tmp_path, mutual):
    # Algorithm 5's mutual filter leaves FGR little to register on these tiny clouds (on the piles
    # before exact contact, nothing: every call missed); without it some calls return a pose. Either
    # way each instance is picked or missed once.
    params = tmp_path / "fgr.yaml"
    params.write_text(f"defaults: {{mutual_filter: {str(mutual).lower()}}}\nparts: {{}}\n")
    summary = bench.run_benchmark(["fgr"], tiny_data, tmp_path / "run", with_icp=False, params_files=[params])
    sidecar = json.loads(next((tmp_path / "run").glob("fgr_*.json")).read_text())
    picks = {}
    for r in results.read_bop_csv(next((tmp_path / "run").glob("fgr_*.csv"))):
        picks[r["scene_id"]] = picks.get(r["scene_id"], 0) + 1
    misses = {int(i): s.get("misses", {}).get("conrod", 0) for i, s in sidecar["scenes"].items()}
    assert all(picks.get(i, 0) + misses[i] == 3 for i in range(3))  # 3 conrods per scene
    assert mutual or sum(misses.values()) < 9
    figures = summary["variants"]["fgr"]
    assert figures["misses"] == {"conrod": sum(misses.values())}
    conrod = figures["objects"]["conrod"]
    assert conrod["instances_all"] == 9 and conrod["instances"] <= 9
    for key in ("total", "total_greedy", "total_all", "total_greedy_all"):
        assert 0 <= conrod[key] <= 1
    head = (tmp_path / "run" / "summary.md").read_text().splitlines()[0]
    for column in ("total recall, Hungarian", "total recall, greedy", "total Hungarian, all instances",
                   "total greedy, all instances", "misses"):
        assert column in head


def test_params_files_name_their_estimator(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("defaults: {}\nparts: {}\n")
    assert bench.parse_params_files([str(p)], ["fgr"]) == {"fgr": p}
    assert bench.parse_params_files([f"fgr={p}", f"ransac={p}"], ["fgr", "ransac"]) == {"fgr": p, "ransac": p}
    for items, words in (([str(p)], "name the estimator"), ([f"ppf={p}"], "must be one of the estimators run"),
                         ([f"fgr={p}", f"fgr={p}"], "once"), ([f"fgr={tmp_path}/no.yaml"], "existing .yaml")):
        with pytest.raises(Exception, match=words):
            bench.parse_params_files(items, ["fgr", "ransac"])


def test_resettled_protocol_makes_one_pick_per_frame_of_a_pick_sequence(tmp_path):
    """On a pick sequence, ``resettled`` asks a single-pose estimator once per frame; ``deleted`` once per instance."""
    from binsim.generate import generate, make_setup
    from binsim.objects import load_object
    from conftest import tiny_config

    data = tmp_path / "picks.h5"
    setup = make_setup(tiny_config("sequence.steps=2", "sensor=ideal", "rgb=false", count=(3, 3)),
                       [load_object("conrod", n_points=500)])
    generate(setup, data, 2)
    params = tmp_path / "fgr.yaml"
    params.write_text("defaults: {mutual_filter: false}\nparts: {}\n")
    picks, summaries = {}, {}
    for protocol in ("deleted", "resettled"):
        out = tmp_path / protocol
        summaries[protocol] = bench.run_benchmark(["fgr"], data, out, with_icp=False, params_files=[params],
                                                  protocol=protocol)
        sidecar = json.loads(next(out.glob("fgr_*.json")).read_text())
        assert sidecar["protocol"] == protocol
        misses = {tuple(sidecar["image_ids"][i]): s.get("misses", {}).get("conrod", 0)
                  for i, s in sidecar["scenes"].items()}
        calls = dict(misses)
        for r in results.read_bop_csv(next(out.glob("fgr_*.csv"))):
            calls[(r["scene_id"], r["im_id"])] += 1
        picks[protocol] = calls
    with dataset.open(data) as d:
        parts = {d.image_ids[i]: len(d[i].gt_object) for i in range(len(d))}
    assert len(parts) == 6 and sorted(set(parts.values())) == [1, 2, 3]  # 3, 2, 1 conrods: one picked per step
    assert picks["deleted"] == parts
    assert picks["resettled"] == {image: 1 for image in parts}
    for s in summaries.values():
        assert 0 <= s["variants"]["fgr"]["objects"]["conrod"]["precision"] <= 1
    assert "picks correct" in (tmp_path / "resettled" / "summary.md").read_text()


def test_results_files_are_named_as_bop_toolkit_parses_them():
    # METHOD_DATASET-SPLIT.csv: bop_toolkit splits at "_" and "-", so the dataset's name loses them.
    assert bench.csv_name("ppf+icp", "my_bin-2") == "ppf-icp_mybin2-test.csv"
    assert bench.csv_name("fgr", "conrod") == "fgr_conrod-test.csv"


def test_the_terminal_table_fits_100_characters_with_long_names(tiny_data, tmp_path):
    summary = bench.run_benchmark(["ppf"], tiny_data, tmp_path, with_icp=False)
    ppf = summary["variants"]["ppf"]
    long = {**summary, "variants": {"ppf-opencv+icp-of-a-long-plugin": {
        **ppf, "objects": {"a_part_with_a_very_long_name": ppf["objects"]["conrod"]}}}}
    for s in (summary, long):
        *table, where = bench.compact_table(s, tmp_path / "summary.md").splitlines()
        assert all(len(line) <= bench.summary.COMPACT_WIDTH for line in table) and len(table) == 4
        assert where == f"Every column and the legend: {tmp_path / 'summary.md'}"
    assert "| ppf | conrod | " in bench.compact_table(summary)
