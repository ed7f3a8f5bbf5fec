"""Misbehaving estimators, installed through the ``binsim.estimators`` entry point for the runner tests."""

import os
import time

import numpy as np

from evaluate.estimators.base import Estimator, Hypothesis


class Faulty(Estimator):
    """Returns one fixed pose, except on scene ``bad_scene``, where it fails as ``mode`` says.

    ``mode``: "raise" an exception, "hang" forever, or "crash" the process.
    """

    multi_pose = True

    def __init__(self, mode="raise", bad_scene=1, seed=0):
        self.mode = mode
        self.bad_scene = bad_scene
        self.seed = seed

    def fit(self, model):
        self.diameter_ = model.diameter
        return self

    def estimate(self, scene):
        if scene.index == self.bad_scene:
            if self.mode == "raise":
                raise RuntimeError("estimator exploded")
            if self.mode == "hang":
                time.sleep(3600)
            if self.mode == "crash":
                os._exit(3)
        T = np.eye(4)
        T[:3, 3] = np.mean(scene.points, axis=0) if len(scene.points) else 0.0
        return [Hypothesis(T, 1.0)]


class Hanging(Faulty):
    """Sleeps forever on the bad scene."""

    def __init__(self, mode="hang", bad_scene=1, seed=0):
        super().__init__(mode, bad_scene, seed)


class Crashing(Faulty):
    """Kills its own process on the bad scene."""

    def __init__(self, mode="crash", bad_scene=1, seed=0):
        super().__init__(mode, bad_scene, seed)


class FitHanging(Faulty):
    """Never finishes fitting."""

    def fit(self, model):
        time.sleep(3600)


class FitFailing(Faulty):
    """Raises while fitting."""

    def fit(self, model):
        raise RuntimeError("fit exploded")


class BadPoses(Faulty):
    """On the bad scene, adds a NaN pose and a reflection to its one good pose (invalid hypotheses)."""

    def estimate(self, scene):
        good = super().estimate(scene) if scene.index != self.bad_scene else [Hypothesis(np.eye(4), 1.0)]
        if scene.index != self.bad_scene:
            return good
        return good + [Hypothesis(np.full((4, 4), np.nan), 0.9), Hypothesis(np.diag([1.0, 1.0, -1.0, 1.0]), 0.8)]


class Blind(Estimator):
    """A single-pose estimator that never finds its part: every call returns no pose."""

    multi_pose = False

    def __init__(self, seed=0):
        self.seed = seed

    def fit(self, model):
        return self

    def estimate(self, scene):
        return []


class Late(Estimator):
    """A single-pose estimator that misses on the whole scene and then picks right: the first call of each
    scene returns no pose, later calls the exact pose of the remaining instance with the most points
    (it reads the ground truth the scene carries, which a real estimator never does)."""

    multi_pose = False

    def __init__(self, seed=0):
        self.seed = seed

    def fit(self, model):
        self.name_ = model.name
        self.seen_ = set()
        return self

    def estimate(self, scene):
        if scene.index not in self.seen_:
            self.seen_.add(scene.index)
            return []
        labels = scene.instance.ravel()[scene.pixel]
        mine = [k for k, g in enumerate(scene.gt_object) if g == self.name_]
        counts = [np.count_nonzero(labels == k) for k in mine]
        if not mine or max(counts) == 0:
            return []
        return [Hypothesis(scene.gt_T_camera_object[mine[int(np.argmax(counts))]], 1.0)]
