"""The rules every pose estimator must follow, as one check for plugin authors (scikit-learn's ``check_estimator``)."""

import json
from dataclasses import replace

import numpy as np

from .base import MIN_SCENE_POINTS, Hypothesis

# A clean, fully visible single part: 640 x 512 at f = 825 px gives a conrod ~1700 points, enough for
# the feature estimators' 10 mm grid.
_SINGLE = ["camera.width=640", "camera.height=512", "camera.fx=825.0", "camera.fy=825.0", "camera.cx=319.5",
           "camera.cy=255.5", "sensor=ideal", "count=[1, 1]"]
_PILE = ["camera.width=320", "camera.height=256", "camera.fx=412.5", "camera.fy=412.5", "camera.cx=159.5",
         "camera.cy=127.5", "count=[4, 4]"]


class EstimatorCheckError(AssertionError):
    """An estimator broke a rule of the protocol; the message names the rule."""


def conformance_scenes(part="conrod"):
    """A part as a dataset stores it and two scenes of it, simulated: one clean single part, one small pile.

    Parameters
    ----------
    part : str or path
        A built-in part or a mesh file (:func:`binsim.objects.load_object`).

    Returns
    -------
    model : binsim.dataset.StoredObject
    single, pile : binsim.dataset.Scene
        Cropped to the bin, as the runner hands scenes to an estimator.
    """
    from binsim import config
    from binsim.dataset import StoredObject
    from binsim.generate import make_scene, make_setup
    from binsim.objects import load_object

    from .preprocess import crop_scene

    obj = load_object(part)
    scenes = []
    for sets in (_SINGLE, _PILE):
        setup = make_setup(config.resolve(None, sets), [obj])
        scenes.append(crop_scene(make_scene(setup, 0)[0], setup.config))
    return (StoredObject.from_model(obj), *scenes)


def _check(ok, rule):
    if not ok:
        raise EstimatorCheckError(rule)


def _check_hypotheses(hyps, single_pose, where):
    _check(isinstance(hyps, list), f"estimate() must return a list ({where}), got {type(hyps).__name__}")
    _check(not single_pose or len(hyps) <= 1, f"a single-pose estimator returns at most one pose ({where})")
    for h in hyps:
        _check(isinstance(h, Hypothesis) and isinstance(h.score, float),
               f"estimate() returns Hypothesis records with float scores ({where})")
        T = h.T_camera_object
        rigid = (T.shape == (4, 4) and T.dtype == np.float64 and np.all(np.isfinite(T))
                 and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)
                 and np.isclose(np.linalg.det(T[:3, :3]), 1.0, atol=1e-6) and np.array_equal(T[3], [0, 0, 0, 1]))
        _check(rigid, f"every T_camera_object is a finite rigid (4, 4) float64 transform ({where})")
    scores = [h.score for h in hyps]
    _check(scores == sorted(scores, reverse=True), f"hypotheses are sorted by decreasing score ({where})")


def check_estimator(estimator, model=None, single=None, pile=None, rebuild=None):
    """Check that an unfitted estimator follows binsim's estimator protocol; raise on the first rule broken.

    The rules: ``get_params()`` is JSON and ``rebuild`` makes an equal estimator of it; ``multi_pose`` is a
    bool; ``estimate`` before ``fit`` raises ``RuntimeError``; ``fit`` returns the estimator;
    on a clean single part it finds at least one pose; every answer is a list of
    :class:`Hypothesis` with finite rigid float64 transforms, sorted by decreasing score, at most
    one for a single-pose estimator; the same parameters give the same poses; a scene with
    fewer than ``MIN_SCENE_POINTS`` points gives ``[]``; a pile, and the pile with one part's
    points removed (as pick-and-remove asks), give well-formed answers.

    Parameters
    ----------
    estimator : object
        An unfitted estimator (``get_params``, ``fit(model)``, ``estimate(scene)``, ``multi_pose``).
    model : binsim.dataset.StoredObject, optional
    single, pile : binsim.dataset.Scene, optional
        Cropped scenes of ``model``: one clean single part, and a pile. Default (all three
        omitted): :func:`conformance_scenes` of the built-in conrod, simulated (a few seconds).
    rebuild : callable, optional
        ``rebuild(params)`` -> a new unfitted estimator; default ``type(estimator)(**params)``
        (a registered name: ``lambda p: evaluate.estimators.make(name, **p)``, which also
        rebuilds wrappers such as ``fgr+icp``).

    Raises
    ------
    EstimatorCheckError
        Naming the rule broken.
    """
    if model is None:
        model, single, pile = conformance_scenes()
    rebuild = rebuild or (lambda p: type(estimator)(**p))
    params = estimator.get_params()
    try:
        json.dumps(params)
    except TypeError:
        raise EstimatorCheckError("get_params() must return plain JSON data (numbers, strings, lists)") from None
    _check(rebuild(params).get_params() == params, "rebuild(get_params()) makes an estimator with equal parameters")
    _check(isinstance(getattr(estimator, "multi_pose", None), bool), "multi_pose is a class attribute, a bool")
    try:
        estimator.estimate(single)
    except RuntimeError:
        pass
    else:
        raise EstimatorCheckError("estimate() before fit() raises RuntimeError")
    _check(estimator.fit(model) is estimator, "fit(model) returns the estimator itself")
    single_pose = not estimator.multi_pose

    hyps = estimator.estimate(single)
    _check_hypotheses(hyps, single_pose, "a clean single part")
    _check(len(hyps) >= 1, "on a clean, fully visible single part at least one pose is found")
    again = rebuild(params).fit(model).estimate(single)
    _check([h.score for h in again] == [h.score for h in hyps]
           and all(np.array_equal(a.T_camera_object, b.T_camera_object) for a, b in zip(again, hyps)),
           "the same parameters give the same poses and scores (seed your randomness)")

    others = pile.instance.ravel()[pile.pixel] != 0
    for cloud, where in ((pile.points, "a pile"), (pile.points[others], "the pile with one part removed")):
        _check_hypotheses(estimator.estimate(replace(pile, points=cloud)), single_pose, where)
    for n in (0, MIN_SCENE_POINTS // 2):
        _check(estimator.estimate(replace(pile, points=pile.points[:n])) == [],
               f"a scene of {n} points gives [] (fewer than MIN_SCENE_POINTS = {MIN_SCENE_POINTS})")
