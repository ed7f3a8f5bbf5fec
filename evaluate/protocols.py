"""What an estimator is asked per scene: the bin crop, one call or the thesis' pick-and-remove, ICP refinement.

The worker pool (:mod:`evaluate.runner`) only schedules; this layer turns a
fitted job and a scene into poses. Multi-pose estimators (PPF) are called once
per object. Single-pose estimators (FGR, RANSAC) follow the thesis'
pick-and-remove protocol (Lef 2019, §3.3.2): estimate, assign the pose to the
cheapest remaining ground-truth instance, remove that instance's points, repeat
until no instance is left; a call without a pose is a miss, counted, and the
most visible remaining instance is removed instead. The ground truth is used
here only to decide which points a robot's pick would have taken away; scoring
happens later, from the results file (:mod:`evaluate.bench`).

With ``protocol: resettled`` a single-pose estimator is instead called once per
frame, on the whole frame: on a pick sequence (``binsim generate --steps N``,
``sequence.changes: {pick: 1}``) each frame is the real pile after the previous
pick, the picked part taken away and the others settled again by physics, so
the thesis' protocol runs on re-settled piles instead of on deleted points.

ICP variants (``fgr+icp``) reuse the base estimator's poses, each refined on the
same scene points in the same call. An estimator that refines inside its own
pipeline (``ppf+icp``, see ``EstimatorSpec.icp_param``) runs its variant as a
second fitted estimator on the same scene.
"""

import time
from dataclasses import replace

import numpy as np

from . import estimators as est_mod
from .estimators.icp import refine
from .estimators.preprocess import bin_margin, crop_scene
from .matching import cost_matrix

def fit_job(job, objects):
    """The job's estimators fitted to the objects it has parameters for.

    Parameters
    ----------
    job : dict
        See :func:`evaluate.runner.run`.
    objects : dict
        ``{name: StoredObject}`` of the dataset.

    Returns
    -------
    fitted : dict
        ``{object: (estimator, StoredObject, own +icp variant or None)}``.
    times : dict
        Seconds to fit each object's estimator.
    """
    fitted, times = {}, {}
    own_icp = job["with_icp"] and "icp_params" in job
    for name in job["params"]:
        obj = objects[name]
        t0 = time.perf_counter()
        estimator = est_mod.make(job["estimator"], **job["params"][name]).fit(obj)
        times[name] = time.perf_counter() - t0
        variant = None
        if own_icp:
            variant = est_mod.make(job["estimator"] + est_mod.ICP_SUFFIX, **job["icp_params"][name]).fit(obj)
        fitted[name] = (estimator, obj, variant)
    return fitted, times


def pick_and_remove(estimator, scene, name, model, icp):
    """The thesis' pick-and-remove protocol for one object of one scene (§3.3.2), until no instance is left.

    Each call's pose is assigned to the cheapest remaining instance (Algorithm 6 cost) and that
    instance's points are removed. A call that returns nothing is a miss: the most visible
    remaining instance is removed (as an operator would clear it) and the protocol goes on.

    Returns
    -------
    poses, refined : list of ((4, 4) float, float)
        Picks and their ICP refinements (empty without ``icp``), score ``1 / (1 + step)``.
    misses : list of int
        The calls (0 = the first, on the whole scene) that returned no pose.
    t_est, t_icp : float
        Seconds of estimation and of ICP.
    """
    labels = scene.instance.ravel()[scene.pixel]
    remaining = [k for k, g in enumerate(scene.gt_object) if g == name]
    T_gt = scene.gt_T_camera_object
    pts = model.model_points.astype(np.float64)
    poses, refined, misses, t_est, t_icp = [], [], [], 0.0, 0.0
    keep = np.ones(len(scene.points), dtype=bool)
    for step in range(len(remaining)):
        view = replace(scene, points=scene.points[keep], pixel=scene.pixel[keep])
        t0 = time.perf_counter()
        hyps = estimator.estimate(view)
        t_est += time.perf_counter() - t0
        if not hyps:
            misses.append(step)
            k = remaining.pop(int(np.argmax(scene.visib_fract[remaining])))
            keep &= labels != k
            continue
        h = hyps[0]
        score = 1.0 / (1 + step)  # the sequence order is the ranking: the first call saw the whole scene
        poses.append((h.T_camera_object, score))
        if icp is not None:
            t0 = time.perf_counter()
            r = refine([h], view.points, model, **icp)[0]
            t_icp += time.perf_counter() - t0
            refined.append((r.T_camera_object, score))
        T = h.T_camera_object
        cost = cost_matrix(T[None, :3, :3], T[None, :3, 3], T_gt[remaining, :3, :3], T_gt[remaining, :3, 3], pts)
        k = remaining.pop(int(np.argmin(cost[0])))
        keep &= labels != k
    return poses, refined, misses, t_est, t_icp


def one_pick(estimator, scene, model, icp):
    """One pick on a frame as it is (the ``resettled`` protocol): the estimator's first pose, refined by ICP.

    Returns
    -------
    As :func:`pick_and_remove`: at most one pose (score 1), its refinement, misses ([] or [0]), times.
    """
    t0 = time.perf_counter()
    hyps = estimator.estimate(scene)[:1]
    t_est = time.perf_counter() - t0
    poses = [(h.T_camera_object, 1.0) for h in hyps]
    refined, t_icp = [], 0.0
    if icp is not None and hyps:
        t0 = time.perf_counter()
        refined = [(r.T_camera_object, 1.0) for r in refine(hyps, scene.points, model, **icp)]
        t_icp = time.perf_counter() - t0
    return poses, refined, [] if hyps else [0], t_est, t_icp


def estimate_index(job, fitted, data, index):
    """:func:`estimate_scene` on scene ``index`` of an open dataset (the worker pool's task)."""
    return estimate_scene(job, fitted, data[index], data.config)


def estimate_scene(job, fitted, scene, config):
    """Run one base estimator (and its ICP refinement) on one scene, cropped to the bin first.

    Parameters
    ----------
    job : dict
        See :func:`evaluate.runner.run`; ``protocol`` (``deleted``, the default, or
        ``resettled``) says how a single-pose estimator is asked.
    fitted : dict
        :func:`fit_job`'s estimators.
    scene : binsim.dataset.Scene
    config : dict
        The dataset's scene config (its ``bin``: :func:`evaluate.estimators.preprocess.crop_scene`).

    Returns
    -------
    dict
        ``index``, ``status``, ``time``, ``icp_time`` [s], ``hyps`` and ``icp_hyps``: lists
        of ``[object, T (4x4 nested lists, m), score]``; ``misses``: {object: calls that
        returned no pose} of a single-pose estimator ({} for a multi-pose one); ``first_miss``: the
        objects whose first call, on the whole scene, returned no pose (their top-1 is a miss).
    """
    scene = crop_scene(scene, config, bin_margin(model for _, model, _ in fitted.values()))
    out = {"index": scene.index, "status": "ok", "time": 0.0, "icp_time": 0.0, "hyps": [], "icp_hyps": [],
           "misses": {}, "first_miss": []}
    for name, (estimator, model, variant) in fitted.items():
        icp = job["icp"].get(name) if job["with_icp"] and "icp" in job else None
        t_base = out["time"]
        if estimator.multi_pose:
            t0 = time.perf_counter()
            hyps = estimator.estimate(scene)
            out["time"] += time.perf_counter() - t0
            poses = [(h.T_camera_object, h.score) for h in hyps]
            refined = []
            if icp is not None:
                t0 = time.perf_counter()
                refined = [(h.T_camera_object, h.score) for h in refine(hyps, scene.points, model, **icp)]
                out["icp_time"] += time.perf_counter() - t0
        else:
            resettled = job.get("protocol", "deleted") == "resettled"
            poses, refined, misses, t_est, t_icp = (one_pick(estimator, scene, model, icp) if resettled else
                                                    pick_and_remove(estimator, scene, name, model, icp))
            out["misses"][name] = len(misses)
            if 0 in misses:
                out["first_miss"].append(name)
            out["time"] += t_est
            out["icp_time"] += t_icp
        if variant is not None:
            t0 = time.perf_counter()
            refined = [(h.T_camera_object, h.score) for h in variant.estimate(scene)]
            out["icp_time"] += time.perf_counter() - t0
        elif icp is not None:
            out["icp_time"] += out["time"] - t_base  # the refined variant costs its base's estimate too
        out["hyps"] += [[name, np.asarray(T).tolist(), float(s)] for T, s in poses]
        out["icp_hyps"] += [[name, np.asarray(T).tolist(), float(s)] for T, s in refined]
    return out
