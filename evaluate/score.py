"""Score pose estimates against a binsim dataset: per-scene records, then recall per object."""

import numpy as np

from binsim.objects import scale_symmetries
from binsim.units import MM

from ._checks import rigid_ok
from .centre import surface_centroid
from .metrics import hull_points, mspd_batch
from .recall import (BOP_MSPD_WIDTH, BOP_THRESHOLDS, bop19_scores, bop_top, error_histograms, evaluate_scene,
                     group_by_object, recall_curves, precision, top1_recall, total_recall)
from .operating_point import OperatingPoint
from .symmetry import symmetry_transforms
from .vsd import VSD_DELTA, DepthRenderer, distance_image, vsd_errors

# Model points of the means (the thesis cost, ADD-like errors): the cost matrix's nearest-neighbour
# queries grow with them, and 1000 points resolve costs far below the 40 mm operating point.
# The maxima (MSSD, MSPD) are taken over the mesh vertices, as bop_toolkit does.
SCORE_POINTS = 1000


def object_tables(objects, op=OperatingPoint()):
    """Per object: what scoring needs, in mm.

    ``pts``: about SCORE_POINTS model points; ``vertices``: the mesh vertices (what an export's
    ``models_eval`` holds, bop_toolkit's MSSD and MSPD points) and ``hull`` their convex-hull
    vertices (MSSD's maximum is reached there); ``renderer``: a
    :class:`evaluate.vsd.DepthRenderer` of the mesh; ``syms``: symmetry transforms;
    ``diameter``; ``centre`` (3,): the model's centre (:func:`evaluate.centre.surface_centroid`),
    where te is measured and about which the MSSD and VSD pre-checks are, and ``radius``: the
    largest distance from it to a vertex (VSD's bounding sphere).

    Parameters
    ----------
    objects : dict
        ``{name: StoredObject}`` of a dataset (metres).
    op : OperatingPoint
        Its ``max_sym_disc_step`` samples continuous symmetries.
    """
    out = {}
    for name, o in objects.items():
        vertices = np.asarray(o.mesh_vertices, dtype=np.float64) * MM
        hull, centre = hull_points(vertices), surface_centroid(vertices, o.mesh_faces)
        out[name] = {"pts": o.model_points[::max(1, len(o.model_points) // SCORE_POINTS)].astype(np.float64) * MM,
                     "vertices": vertices, "hull": hull,
                     "renderer": DepthRenderer(vertices, o.mesh_faces),
                     "syms": symmetry_transforms(scale_symmetries(o.symmetries, MM), op.max_sym_disc_step),
                     "diameter": o.diameter * MM, "centre": centre,
                     "radius": float(np.linalg.norm(hull - centre, axis=1).max())}
    return out


def valid_hypotheses(hypotheses):
    """Which hypotheses can be scored: a finite rigid pose and a finite score, (h,) bool.

    Others (NaN, a scaled or reflected rotation, an unreadable CSV row) are set aside by
    :func:`scene_records` and counted as ``invalid``, never fatal.
    """
    if not hypotheses:
        return np.zeros(0, bool)
    T = np.array([np.asarray(h[1], dtype=np.float64).reshape(4, 4) for h in hypotheses])
    return rigid_ok(T) & np.isfinite(np.array([h[2] for h in hypotheses], dtype=np.float64))


def bop_errors(R_est, t_est, scores, R_gt, t_gt, visib_fract, tab, K, dist_test, min_visib, vsd_delta=VSD_DELTA):
    """The BOP 2019 errors MSPD and VSD of one object in one image, for the hypotheses BOP scores.

    Parameters
    ----------
    R_est : (h, 3, 3) float
    t_est : (h, 3) float
        Hypothesis poses [mm].
    scores : (h,) float
    R_gt : (k, 3, 3) float
    t_gt : (k, 3) float
        Ground-truth poses [mm].
    visib_fract : (k,) float
    tab : dict
        The object's :func:`object_tables` entry.
    K : (3, 3) float
        Camera matrix [px].
    dist_test : (H, W) float
        Distance image of the test depth [mm] (:func:`evaluate.vsd.distance_image`).
    min_visib : float
        Instances at least this visible are BOP targets.
    vsd_delta : float
        VSD's visibility tolerance [mm] (:func:`binsim.bop_write.vsd_delta` of the dataset's name).

    Returns
    -------
    dict
        ``bop_top`` (n,): the hypotheses scored (:func:`evaluate.recall.bop_top`); ``mspd``
        (n, k) px, inf at or above ``mspd_max`` (BOP's largest threshold at this image
        width); ``im_width``; ``vsd`` (n, k, T) for the taus of :data:`evaluate.vsd.VSD_TAUS`,
        with delta ``vsd_delta``, bounding spheres about the object's centre.
    """
    top = bop_top(scores, visib_fract, min_visib)
    n, k = len(top), len(R_gt)
    width = dist_test.shape[1]
    mspd_max = max(BOP_THRESHOLDS["mspd"]) * width / BOP_MSPD_WIDTH
    pair = (np.repeat(R_est[top], k, axis=0), np.repeat(t_est[top], k, axis=0),
            np.tile(R_gt, (n, 1, 1)), np.tile(t_gt, (n, 1)))
    return {"bop_top": top, "im_width": width, "mspd_max": mspd_max,
            "mspd": mspd_batch(*pair, K, tab["vertices"], tab["syms"], max_error=mspd_max).reshape(n, k),
            "vsd": vsd_errors(dist_test, K, tab["renderer"], R_est[top], t_est[top], R_gt, t_gt,
                              tab["diameter"], vsd_delta, centre=tab["centre"], radius=tab["radius"])}


def scene_records(scene, hypotheses, tables, op=OperatingPoint(), vsd_delta=VSD_DELTA):
    """Records of one scene, one per object present in it or estimated.

    Parameters
    ----------
    scene : binsim.dataset.Scene
    hypotheses : list of (str, (4, 4) float, float)
        ``(object name, T_camera_object [m], score)`` per estimate.
    tables : dict
        :func:`object_tables` of the dataset.
    op : OperatingPoint
        Its ``min_visib`` picks the hypotheses BOP's errors are computed for (:func:`bop_errors`).
    vsd_delta : float
        VSD's visibility tolerance [mm], as :func:`bop_errors`.

    Returns
    -------
    list of dict
        :func:`evaluate.recall.evaluate_scene` records of the valid hypotheses
        (:func:`valid_hypotheses`, MSSD over the mesh vertices, te and the pre-checks at the
        object's centre) with :func:`bop_errors`, each with ``invalid``: the object's
        hypotheses set aside.
    """
    names = sorted(set(scene.gt_object) | {h[0] for h in hypotheses})
    valid = valid_hypotheses(hypotheses)
    dist_test = distance_image(scene.depth.astype(np.float64) * MM, scene.K)
    out = []
    for name in names:
        tab = tables[name]
        gt = [k for k, g in enumerate(scene.gt_object) if g == name]
        T_gt = scene.gt_T_camera_object[gt].reshape(-1, 4, 4)
        est = [h for h, ok in zip(hypotheses, valid) if h[0] == name and ok]
        T_est = np.array([h[1] for h in est], dtype=np.float64).reshape(-1, 4, 4)
        scores = np.array([h[2] for h in est], dtype=np.float64)
        pose = (T_est[:, :3, :3], T_est[:, :3, 3] * MM, scores, T_gt[:, :3, :3], T_gt[:, :3, 3] * MM,
                scene.visib_fract[gt])
        rec = evaluate_scene(*pose, tab["pts"], tab["syms"], tab["diameter"], object_name=name, vertices=tab["hull"],
                             centre=tab["centre"])
        rec.update(bop_errors(*pose, tab, scene.K, dist_test, op.min_visib, vsd_delta))
        rec["scene"] = scene.index
        rec["invalid"] = sum(1 for h, ok in zip(hypotheses, valid) if h[0] == name and not ok)
        out.append(rec)
    return out


def summarize(records, op=OperatingPoint()):
    """Recall figures per object at the operating point, plus curves.

    Parameters
    ----------
    records : list of dict
        Records of all scenes (any objects), translations in mm.
    op : OperatingPoint

    Returns
    -------
    dict
        ``{object: {"top1", "total", "total_greedy", "total_all", "total_greedy_all", "ar_vsd", "ar_mssd",
        "ar_mspd", "ar",
        "instances", "instances_all", "median_te", "median_re", "curves": {...},
        "errors": {"total": {"te", "re"}, "top1": {...}}, "invalid", "precision"}}``: ``total`` (Hungarian, the thesis)
        and ``total_greedy`` (BOP's score-ranked greedy) over the ``instances`` with
        visib_fract >= ``op.min_visib``, the ``_all`` ones over every instance (the thesis'
        denominator, its table 3.1 totals); ``ar_*`` are BOP 2019's average recalls
        (:func:`evaluate.recall.bop19_scores`) of the object; ``errors`` are the histogram arrays (te < 100 mm,
        re < 45°); ``invalid`` counts the hypotheses set aside (:func:`valid_hypotheses`);
        ``precision`` is the share of hypotheses that are correct (a single-pose estimator's
        picks, :func:`evaluate.recall.precision`).
    """
    out, every = {}, op.all_instances()
    for name, recs in group_by_object(records).items():
        counted = np.concatenate([r["visib_fract"] >= op.min_visib for r in recs])
        te = np.concatenate([r["inst_te"][r["visib_fract"] >= op.min_visib] for r in recs])
        re = np.concatenate([r["inst_re"][r["visib_fract"] >= op.min_visib] for r in recs])
        out[name] = {
            "top1": top1_recall(recs, op),
            "total": total_recall(recs, op),
            "total_greedy": total_recall(recs, op, matching="greedy"),
            "total_all": total_recall(recs, every),
            "total_greedy_all": total_recall(recs, every, matching="greedy"),
            **bop19_scores(recs, op),
            "instances": int(counted.sum()),
            "instances_all": len(counted),
            "median_te": float(np.nanmedian(te)) if np.isfinite(te).any() else float("nan"),
            "median_re": float(np.nanmedian(re)) if np.isfinite(re).any() else float("nan"),
            "curves": {kind: recall_curves(recs, kind, op) for kind in ("total", "top1")},
            "errors": {kind: error_histograms(recs, kind, op) for kind in ("total", "top1")},
            "invalid": sum(r.get("invalid", 0) for r in recs),
            "precision": precision(recs, op),
        }
    return out
