"""Re-scoring results: only against the ground truth they were made on, on the scenes they hold, saying so."""

import json
import shutil

import numpy as np
import pytest

from binsim import dataset
from binsim.errors import UsageError
from binsim.generate import generate, make_setup
from binsim.gt_digest import frame_digest, ground_truth_digests
from binsim.reader import Reader
from binsim.objects import load_object
from conftest import tiny_config
from evaluate import bench, results, runs
from evaluate.bootstrap import interval_figures, merge_counts, scene_counts, select_counts
from evaluate.cli import main
from evaluate.score import object_tables, scene_records
from test_bench import plugins  # noqa: F401 - the fixture


def _make(path, seed):
    setup = make_setup(tiny_config(f"seed={seed}", count=(3, 3)), [load_object("conrod", n_points=500)])
    generate(setup, path, 3)
    return path


@pytest.fixture(scope="module")
def run(tiny_data, tmp_path_factory):
    """PPF on scenes 0 and 1 of the 3-scene dataset: a partial run."""
    out = tmp_path_factory.mktemp("run")
    summary = bench.run_benchmark(["ppf"], tiny_data, out, scenes="0:2", with_icp=False)
    return out, summary, out / "ppf_conrod-test.csv"


def test_the_ground_truth_read_without_images_is_the_scenes(tiny_data):
    with dataset.open(tiny_data) as data:
        for i in range(len(data)):
            fast, whole = data.ground_truth(i), Reader.ground_truth(data, i)  # the reader base reads the scene
            assert frame_digest(fast) == frame_digest(whole)
        digests = ground_truth_digests(data)
    assert len(set(digests["scenes"].values())) == 3


def test_a_partial_run_rescored_scores_its_own_scenes(run, tiny_data, capsys):
    out, summary, csv = run
    again = bench.score_results(tiny_data, {"ppf": csv})
    assert summary["scenes"] == again["scenes"] == [0, 1]
    assert again["scored"]["ppf"] == {"scenes": "0..1 (2 scenes)", "why": "sidecar", "with_rows": "0..1 (2 scenes)"}
    mine, theirs = summary["variants"]["ppf"]["objects"]["conrod"], again["variants"]["ppf"]["objects"]["conrod"]
    assert mine["instances"] == theirs["instances"] == 6
    assert {k: mine[k] for k in ("top1", "total", "ar")} == {k: theirs[k] for k in ("top1", "total", "ar")}
    # --scenes narrows it; a scene the run does not hold is refused.
    assert bench.score_results(tiny_data, {"ppf": csv}, scenes="1")["scenes"] == [1]
    assert main(["score", str(csv), "--data", str(tiny_data), "--scenes", "0:3"]) == 2
    assert "scene 2 is not in" in capsys.readouterr().err


def test_other_piles_are_refused_and_the_same_piles_in_another_file_accepted(run, tiny_data, tmp_path, capsys):
    out, summary, csv = run
    same = _make(tmp_path / "same.h5", 0)  # tiny_data's config and seed, made again: other bytes, same piles
    assert dataset.open(same).sha256() != summary["dataset_sha256"]
    assert bench.score_results(same, {"ppf": csv})["variants"]["ppf"]["bop19"] == \
        bench.score_results(tiny_data, {"ppf": csv})["variants"]["ppf"]["bop19"]
    other = _make(tmp_path / "other.h5", 7)
    with pytest.raises(UsageError, match="other piles"):
        bench.score_results(other, {"ppf": csv})
    assert main(["score", str(csv), "--data", str(other)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and summary["ground_truth"][:12] in err[0]  # both digests named


def test_a_sidecar_without_digests_is_scored_only_on_its_own_file(run, tiny_data, tmp_path):
    out, _, csv = run
    old = tmp_path / csv.name
    shutil.copy(csv, old)
    side = json.loads(csv.with_suffix(".json").read_text())
    del side["ground_truth"]
    old.with_suffix(".json").write_text(json.dumps(side))
    assert bench.score_results(tiny_data, {"ppf": old})["scenes"] == [0, 1]
    with pytest.raises(UsageError, match="cannot tell the same piles"):
        bench.score_results(_make(tmp_path / "same.h5", 0), {"ppf": old})


def test_a_csv_without_sidecar_is_scored_on_every_scene_and_says_so(run, tiny_data, tmp_path, capsys):
    _, _, csv = run
    bare = tmp_path / csv.name
    shutil.copy(csv, bare)
    scored = bench.score_results(tiny_data, {"ppf": bare})
    assert scored["scenes"] == [0, 1, 2]
    assert scored["scored"]["ppf"] == {"scenes": "0..2 (3 scenes)", "why": "all: no sidecar",
                                       "with_rows": "0..1 (2 scenes)"}
    assert main(["score", str(bare), "--data", str(tiny_data), "--out", str(tmp_path / "s")]) == 0
    assert "(all: no sidecar); rows for scenes 0..1 (2 scenes)" in capsys.readouterr().out
    written = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert written["variants"]["ppf"]["objects"]["conrod"]["total"] == \
        scored["variants"]["ppf"]["objects"]["conrod"]["total"]  # full precision, not the table's 3 decimals
    assert "| ppf | conrod |" in (tmp_path / "s" / "summary.md").read_text()


def test_intervals_bracket_the_figures_they_resample(tiny_data, run):
    _, _, csv = run
    with dataset.open(tiny_data) as data:
        ids, images = results.dataset_ids(data)
        hyps = results.read_hypotheses(csv, ids, {im: i for i, im in enumerate(images)})
        tables = object_tables(data.objects)
        # A wrong pose in scene 2 makes scenes differ, so the interval has a width.
        hyps[2] = [("conrod", data[2].gt_T_camera_object[0] @ np.diag([1.0, -1.0, -1.0, 1.0]), 1.0)]
        hyps[2][0][1][:3, 3] += 0.05
        recs = [r for i in range(3) for r in scene_records(data[i], hyps.get(i, []), tables)]
    f = interval_figures(scene_counts(recs))
    pooled = bench.score_variants(tiny_data, {"x": {i: hyps.get(i, []) for i in range(3)}})["variants"]["x"]
    assert f["total"] == pytest.approx(pooled["objects"]["conrod"]["total"], abs=1e-12)
    assert f["ar"] == pytest.approx(pooled["bop19"]["ar"], abs=1e-12)
    assert f["total_ci"][0] <= f["total"] <= f["total_ci"][1] and f["total_ci"][0] < f["total_ci"][1]
    assert f["ar_ci"][0] <= f["ar"] <= f["ar_ci"][1]
    assert interval_figures(scene_counts(recs)) == f  # seeded
    # Counts made in parts (as per object) and merged scene by scene are the counts of the whole.
    whole, merged = scene_counts(recs), merge_counts([scene_counts(recs[2:]), scene_counts(recs[:2])])
    assert np.array_equal(whole["scenes"], merged["scenes"]) and all(
        np.array_equal(whole[k], merged[k]) for k in ("instances", "correct", "top1", "top1_targets"))
    assert all(np.array_equal(whole["hits"][k], merged["hits"][k]) for k in whole["hits"])
    assert interval_figures(select_counts(whole, [0, 2]))["scenes"] == 2


def test_tuning_and_held_out_scenes_are_reported_apart(tiny_data, tmp_path):
    summary = bench.run_benchmark(["ppf"], tiny_data, tmp_path, with_icp=False, tuning_scenes="0")
    assert summary["splits"] == {"tuning": [0], "held_out": [1, 2]}
    held = summary["variants"]["ppf"]["splits"]["held_out"]
    alone = bench.score_results(tiny_data, {"ppf": tmp_path / "ppf_conrod-test.csv"}, scenes="1:3")
    assert held["scenes"] == 2 and held["total"] == alone["variants"]["ppf"]["intervals"]["total"]
    table = (tmp_path / "summary.md").read_text()
    assert "held-out: scenes" in table and "95 % CI" in table
    # bench score reads the tuning scenes from the sidecar.
    assert bench.score_results(tiny_data, {"ppf": tmp_path / "ppf_conrod-test.csv"})["splits"] == summary["splits"]


def test_top1_of_pick_and_remove_is_the_answer_on_the_whole_scene(tiny_data, tmp_path, plugins):  # noqa: F811
    # "late" misses on every whole scene, then picks every part right.
    summary = bench.run_benchmark(["late"], tiny_data, tmp_path, with_icp=False)
    r = summary["variants"]["late"]["objects"]["conrod"]
    assert r["top1"] == 0.0 and r["top1_first_pose"] == 1.0
    side = json.loads((tmp_path / "late_conrod-test.json").read_text())
    assert all(s["first_miss"] == ["conrod"] for s in side["scenes"].values())
    assert "the first pose found instead" in (tmp_path / "summary.md").read_text()


def test_bench_report_takes_the_same_piles_in_another_file_and_refuses_others(run, tmp_path):
    out, summary, _ = run
    same, other = _make(tmp_path / "same.h5", 0), _make(tmp_path / "other.h5", 7)
    for data in (same, other):
        folder = tmp_path / data.stem
        shutil.copytree(out, folder)
        (folder / "summary.json").write_text(json.dumps({**json.loads((out / "summary.json").read_text()),
                                                         "dataset": str(data)}))
    assert runs.dataset_path(runs.load_run(tmp_path / "same")) == same
    with pytest.raises(UsageError, match=f"ground truth [0-9a-f]{{12}} at its scenes, the run's "
                                         f"{summary['ground_truth'][:12]}"):
        runs.dataset_path(runs.load_run(tmp_path / "other"))
