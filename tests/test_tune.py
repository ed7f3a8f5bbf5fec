"""bench tune: grid files, grid points, the choice of the best, outputs, --params, and resuming after SIGKILL."""

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from binsim.errors import UsageError
from evaluate import bench, runner, tune
from evaluate.cli import main
from evaluate.estimators import estimator_params

# Two stages of FGR on the tiny scenes: 2 + 2 grid points (the configured value, listed, and one
# other: a parameter with one value would be fixed, the start included), the second stage's start is
# the first's best.
TINY_GRID = """
objective: total
stages:
  - name: correspondences
    defaults:
      mutual_filter: [true, false]
  - name: optimisation
    defaults:
      iteration_number: [64, 16]
"""
THESIS_PARTS = ("conrod", "brake_disc", "pipe", "crankshaft")
# Lef 2019, table 4.1 (the parameters found by stage 1) and table 4.2 (stage 2, its ICP = False and
# ICP = True columns), per part in the order of THESIS_PARTS; None where table 4.2 has "-". Table
# 4.1's n_angle row is garbled in our copy of the text ("30 / 45 30 45"), read as one entry a part.
TABLE_4_1 = {
    "sampling_rate": [0.05, 0.05, 0.07, 0.04],
    "n_angles": [30, 45, 30, 45],
    "scene_ref_interval": [5, 5, 5, 10],
    "cluster_translation": [5.0, 2.0, 5.0, 2.0],
    "cluster_rotation_deg": [15.0, 45.0, 45.0, 30.0],
    "n_poses": [45, 23, 45, 15],
}
TABLE_4_2 = {
    "ppf": {"rescore": [True, False, True, True], "filter": [False, True, False, True],
            "filter_threshold_mm": [None, 5.0, None, 10.0]},
    "ppf+icp": {"rescore": [True, False, False, True], "filter": [False, True, True, True],
                "filter_threshold_mm": [None, 15.0, 15.0, 10.0]},
}


@pytest.fixture
def grid(tmp_path):
    path = tmp_path / "grid.yaml"
    path.write_text(TINY_GRID)
    return path


def _grid_rows(out):
    with open(out / "grid.csv") as f:
        return list(csv.DictReader(f))


def test_grid_points_start_first_without_repeats():
    start = {"a": 1, "b": 2, "c": 0}
    points = tune.grid_points(start, {"a": [1, 3], "b": [2, 4]})
    assert points == [start, {"a": 1, "b": 4, "c": 0}, {"a": 3, "b": 2, "c": 0}, {"a": 3, "b": 4, "c": 0}]
    assert tune.point_id("fgr", points[1]) == tune.point_id("fgr", dict(reversed(list(points[1].items()))))
    assert tune.point_id("fgr", points[1]) != tune.point_id("fgr+icp", points[1])


def test_grid_points_start_takes_the_stages_fixed_values():
    start = {"rescore": True, "filter": True, "a": 1}
    points = tune.grid_points(start, {"rescore": [False], "filter": [False], "a": [2, 3]})
    assert points == [{"rescore": False, "filter": False, "a": a} for a in (1, 2, 3)]


def _stage_points(path, estimator, part):
    """Per stage and variant the grid points of a tuning of ``part``, every stage won by its start."""
    grid, tuned, out = tune.load_grid(path, estimator), {}, []
    for stage in grid["stages"]:
        g = tune.stage_grid(stage, part)
        for v in stage["variants"]:
            points = tune.grid_points(tune.start_params(v, part, tuned), g)
            out.append((stage["name"], v, points))
            tuned[v] = {**tuned.get(v, {}), **{k: points[0][k] for k in g}}
    return out


@pytest.mark.parametrize("estimator", ["ppf", "fgr"])
def test_default_grid_comment_counts_its_points(estimator):
    path = tune.GRID_DIR / f"{estimator}.yaml"
    said = re.findall(r"(\d+) grid points a part", path.read_text())
    assert len(said) == 1
    # The count holds whichever point wins a stage: what a later stage varies is alike in all points of an earlier one.
    for part in THESIS_PARTS:
        assert sum(len(p) for _, _, p in _stage_points(path, estimator, part)) == int(said[0]), part


def test_ppf_grid_holds_every_value_of_thesis_tables_4_1_and_4_2():
    for part in THESIS_PARTS:
        (_, _, voting), *post = _stage_points(tune.GRID_DIR / "ppf.yaml", "ppf", part)
        for key, values in TABLE_4_1.items():
            # n_poses is the thesis' rule, 1.5 x the part's most instances: the part's own entry
            want = {values[THESIS_PARTS.index(part)]} if key == "n_poses" else set(values)
            assert want <= {p[key] for p in voting}, (part, key)
        # Stage 1 is without postprocessing, its start point included (thesis §4.1).
        assert all(not p["rescore"] and not p["filter"] for p in voting)
        assert [v for _, v, _ in post] == ["ppf", "ppf+icp"]
        for _, v, points in post:
            for key, values in TABLE_4_2[v].items():
                assert {x for x in values if x is not None} <= {p[key] for p in points}, (part, v, key)


def test_best_point_by_objective_then_figures_then_order_never_time():
    def row(total, ar_mssd=0.5, greedy=0.5, top1=0.5, seconds=1.0):
        return {"total": total, "ar_mssd": ar_mssd, "total_greedy": greedy, "top1": top1,
                "seconds_per_scene": seconds}

    rows = [row(np.nan, seconds=0.1), row(0.5, ar_mssd=0.6, seconds=2.0), row(0.5, ar_mssd=0.4, seconds=0.1),
            row(0.4, ar_mssd=0.9, seconds=0.1)]
    assert tune.best_point(rows, "total") is rows[1]  # the tie on total goes to AR_MSSD, not to the faster
    assert tune.best_point(rows, "ar_mssd") is rows[3]
    assert tune.best_point(rows[:1], "total") is rows[0]
    # Tied on every figure: the first (the stage's start), whatever the times.
    tied = [row(0.5, seconds=3.0), row(0.5, seconds=1.0), row(0.5, greedy=0.4, seconds=0.1)]
    assert tune.best_point(tied, "total") is tied[0]
    assert tune.best_point(tied[::-1], "total") is tied[1]
    # Greedy before top-1, and a NaN secondary figure ranks last.
    assert tune.best_point([row(0.5, greedy=0.4, top1=0.9), row(0.5, greedy=0.6, top1=0.1)], "total")["top1"] == 0.1
    assert tune.best_point([row(0.5, ar_mssd=np.nan), row(0.5, ar_mssd=0.0)], "total")["ar_mssd"] == 0.0


@pytest.mark.parametrize("text, words", [
    ("stages: []", "'stages' must be a non-empty list"),
    ("stage: []", "unknown field 'stage'; allowed: objective, stages"),
    ("objective: recall\nstages: [{defaults: {tuple_scale: [0.9]}}]", "objective = 'recall': must be one of top1"),
    ("stages: [{defaults: {tuple_scale: 0.9}}]", "stages[0].defaults.tuple_scale = 0.9: must be a non-empty list"),
    ("stages: [{variants: [fgr+icp], defaults: {tuple_scale: [0.9]}}]", "variants = ['fgr+icp']: must be"),
    ("stages: [{defaults: {tuple_scal: [0.9]}}]", "unknown parameter 'tuple_scal'"),
])
def test_bad_grid_files_are_one_line_and_exit_2(tiny_data, tmp_path, capsys, text, words):
    (tmp_path / "g.yaml").write_text(text)
    assert main(["tune", "fgr", "--data", str(tiny_data), "--grid", str(tmp_path / "g.yaml"),
                 "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and words in err and "\n" not in err


def test_tune_writes_grid_best_and_figure_and_bench_run_uses_best(tiny_data, tmp_path, grid):
    out = tmp_path / "tune"
    summary = tune.run_tune("fgr", tiny_data, out, grid_path=grid, workers=2, timeout=300)
    assert summary["part"] == "conrod" and summary["scenes"] == [0, 1, 2]
    assert {p.name for p in out.iterdir()} == {"tune.json", "progress.jsonl", "grid.csv", "best.yaml", "tune.png"}
    rows = _grid_rows(out)
    assert [r["stage"] for r in rows] == ["correspondences"] * 2 + ["optimisation"] * 2
    assert [r["start"] for r in rows] == ["1", "0", "1", "0"]
    for stage in ("correspondences", "optimisation"):
        mine = [r for r in rows if r["stage"] == stage]
        best = [r for r in mine if r["best"] == "1"]
        assert len(best) == 1
        # the start point is a candidate, so the best is never worse than it
        assert float(best[0]["objective_total"]) >= float(next(r for r in mine if r["start"] == "1")["total"])
    # The second stage starts from the first stage's best: its start point is that point.
    assert rows[2]["point"] == next(r["point"] for r in rows[:2] if r["best"] == "1")
    # Every grid point x scene ran once; a point shared by two stages ran once.
    tasks = [runner._task(json.loads(line)) for line in (out / "progress.jsonl").read_text().splitlines()]
    assert sorted(tasks) == sorted({(r["point"], i) for r in rows for i in range(3)})

    best = yaml.safe_load((out / "best.yaml").read_text())
    assert set(best) == {"defaults", "parts"} and set(best["parts"]) == {"conrod"}
    assert f"grid {os.path.relpath(grid)}." in (out / "best.yaml").read_text()
    assert estimator_params("fgr", "conrod", out / "best.yaml") == summary["params"]["fgr"]
    run = bench.run_benchmark(["fgr"], tiny_data, tmp_path / "run", with_icp=False, params_files=[out / "best.yaml"])
    sidecar = json.loads(next((tmp_path / "run").glob("fgr_*.json")).read_text())
    assert sidecar["params"]["conrod"] == summary["params"]["fgr"]
    assert sidecar["params_file"] == str(out / "best.yaml")
    best_row = next(r for r in rows if r["stage"] == "optimisation" and r["best"] == "1")
    assert run["variants"]["fgr"]["objects"]["conrod"]["total"] == pytest.approx(float(best_row["total"]), abs=1e-6)

    # --resume of a finished tuning runs nothing and writes the same figures; another grid is refused.
    again = tune.run_tune("fgr", tiny_data, out, grid_path=grid, workers=1, resume=True)
    assert again["params"] == summary["params"]
    assert len((out / "progress.jsonl").read_text().splitlines()) == len(tasks)
    with pytest.raises(UsageError, match="--resume"):
        tune.run_tune("fgr", tiny_data, out)
    with pytest.raises(UsageError, match="another grid"):
        tune.run_tune("fgr", tiny_data, out, resume=True)


def test_tune_is_deterministic_on_ray(tiny_data, tmp_path, grid):
    local = tune.run_tune("fgr", tiny_data, tmp_path / "local", scenes="0:2", grid_path=grid, workers=1)
    ray = tune.run_tune("fgr", tiny_data, tmp_path / "ray", scenes="0:2", grid_path=grid, workers=2,
                        executor="ray")
    figures = [[{k: r[k] for k in tune.FIGURES} for r in s["rows"]] for s in local["stages"]]
    assert figures == [[{k: r[k] for k in tune.FIGURES} for r in s["rows"]] for s in ray["stages"]]


def test_tune_resumes_after_sigkill_without_losing_or_repeating_a_task(tiny_data, tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text("stages:\n  - name: a\n    defaults:\n      tuple_scale: [0.8, 0.85, 0.9]\n"
                    "      iteration_number: [16, 32]\n")
    out = tmp_path / "tune"
    argv = [sys.executable, "-m", "evaluate.cli", "tune", "fgr", "--data", str(tiny_data), "--grid", str(grid),
            "--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    progress = out / "progress.jsonl"
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        if progress.exists() and len(progress.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the tuning ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its workers, as a kill of the job would
    proc.wait()
    done_before = len(runner.read_progress(progress))
    assert 4 <= done_before < 7 * 3

    assert main(["tune", "fgr", "--data", str(tiny_data), "--grid", str(grid), "--out", str(out),
                 "--workers", "2", "--resume", "--quiet"]) == 0
    tasks, torn = [], 0
    for line in progress.read_text().splitlines():
        try:
            tasks.append(runner._task(json.loads(line)))
        except json.JSONDecodeError:
            torn += 1
    assert torn <= 1  # at most the line the kill tore, ended before the resumed run appended
    points = {r["point"] for r in _grid_rows(out)}
    assert len(points) == 7  # the start and 3 x 2 combinations
    assert sorted(tasks) == sorted((p, i) for p in points for i in range(3))  # each exactly once


def test_best_yaml_of_ppf_has_the_icp_section_and_reads_back(tmp_path):
    from evaluate.estimators import estimator_params

    base = {**estimator_params("ppf", "conrod"), "sampling_rate": 0.07, "rescore": False}
    icp = {**estimator_params("ppf+icp", "conrod"), "sampling_rate": 0.07, "filter": True,
           "filter_threshold_mm": 5.0}
    path = tmp_path / "best.yaml"
    path.write_text(tune.best_yaml("ppf", "conrod", {"ppf": base, "ppf+icp": icp}, "grid.yaml", "total", [0, 14]))
    doc = yaml.safe_load(path.read_text())
    assert set(doc) == {"defaults", "parts", "icp"}
    assert doc["parts"]["conrod"]["sampling_rate"] == 0.07
    assert estimator_params("ppf", "conrod", path) == base
    assert estimator_params("ppf+icp", "conrod", path) == icp


def test_ppf_stage_1_start_runs_without_postprocessing(tiny_data, tmp_path):
    path = tmp_path / "grid.yaml"
    path.write_text("stages:\n  - name: voting\n"
                    "    defaults: {rescore: [false], filter: [false], n_angles: [30, 45]}\n")
    assert estimator_params("ppf", "conrod")["rescore"]  # the configured start has postprocessing
    tune.run_tune("ppf", tiny_data, tmp_path / "tune", scenes="0:1", grid_path=path)
    rows = _grid_rows(tmp_path / "tune")
    assert [(r["start"], r["n_angles"]) for r in rows] == [("1", "30"), ("0", "45")]
    assert all(r["rescore"] == r["filter"] == "false" for r in rows)


def test_best_yaml_header_names_no_absolute_path(tmp_path, monkeypatch):
    def header(grid_path):
        return tune.best_yaml("fgr", "conrod", {"fgr": estimator_params("fgr", "conrod")}, grid_path, "total",
                              list(range(15))).split("defaults:")[0]

    monkeypatch.chdir(tune.GRID_DIR.parents[1])  # the default grid, run from the folder of configs/
    assert "grid configs/tune/fgr.yaml." in header(tune.GRID_DIR / "fgr.yaml")
    monkeypatch.chdir(tmp_path)
    for given in (tune.GRID_DIR / "fgr.yaml", "grids/mine.yaml"):
        text = header(given)
        assert not re.search(r"(^|\s)/", text), text
    assert "grid grids/mine.yaml." in text  # a relative path as given
