"""A bench run's results on disk: one BOP CSV per variant with its JSON sidecar."""

import json
from pathlib import Path

import numpy as np

from .. import estimators as est_mod
from .. import results

# How a scene's answer is counted in a summary: "no pose" is an answer without a single pose.
SCENE_STATUSES = ("ok", "no pose", "error", "timeout")


def write_variant(out_dir, ref, variant, found, indices, meta):
    """Write ``variant``'s BOP CSV and sidecar; return the CSV's path and the variant's run figures.

    Parameters
    ----------
    out_dir : Path
    ref : DatasetRef
    variant : str
        ``base`` or ``base+icp``.
    found : dict
        ``{index: worker result}`` (:func:`evaluate.protocols.estimate_scene`).
    indices : list of int
        The run's scenes.
    meta : dict
        Sidecar fields of the run: ``params``, ``params_file``, ``versions``, ``fit_time``,
        ``multi_pose``, ``protocol``, ``tuning_scenes``.

    Returns
    -------
    csv : Path
    figures : dict
        ``seconds_per_scene``, ``scenes`` (count per :data:`SCENE_STATUSES`), and for a
        single-pose estimator ``misses`` per object.
    """
    icp = est_mod.parse_name(variant)[1]
    key, tkey = ("icp_hyps", "icp_time") if icp else ("hyps", "time")
    csv = Path(out_dir) / ref.csv_name(variant)
    rows = [{"scene_id": ref.image_ids[i][0], "im_id": ref.image_ids[i][1], "obj_id": ref.obj_ids[o], "score": s,
             "T": np.array(T), "time": found[i][tkey]} for i in indices for o, T, s in found[i][key]]
    results.write_bop_csv(csv, rows)
    results.write_json(csv.with_suffix(".json"), {
        "estimator": variant, **meta, "fit_time": meta["fit_time"] or _earlier_fit_time(csv.with_suffix(".json")),
        "dataset": str(ref.path), "dataset_sha256": ref.sha256, "ground_truth": ref.digests_of(indices),
        "obj_ids": ref.obj_ids, "image_ids": {i: ref.image_ids[i] for i in indices},
        "scenes": {i: {"status": found[i]["status"], "time": found[i][tkey],
                       **{k: found[i][k] for k in ("error", "misses", "first_miss") if found[i].get(k)}}
                   for i in indices}})
    # A scene answered without a single pose is not "ok": a single-pose estimator that never
    # finds its part would otherwise look healthy.
    statuses = ["no pose" if found[i]["status"] == "ok" and not found[i][key] else found[i]["status"]
                for i in indices]
    figures = {"seconds_per_scene": float(np.mean([found[i][tkey] for i in indices])),
               "scenes": {s: statuses.count(s) for s in SCENE_STATUSES}}
    if not meta["multi_pose"]:
        figures["misses"] = {o: sum(found[i].get("misses", {}).get(o, 0) for i in indices) for o in ref.objects}
    return csv, figures


def _earlier_fit_time(sidecar):
    """The fit times an earlier session of a resumed run recorded: a resume with nothing left to do fits nothing."""
    try:
        return json.loads(Path(sidecar).read_text()).get("fit_time", {})
    except (OSError, ValueError, AttributeError):
        return {}
