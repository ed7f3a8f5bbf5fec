"""Bootstrap intervals over scenes for total recall and BOP's average recall.

Scenes are the unit of resampling: the instances of one pile are not independent (they
occlude and touch each other), so resampling instances would claim too narrow an interval.
Each resample draws as many scenes as there are, with replacement; a figure is recomputed
from the drawn scenes' counts (correct instances over counted ones, BOP's matches over
targets per threshold), and the interval is the 2.5th and 97.5th percentile. Seeded, so the
same records give the same interval.
"""

import numpy as np

from .operating_point import OperatingPoint
from .recall import BOP_THRESHOLDS, bop_recalls, top1_recall, total_recall

RESAMPLES = 1000
SEED = 0


def scene_counts(records, op=OperatingPoint()):
    """Per scene: counted instances, correct ones, and BOP matches per error, threshold and target.

    Parameters
    ----------
    records : list of dict
        :func:`evaluate.score.scene_records` outputs (each with ``scene``).
    op : OperatingPoint

    Returns
    -------
    dict
        ``scenes`` (S,) int; ``instances`` (S,) float: counted instances, BOP's targets;
        ``correct`` (S,) float; ``top1``, ``top1_targets`` (S,) float: correct top-1 answers and
        the scene's objects with a counted instance; ``hits`` ``{kind: (S, E, m)}`` for kind in
        vsd, mssd, mspd (E: VSD's taus, else 1).
    """
    scenes = sorted({r["scene"] for r in records})
    row = {s: j for j, s in enumerate(scenes)}
    n = len(scenes)
    out = {"scenes": np.array(scenes), "instances": np.zeros(n), "correct": np.zeros(n), "top1": np.zeros(n), "top1_targets": np.zeros(n),
           "hits": {k: np.zeros((n, len(BOP_THRESHOLDS["vsd"]) if k == "vsd" else 1, len(BOP_THRESHOLDS[k])))
                    for k in ("vsd", "mssd", "mspd")}}
    for rec in records:
        j = row[rec["scene"]]
        counted = int(np.count_nonzero(rec["visib_fract"] >= op.min_visib))
        if not counted:
            continue
        out["instances"][j] += counted
        out["correct"][j] += np.rint(total_recall([rec], op) * counted)
        out["top1"][j] += top1_recall([rec], op)
        out["top1_targets"][j] += 1
        for kind, hits in out["hits"].items():
            hits[j] += np.rint(bop_recalls([rec], kind, op=op) * counted)
    return out


def _ratio(num, den):
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den


def merge_counts(parts):
    """One :func:`scene_counts` of several (the objects of a dataset), scene by scene."""
    scenes = sorted({int(x) for c in parts for x in c["scenes"]})
    row = {x: j for j, x in enumerate(scenes)}
    out = {"scenes": np.array(scenes, dtype=int),
           **{k: np.zeros(len(scenes)) for k in ("instances", "correct", "top1", "top1_targets")},
           "hits": {k: np.zeros((len(scenes), *h.shape[1:])) for k, h in parts[0]["hits"].items()} if parts else {}}
    for c in parts:
        rows = [row[int(x)] for x in c["scenes"]]
        for k in ("instances", "correct", "top1", "top1_targets"):
            np.add.at(out[k], rows, c[k])
        for k, h in c["hits"].items():
            np.add.at(out["hits"][k], rows, h)
    return out


def select_counts(counts, scenes):
    """The rows of a :func:`scene_counts` for some scenes (a tuning or held-out split)."""
    keep = np.isin(counts["scenes"], list(scenes))
    return {**{k: v[keep] for k, v in counts.items() if k != "hits"},
            "hits": {k: h[keep] for k, h in counts["hits"].items()}}


def interval_figures(counts, resamples=RESAMPLES, seed=SEED):
    """Total recall, top-1 and AR over the scenes of some counts, total and AR with 95 % bootstrap intervals.

    Parameters
    ----------
    counts : dict
        :func:`scene_counts` of records of any objects (pooled, as bop_toolkit pools AR;
        :func:`merge_counts`), or some of its scenes (:func:`select_counts`).
    resamples : int
    seed : int

    Returns
    -------
    dict
        ``scenes``, ``instances`` (counted), ``top1``, ``total``, ``total_ci`` [lo, hi], ``ar``,
        ``ar_ci`` [lo, hi]; NaN figures without counted instances.
    """
    c = counts
    n = len(c["scenes"])
    # (B, S) multiplicity of each scene in each resample.
    draws = np.random.default_rng(seed).integers(0, n, (resamples, n)) if n else np.zeros((resamples, 0), int)
    weights = np.stack([np.bincount(d, minlength=n) for d in draws]).astype(np.float64)

    def ar(w):
        """(B,) AR of weighted scenes: the mean over errors of the mean recall over their thresholds."""
        targets = w @ c["instances"]
        return np.mean([np.mean(_ratio(np.tensordot(w, h, axes=1), targets[:, None, None]), axis=(1, 2))
                        for h in c["hits"].values()], axis=0)

    one = np.ones((1, n))
    total, total_b = _ratio(one @ c["correct"], one @ c["instances"])[0], _ratio(weights @ c["correct"],
                                                                                 weights @ c["instances"])
    ar_all, ar_b = ar(one)[0], ar(weights)

    def ci(b):
        b = b[np.isfinite(b)]
        return [float(x) for x in np.percentile(b, [2.5, 97.5])] if len(b) else [float("nan")] * 2

    return {"scenes": n, "instances": int(c["instances"].sum()),
            "top1": float(_ratio(c["top1"].sum(), c["top1_targets"].sum())),
            "total": float(total), "total_ci": ci(total_b), "ar": float(ar_all), "ar_ci": ci(ar_b)}


def counts_as_data(counts):
    """:func:`scene_counts` as plain JSON data, integers, keyed by scene: what a summary stores per scene."""
    return {str(int(s)): {**{k: int(counts[k][j]) for k in ("instances", "correct", "top1", "top1_targets")},
                          **{k: h[j].astype(int).tolist() for k, h in counts["hits"].items()}}
            for j, s in enumerate(counts["scenes"])}
