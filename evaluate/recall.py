"""Scoring pose hypotheses per scene; top-1 and total recall, recall curves and BOP 2019 average recalls over scenes.

Translation thresholds are in the unit of ``t``; the operating point's (40 mm) and the
curves' (0-100) assume millimetres, so pass ``t``, model points, ``diameter`` and symmetries
in mm. A pose is correct when te < ``op.tau_trans`` and re < ``op.tau_rot`` [deg], with
(re, te) the symmetry-aware pair of :func:`evaluate.metrics.re_te_sym`.
Instances count when their ``visib_fract`` >= ``op.min_visib``
(:class:`evaluate.operating_point.OperatingPoint`).
"""

import numpy as np

from evaluate import _checks
from evaluate.matching import cost_matrix, match_greedy, match_hungarian
from evaluate.metrics import mssd_batch, re_te_sym_batch
from evaluate.operating_point import OperatingPoint

# BOP 2019 correctness thresholds: MSSD and VSD as fractions of the object diameter (VSD: of
# its value), MSPD in pixels of a 640-pixel-wide image (scaled by the image width).
BOP_THRESHOLDS = {"mssd": tuple(np.arange(0.05, 0.51, 0.05)), "mspd": tuple(np.arange(5.0, 51.0, 5.0)),
                  "vsd": tuple(np.arange(0.05, 0.51, 0.05))}
# BOP normalises MSPD to an image 640 pixels wide.
BOP_MSPD_WIDTH = 640.0


def _inverse(hyp_inst, k):
    """(k,) hypothesis index matched to each instance, -1 if none."""
    inst_hyp = np.full(k, -1)
    h = np.flatnonzero(hyp_inst >= 0)
    inst_hyp[hyp_inst[h]] = h
    return inst_hyp


def _take(matrix, rows, cols, fill=np.nan):
    """``matrix[rows, cols]``, ``fill`` where either index is -1."""
    ok = (rows >= 0) & (cols >= 0)
    out = np.full(len(rows), fill)
    out[ok] = matrix[rows[ok], cols[ok]]
    return out


def evaluate_scene(R_est, t_est, scores, R_gt, t_gt, visib_fract, pts, syms, diameter, *,
                   object_name=None, cost_cap=None, mssd_max=None, vertices=None, centre=None):
    """Score the hypotheses of one object in one scene against its ground-truth instances.

    Parameters
    ----------
    R_est : (h, 3, 3) float
        Hypothesis rotations (model to camera).
    t_est : (h, 3) float
        Hypothesis translations [mm].
    scores : (h,) float
        Hypothesis confidences; higher is better.
    R_gt : (k, 3, 3) float
        Ground-truth rotations.
    t_gt : (k, 3) float
        Ground-truth translations [mm].
    visib_fract : (k,) float
        Visible fraction of each instance, in [0, 1].
    pts : (m, 3) float
        Model points [mm].
    syms : (S, 4, 4) float
        Symmetry transforms [mm] (:func:`evaluate.symmetry.symmetry_transforms`).
    diameter : float
        Object diameter [mm].
    object_name : str, optional
        Label stored in the record, for :func:`group_by_object`.
    cost_cap : float, optional
        Assignment cost at and above which a hypothesis and an instance are no
        match (:func:`evaluate.matching.cost_matrix`); default 0.5 * ``diameter``: a
        pose whose points are on average half a diameter from the instance's
        surface is no estimate of it. Poses within the default thresholds cost
        far less (at most about 0.2 diameters for a 90 mm part); raise the cap for small
        parts scored at loose thresholds, at a cost in time (the cost matrix's
        nearest-point queries dominate the run time and grow with the cap).
    mssd_max : float, optional
        MSSD values at or above this are stored as inf; default 0.5 * ``diameter``,
        the largest BOP threshold.
    vertices : (V, 3) float, optional
        Points MSSD is the maximum over [mm]: the mesh vertices, as bop_toolkit takes
        those of ``models_eval`` (its convex-hull vertices suffice,
        :func:`evaluate.metrics.hull_points`); default ``pts``. The thesis cost and the
        errors stay on ``pts``.
    centre : (3,) float, optional
        The model's centre [mm] (:func:`evaluate.centre.surface_centroid`): ``te`` is
        measured there and MSSD's pre-check is about it, so that neither depends on
        where the mesh's origin lies. Default the origin (bop_toolkit's).

    Returns
    -------
    dict
        Plain arrays; "pair" matrices are (h, k), index arrays use -1 for none:

        - ``object``, ``diameter``, ``cost_cap``, ``mssd_max``, ``scores`` (h,),
          ``visib_fract`` (k,)
        - ``cost``, ``te``, ``re``, ``mssd``: per pair (te, re: symmetry-aware pair, te at
          ``centre``; mssd inf, as bop_toolkit, where the two posed centres are a diameter
          or more apart)
        - ``inst_hyp`` (k,): hypothesis assigned to each instance (Hungarian on the
          capped cost); ``inst_cost``, ``inst_te``, ``inst_re``, ``inst_mssd`` (k,)
          for that pair, NaN if unassigned
        - ``inst_hyp_greedy`` (k,): the same with BOP greedy matching on the cost
          (by score, threshold ``cost_cap``)
        - ``hyp_inst`` (h,): instance assigned to each hypothesis (Hungarian)
        - ``hyp_cheapest`` (h,): each hypothesis' cheapest instance (cost below
          the cap); ``hyp_cost``, ``hyp_te``, ``hyp_re``, ``hyp_mssd`` (h,) for that
          pair, NaN if none
    """
    R_est, t_est = _checks.poses(R_est, t_est, "est")
    R_gt, t_gt = _checks.poses(R_gt, t_gt, "gt")
    h, k = len(R_est), len(R_gt)
    scores = _checks.vector(scores, "scores", h)
    visib_fract = _checks.vector(visib_fract, "visib_fract", k)
    if np.any((visib_fract < 0) | (visib_fract > 1)):
        raise ValueError("visib_fract must lie in [0, 1]")
    diameter = _checks.positive(diameter, "diameter")
    cost_cap = 0.5 * diameter if cost_cap is None else _checks.positive(cost_cap, "cost_cap")
    mssd_max = 0.5 * diameter if mssd_max is None else _checks.positive(mssd_max, "mssd_max")
    pts = _checks.points(pts)
    syms = _checks.symmetries(syms)
    centre = np.zeros(3) if centre is None else _checks.translations(centre, "centre")

    cost = cost_matrix(R_est, t_est, R_gt, t_gt, pts, cap=cost_cap)
    # Every (hypothesis, instance) pair, hypothesis-major.
    pair = (np.repeat(R_est, k, axis=0), np.repeat(t_est, k, axis=0),
            np.tile(R_gt, (h, 1, 1)), np.tile(t_gt, (h, 1)))
    re, te = (a.reshape(h, k) for a in re_te_sym_batch(*pair, syms, centre))
    mssd = mssd_batch(*pair, pts if vertices is None else _checks.points(vertices, "vertices"), syms,
                      max_error=mssd_max).reshape(h, k)
    # bop_toolkit's eval_calc_errors skips pairs whose bounding spheres do not overlap (about the
    # origins there). About the centre this hides no MSSD below 0.5 d: MSSD is at least the centres'
    # distance, less how far a symmetry moves the centre (centre.surface_centroid).
    gap = (pair[0] @ centre + pair[1]) - (pair[2] @ centre + pair[3])
    mssd[np.linalg.norm(gap, axis=1).reshape(h, k) >= diameter] = np.inf

    hyp_inst = match_hungarian(cost, cap=cost_cap)
    inst_hyp = _inverse(hyp_inst, k)
    inst, hyp = np.arange(k), np.arange(h)
    cheapest = np.full(h, -1)
    if k:
        nearest = np.argmin(cost, axis=1)
        cheapest = np.where(cost[hyp, nearest] < cost_cap, nearest, -1)
    return {
        "object": object_name, "diameter": diameter, "cost_cap": cost_cap, "mssd_max": mssd_max,
        "scores": scores, "visib_fract": visib_fract,
        "cost": cost, "te": te, "re": re, "mssd": mssd,
        "inst_hyp": inst_hyp,
        "inst_cost": _take(cost, inst_hyp, inst), "inst_te": _take(te, inst_hyp, inst),
        "inst_re": _take(re, inst_hyp, inst), "inst_mssd": _take(mssd, inst_hyp, inst),
        "inst_hyp_greedy": _inverse(match_greedy(cost, scores, cost_cap), k),
        "hyp_inst": hyp_inst, "hyp_cheapest": cheapest,
        "hyp_cost": _take(cost, hyp, cheapest), "hyp_te": _take(te, hyp, cheapest),
        "hyp_re": _take(re, hyp, cheapest), "hyp_mssd": _take(mssd, hyp, cheapest),
    }


def _targets(records, kind, min_visib, matching):
    """(te, re) of the pose scored for each target, inf where there is none.

    ``kind="total"``: one target per counted instance, scored by its assigned
    hypothesis. ``kind="top1"``: one target per scene with a counted instance, scored
    by the best-scored hypothesis against its cheapest instance, which must count; a
    record with ``top1_miss`` true is a miss (a single-pose estimator's first call in the
    scene returned no pose: its best-scored hypothesis is a later pick).
    """
    if kind not in ("top1", "total"):
        raise ValueError(f"kind must be 'top1' or 'total'; got {kind!r}")
    if matching not in ("hungarian", "greedy"):
        raise ValueError(f"matching must be 'hungarian' or 'greedy'; got {matching!r}")
    te, re = [], []
    for rec in records:
        counted = rec["visib_fract"] >= min_visib
        if kind == "total":
            inst = np.flatnonzero(counted)
            hyp = rec["inst_hyp" if matching == "hungarian" else "inst_hyp_greedy"][inst]
        elif not counted.any():
            continue
        else:
            best = int(np.argmax(rec["scores"])) if len(rec["scores"]) and not rec.get("top1_miss") else -1
            k = int(rec["hyp_cheapest"][best]) if best >= 0 else -1
            hit = k >= 0 and counted[k]
            hyp, inst = np.array([best if hit else -1]), np.array([k if hit else -1])
        te.append(_take(rec["te"], hyp, inst, fill=np.inf))
        re.append(_take(rec["re"], hyp, inst, fill=np.inf))
    if not te:
        return np.empty(0), np.empty(0)
    return np.concatenate(te), np.concatenate(re)


def _rate(correct):
    """Column means of an (n_targets, n_thresholds) bool array; NaN without targets."""
    return correct.mean(axis=0) if len(correct) else np.full(correct.shape[1], np.nan)


def top1_recall(records, op=OperatingPoint()):
    """Fraction of scenes whose best-scored hypothesis is correct for its cheapest instance.

    Scenes without a counted instance are left out; a scene without hypotheses, whose
    top hypothesis' cheapest instance does not count, or whose record has ``top1_miss``
    true (the first call of a single-pose estimator returned no pose), is a miss.

    Parameters
    ----------
    records : list of dict
        :func:`evaluate_scene` outputs.
    op : OperatingPoint
        Thresholds (translation in the unit of t) and the instances that count.

    Returns
    -------
    float
        Recall in [0, 1]; NaN without any scene to score.
    """
    te, re = _targets(records, "top1", op.min_visib, "hungarian")
    return float(np.mean((te < op.tau_trans) & (re < op.tau_rot))) if len(te) else float("nan")


def precision(records, op=OperatingPoint()):
    """Fraction of hypotheses that are correct for the instance the Hungarian assignment gave them.

    For a single-pose estimator every hypothesis is a pick, so this is the share of picks a
    robot would have got right. Every instance counts, however little of it is visible (a
    pick of a hidden part that is right is still right).

    Parameters
    ----------
    records : list of dict
        :func:`evaluate_scene` outputs.
    op : OperatingPoint

    Returns
    -------
    float
        In [0, 1]; NaN without any hypothesis.
    """
    hits, n = 0, 0
    for rec in records:
        hyp = np.arange(len(rec["scores"]))
        te = _take(rec["te"], hyp, rec["hyp_inst"], fill=np.inf)
        re = _take(rec["re"], hyp, rec["hyp_inst"], fill=np.inf)
        hits += int(np.sum((te < op.tau_trans) & (re < op.tau_rot)))
        n += len(hyp)
    return hits / n if n else float("nan")


def total_recall(records, op=OperatingPoint(), matching="hungarian"):
    """Correctly assigned counted instances / counted instances, over all scenes.

    Parameters
    ----------
    records : list of dict
        :func:`evaluate_scene` outputs.
    op : OperatingPoint
        Thresholds (translation in the unit of t) and the instances that count.
    matching : {"hungarian", "greedy"}
        Assignment to score: Hungarian on the capped cost, or BOP greedy by score.

    Returns
    -------
    float
        Recall in [0, 1]; NaN without any counted instance.
    """
    te, re = _targets(records, "total", op.min_visib, matching)
    return float(np.mean((te < op.tau_trans) & (re < op.tau_rot))) if len(te) else float("nan")


def recall_curves(records, kind="total", op=OperatingPoint(), tau_trans=None, tau_rot=None, matching="hungarian"):
    """Recall as a function of each threshold, the other held fixed (thesis Figures 4.2 and 4.4).

    Parameters
    ----------
    records : list of dict
        :func:`evaluate_scene` outputs (one object: see :func:`group_by_object`).
    kind : {"total", "top1"}
        Which recall.
    op : OperatingPoint
        The instances that count; its rotation threshold is held in the translation
        sweep, its translation threshold in the rotation sweep.
    tau_trans : (n,) float, optional
        Translation thresholds; default 0, 1, ..., 100 (mm).
    tau_rot : (m,) float, optional
        Rotation thresholds [deg]; default 0, 0.5, ..., 45.
    matching : {"hungarian", "greedy"}
        Assignment scored by ``kind="total"``.

    Returns
    -------
    dict
        ``tau_trans`` (n,), ``recall_vs_trans`` (n,), ``tau_rot`` (m,),
        ``recall_vs_rot`` (m,); recalls NaN without targets.
    """
    tau_trans = np.linspace(0.0, 100.0, 101) if tau_trans is None else _checks.array(tau_trans, "tau_trans")
    tau_rot = np.linspace(0.0, 45.0, 91) if tau_rot is None else _checks.array(tau_rot, "tau_rot")
    if tau_trans.ndim != 1 or tau_rot.ndim != 1:
        raise ValueError("tau_trans and tau_rot must be 1-D arrays of thresholds")
    te, re = _targets(records, kind, op.min_visib, matching)
    return {
        "tau_trans": tau_trans,
        "recall_vs_trans": _rate((te[:, None] < tau_trans) & (re < op.tau_rot)[:, None]),
        "tau_rot": tau_rot,
        "recall_vs_rot": _rate((re[:, None] < tau_rot) & (te < op.tau_trans)[:, None]),
    }


def error_histograms(records, kind="total", op=OperatingPoint(), te_max=100.0, re_max=45.0, matching="hungarian"):
    """Errors of the scored poses for histograms (thesis Figures 4.1 and 4.3).

    Parameters
    ----------
    records : list of dict
        :func:`evaluate_scene` outputs.
    kind : {"total", "top1"}
        Which poses: the assigned pair of every counted instance, or each scene's top-1 pair.
    op : OperatingPoint
        The instances that count.
    te_max : float
        Translation errors kept are < ``te_max`` (default 100 mm).
    re_max : float
        Rotation errors kept are < ``re_max`` [deg].
    matching : {"hungarian", "greedy"}
        Assignment used by ``kind="total"``.

    Returns
    -------
    dict
        ``te`` and ``re``: 1-D arrays of the errors below their limits.
    """
    te, re = _targets(records, kind, op.min_visib, matching)
    return {"te": te[te < te_max], "re": re[re < re_max]}


def bop_top(scores, visib_fract, min_visib):
    """The hypotheses BOP 2019 scores in an image for one object: the n best-scored, n its targets.

    Parameters
    ----------
    scores : (h,) float
    visib_fract : (k,) float
    min_visib : float
        Instances at least this visible are targets (BOP: 0.1).

    Returns
    -------
    (n,) int
        Hypothesis indices by decreasing score (input order on ties, as bop_toolkit's stable
        sort), n = min(h, number of targets).
    """
    n = int(np.count_nonzero(np.asarray(visib_fract) >= min_visib))
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")[:n]


def _bop_errors(rec, kind, top):
    """(n, k, E) errors of the top hypotheses of a record, normalised as BOP thresholds them, and their limit."""
    if kind == "mssd":
        return rec["mssd"][top][..., None] / rec["diameter"], rec["mssd_max"] / rec["diameter"]
    if "bop_top" not in rec:
        raise ValueError(f"AR_{kind.upper()} needs records of evaluate.score.scene_records (with {kind!r})")
    if not np.array_equal(rec["bop_top"], top):
        raise ValueError(f"the record's {kind!r} errors are of other hypotheses: score with the same min_visib")
    if kind == "mspd":
        scale = BOP_MSPD_WIDTH / rec["im_width"]
        return rec["mspd"][..., None] * scale, rec["mspd_max"] * scale
    return rec["vsd"], np.inf


def bop_recalls(records, kind, thresholds=None, op=OperatingPoint()):
    """BOP 2019 recall of one pose error at every threshold (and every VSD tau), pooled over the records.

    As bop_toolkit (eval_calc_errors with ``n_top = -1``, eval_calc_scores): per image and
    object the ``n`` best-scored hypotheses are kept (:func:`bop_top`), ``n`` its instances
    visible enough (the targets); for each threshold they are greedily matched
    (:func:`evaluate.matching.match_greedy`) to those instances, an error counting when it is
    below the threshold; recall is matches / targets over all records.

    Parameters
    ----------
    records : list of dict
        :func:`evaluate_scene` outputs; for ``mspd`` and ``vsd``, those of
        :func:`evaluate.score.scene_records`, which add ``bop_top``, ``mspd`` (n, k) px,
        ``mspd_max``, ``im_width`` and ``vsd`` (n, k, T).
    kind : {"mssd", "mspd", "vsd"}
    thresholds : (m,) float, optional
        Default ``BOP_THRESHOLDS[kind]``: fractions of the diameter (mssd), pixels at an image
        width of 640 (mspd), VSD values (vsd). Each must be within what the records hold
        (``mssd_max`` / diameter, ``mspd_max`` scaled).
    op : OperatingPoint
        Its ``min_visib`` is the minimum visible fraction of a target (BOP: 0.1).

    Returns
    -------
    (E, m) float
        Recall per error element (VSD: per tau; one row otherwise) and threshold; NaN without
        any target.
    """
    if kind not in BOP_THRESHOLDS:
        raise ValueError(f"kind must be one of {', '.join(BOP_THRESHOLDS)}; got {kind!r}")
    thresholds = _checks.finite(_checks.array(BOP_THRESHOLDS[kind] if thresholds is None else thresholds,
                                              "thresholds"), "thresholds")
    if thresholds.ndim != 1 or len(thresholds) == 0 or np.any(thresholds <= 0):
        raise ValueError("thresholds must be a non-empty 1-D array of positive values")
    hits, targets = 0, 0
    for rec in records:
        valid = rec["visib_fract"] >= op.min_visib
        top = bop_top(rec["scores"], rec["visib_fract"], op.min_visib)
        errors, limit = _bop_errors(rec, kind, top)
        if thresholds.max() > limit * (1 + 1e-12):
            raise ValueError(f"thresholds go up to {thresholds.max()}, above what the record holds ({limit}); "
                             "score with a larger limit (evaluate_scene's mssd_max)")
        targets += int(valid.sum())
        count = np.zeros((errors.shape[2], len(thresholds)))
        for e in range(errors.shape[2]):
            for i, th in enumerate(thresholds):
                count[e, i] = np.count_nonzero(match_greedy(errors[:, :, e], rec["scores"][top], th, valid) >= 0)
        hits = hits + count
    if not targets:
        return np.full((len(BOP_THRESHOLDS["vsd"]) if kind == "vsd" else 1, len(thresholds)), np.nan)
    return hits / targets


def bop_average_recall(records, kind, thresholds=None, op=OperatingPoint()):
    """BOP 2019 average recall of one pose error (AR_MSSD, AR_MSPD or AR_VSD), comparable with BOP tables.

    The mean of :func:`bop_recalls` over its thresholds (and VSD's taus).

    Returns
    -------
    float
        In [0, 1]; NaN without any target.
    """
    return float(np.mean(bop_recalls(records, kind, thresholds, op)))


def bop19_scores(records, op=OperatingPoint()):
    """BOP 2019's scores of records: ``{"ar_vsd", "ar_mssd", "ar_mspd", "ar"}``, ``ar`` their mean (BOP's AR).

    Parameters
    ----------
    records : list of dict
        :func:`evaluate.score.scene_records` outputs, of one object or pooled over objects
        (bop_toolkit pools a dataset's objects).
    op : OperatingPoint
    """
    out = {f"ar_{kind}": bop_average_recall(records, kind, op=op) for kind in ("vsd", "mssd", "mspd")}
    out["ar"] = float(np.mean(list(out.values())))
    return out


def group_by_object(records):
    """Records split by their ``object`` label, in order of first appearance.

    Parameters
    ----------
    records : list of dict
        :func:`evaluate_scene` outputs.

    Returns
    -------
    dict
        ``{object_name: [records]}``, e.g. for per-object recall curves.
    """
    groups = {}
    for rec in records:
        groups.setdefault(rec["object"], []).append(rec)
    return groups
