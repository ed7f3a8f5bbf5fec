"""Scoring results against a dataset: the one path of ``bench run``, ``bench score`` and ``bench tune``.

Results are scored only against the ground truth they were made on: a sidecar's digests
(:mod:`binsim.gt_digest`) must equal the dataset's at the scenes it holds, and exactly those
scenes are scored unless ``scenes`` says otherwise.
"""

import json
from pathlib import Path

import numpy as np

from binsim import dataset as ds_mod
from binsim import parallel
from binsim.bop_write import vsd_delta
from binsim.errors import UsageError
from binsim.gt_digest import combined

from .. import results
from ..bootstrap import counts_as_data, interval_figures, merge_counts, scene_counts, select_counts
from ..operating_point import OperatingPoint
from ..recall import bop19_scores, top1_recall
from ..score import object_tables, scene_records, summarize
from .dataref import DatasetRef
from .options import parse_scenes, span


def as_ref(data):
    """A :class:`DatasetRef` of a path, or the one given."""
    return data if isinstance(data, DatasetRef) else DatasetRef.open(data)


def read_sidecar(csv):
    """The JSON sidecar beside a results CSV, or None when there is none."""
    path = Path(csv).with_suffix(".json")
    if not path.is_file():
        return None
    try:
        side = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise UsageError(f"{path}: not a readable results sidecar ({e})") from None
    return side if isinstance(side, dict) and "scenes" in side else None


def sidecar_scenes(ref, csv, side, wanted=None):
    """The scenes a sidecar's results hold, ``{dataset index: the run's index}``, after checking that ``wanted``
    of them (default all) were made on ``ref``'s ground truth.

    Raises
    ------
    UsageError
        A scene to score is not in the results or not in the dataset; the ground truth of the scenes
        to score differs (one line naming both digests); or the sidecar predates ground-truth
        digests and the file is another (both file hashes named).
    """
    index = {tuple(im): i for i, im in enumerate(ref.image_ids)}
    # The run's scene index -> the dataset's (the same for the .h5 a run was made on; a BOP export may differ).
    run_to_data = ({int(i): index.get(tuple(im)) for i, im in side["image_ids"].items()} if "image_ids" in side
                   else {int(i): int(i) if int(i) < len(ref) else None for i in side["scenes"]})
    data_to_run = {d: i for i, d in run_to_data.items() if d is not None}
    held = sorted(data_to_run)
    if wanted is not None and set(wanted) - set(held):
        raise UsageError(f"--scenes: scene {min(set(wanted) - set(held))} is not in {csv} "
                         f"(its sidecar holds scenes {span(held)})")
    absent = sorted(i for i, d in run_to_data.items() if d is None)
    if wanted is None and absent:
        raise UsageError(f"{csv} holds {len(run_to_data)} scenes, {len(absent)} of them not in {ref.path} "
                         f"(first: the run's scene {absent[0]}); score the others with --scenes")
    recorded = side.get("ground_truth")
    if recorded is None:
        if side.get("dataset_sha256") != ref.sha256:
            raise UsageError(f"{csv}: its sidecar records no ground-truth digest and its dataset "
                             f"({str(side.get('dataset_sha256'))[:12]}) is not {ref.path} ({ref.sha256[:12]}): "
                             "cannot tell the same piles from other ones, refusing to score")
        return data_to_run
    scored = held if wanted is None else wanted
    checked = {"objects": recorded["objects"],
               "scenes": {d: recorded["scenes"][str(data_to_run[d])] for d in scored}}
    why = ref.mismatch(checked)
    if why:
        raise UsageError(f"{csv} was made on ground truth {combined(checked)[:12]}, {ref.path} holds "
                         f"{ref.digest(scored)[:12]} at those scenes ({why}): other piles, refusing to score")
    return data_to_run


def score_results(data, csvs, op=OperatingPoint(), scenes=None, workers=1, executor="local", progress=None,
                  tuning_scenes=None):
    """Score BOP results CSVs against a dataset: how ``bench run`` and ``bench score`` both score.

    Parameters
    ----------
    data : path or DatasetRef
        The dataset the rows' ``scene_id``/``im_id``/``obj_id`` refer to.
    csvs : dict
        ``{variant: path of its BOP CSV}``; a CSV's sidecar (same stem, ``.json``), when there
        is one, names the ground truth and scenes it was made on.
    op : OperatingPoint
    scenes : str or list of int or None
        Scene indices to score; default: the scenes each sidecar holds, or every scene of the
        dataset for a CSV without one (BOP's rule: an image without rows has no estimates).
    workers, executor, progress
        See :func:`score_variants`.
    tuning_scenes : str or list of int or None
        Scenes the parameters were tuned on; default the sidecars' record.

    Returns
    -------
    dict
        :func:`score_variants`' summary, with ``scored``: per variant the scenes scored, why
        those (``sidecar``, ``--scenes``, ``all: no sidecar``) and the scenes that have rows.

    Raises
    ------
    UsageError
        A sidecar's ground truth differs from the dataset's, or ``scenes`` asks for a scene its
        results do not hold.
    """
    ref = as_ref(data)
    wanted = parse_scenes(scenes, len(ref)) if isinstance(scenes, str) else scenes
    index = {image: i for i, image in enumerate(ref.image_ids)}
    per_variant, first_miss, scored, tuned = {}, {}, {}, None
    for v, path in csvs.items():
        side = read_sidecar(path)
        held = None if side is None else sidecar_scenes(ref, path, side, wanted)  # dataset index -> run's
        chosen = list(wanted if wanted is not None else sorted(held) if held is not None else range(len(ref)))
        # Rows of scenes the dataset does not hold: sidecar_scenes allowed them only when --scenes leaves them out.
        absent = {tuple(im) for im in (side or {}).get("image_ids", {}).values()} - set(index)
        hyps = results.read_hypotheses(path, ref.obj_ids, index, skip=absent)
        per_variant[v] = {i: hyps.get(i, []) for i in chosen}
        scenes_meta = (side or {}).get("scenes", {})
        first_miss[v] = {i: scenes_meta.get(str((held or {}).get(i, i)), {}).get("first_miss", []) for i in chosen}
        scored[v] = {"scenes": span(chosen), "why": "--scenes" if wanted is not None else
                     "sidecar" if held is not None else "all: no sidecar", "with_rows": span(sorted(hyps))}
        if side is not None and side.get("tuning_scenes") is not None:
            run_to_data = {r: d for d, r in held.items()}
            tuned = sorted(set(tuned or []) | {run_to_data[i] for i in side["tuning_scenes"] if i in run_to_data})
    if tuning_scenes is not None:
        tuned = parse_scenes(tuning_scenes, len(ref)) if isinstance(tuning_scenes, str) else list(tuning_scenes)
    summary = score_variants(ref, per_variant, op, workers, executor, progress, first_miss, tuned)
    summary["scored"] = scored
    return summary


def _score_chunk(job, task):
    """Records of the scenes of a task for every variant: ``{index: {variant: records}}`` (a worker task).

    ``task`` is ``(scene indices, {variant: {index: hypotheses}})``: a task carries its own scenes'
    hypotheses, so no worker holds a whole large results file; a variant is scored on its scenes only.
    """
    data_path, op, delta = job
    chunk, per_variant = task
    with ds_mod.open(data_path) as data:
        tables = object_tables(data.objects, op)
        return {i: {v: scene_records(data[i], hyps[i], tables, op, delta) for v, hyps in per_variant.items()
                    if i in hyps} for i in chunk}


# Scoring tasks per run (scenes permitting): each reports progress when done, and each opens the
# dataset and builds the object tables again (milliseconds for a .h5 file).
_SCORE_TASKS = 20
# Below this many hypotheses one process scores faster than starting local workers (seconds of imports each).
_PARALLEL_MIN_HYPOTHESES = 5000


def score_variants(data, per_variant, op=OperatingPoint(), workers=1, executor="local", progress=None,
                   first_miss=None, tuning_scenes=None):
    """Score estimates of several variants against a dataset, loading each scene once.

    Parameters
    ----------
    data : path or DatasetRef
    per_variant : dict
        ``{variant: {scene index: [(object, T_camera_object (4, 4) m, score)]}}``: each variant is
        scored on its own scenes.
    op : OperatingPoint
    workers : int
        Parallel scoring tasks (chunks of scenes); local workers only from
        ``_PARALLEL_MIN_HYPOTHESES`` hypotheses on (fewer score faster in this process).
    executor : {"local", "ray"}
        See :func:`binsim.parallel.imap_unordered`.
    progress : callable or None
        ``progress(n, total)`` after each task, ``n`` the scenes it scored, ``total`` all scenes.
    first_miss : dict or None
        ``{variant: {index: [object]}}``: objects whose first pick-and-remove call returned no
        pose; their top-1 is a miss (the thesis' top-1 is the answer on the whole scene).
    tuning_scenes : list of int or None
        Scenes the parameters were tuned on: figures are also given for them and the rest apart.

    Returns
    -------
    dict
        ``operating_point``, ``vsd_delta_mm`` (bop_toolkit's for the dataset's name), ``dataset``,
        ``dataset_sha256``, ``ground_truth`` (the digest of the parts and the scenes scored),
        ``scenes``, [``splits``: ``{"tuning": [...], "held_out": [...]}``] and ``variants``:
        ``{variant: {"objects": summarize(...), "bop19": ..., "intervals": ..., "per_scene": ...,
        ["splits": ...]}}``; ``per_scene`` the counts behind the pooled figures
        (:func:`evaluate.bootstrap.counts_as_data`), so a few re-scored scenes can be checked;
        ``bop19`` pools all objects as bop_toolkit does, ``intervals`` are 95 % bootstrap
        intervals over scenes (:func:`evaluate.bootstrap.interval_figures`).
    """
    ref = as_ref(data)
    indices = sorted(set().union(*[set(h) for h in per_variant.values()])) if per_variant else []
    if executor == "local" and sum(len(h) for hyps in per_variant.values() for h in hyps.values()) < \
            _PARALLEL_MIN_HYPOTHESES:
        workers = 1
    # At least a few chunks per worker balance uneven scenes.
    n_chunks = max(4 * workers, _SCORE_TASKS)
    chunks = [list(c) for c in np.array_split(indices, max(1, min(len(indices), n_chunks))) if len(c)]
    tasks = [(c, {v: {i: hyps[i] for i in c if i in hyps} for v, hyps in per_variant.items()}) for c in chunks]
    by_scene = {}
    delta = vsd_delta(ref.name)  # bop_toolkit's for the dataset's name: 5 mm for ITODD
    for (chunk, _), part in parallel.imap_unordered(_score_chunk, (str(ref.path), op, delta), tasks, workers,
                                                    executor):
        by_scene.update(part)
        if progress:
            progress(len(chunk), len(indices))
    missed = first_miss or {}
    records = {v: [_flag(r, missed.get(v, {}).get(i, ())) for i in sorted(hyps) for r in by_scene[i][v]]
               for v, hyps in per_variant.items()}
    out = {"operating_point": op.as_dict(), "vsd_delta_mm": delta, "dataset": str(ref.path),
           "dataset_sha256": ref.sha256, "ground_truth": ref.digest(indices), "scenes": indices, "variants": {}}
    splits = None
    if tuning_scenes is not None:
        splits = {"tuning": [i for i in indices if i in set(tuning_scenes)],
                  "held_out": [i for i in indices if i not in set(tuning_scenes)]}
        out["splits"] = splits
    for v, recs in records.items():
        out["variants"][v] = _variant_figures(recs, op, splits, single_pose=v in missed and any(missed[v].values()))
    return out


def _flag(rec, first_missed):
    """The record, marked a top-1 miss when its object's first pick-and-remove call returned no pose."""
    if rec["object"] in first_missed:
        rec["top1_miss"] = True
    return rec


def _variant_figures(recs, op, splits, single_pose):
    """One variant's summary entry: per object, pooled BOP scores, intervals, and the split figures.

    The per-scene counts are made once per object; the pooled and split intervals are drawn from them.
    """
    objects = summarize(recs, op)
    counts = {name: scene_counts([x for x in recs if x["object"] == name], op) for name in objects}
    for name, r in objects.items():
        r["intervals"] = interval_figures(counts[name])
    if single_pose:  # the figure reported before the thesis' top-1 was: the first pose found
        for name, r in objects.items():
            r["top1_first_pose"] = top1_recall([{**x, "top1_miss": False} for x in recs if x["object"] == name], op)
    pooled = merge_counts(list(counts.values()))
    entry = {"objects": objects, "bop19": bop19_scores(recs, op), "intervals": interval_figures(pooled),
             "per_scene": counts_as_data(pooled)}
    if splits:
        entry["splits"] = {name: interval_figures(select_counts(pooled, scenes)) for name, scenes in splits.items()}
    return entry
