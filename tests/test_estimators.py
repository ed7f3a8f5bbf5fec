"""Estimators: registry, protocol conformance of every registered estimator, PPF quality, ICP refinement."""

import subprocess
import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import stored, tiny_config

import evaluate.estimators as estimators
from binsim.errors import UsageError
from binsim.generate import make_scene, make_setup
from binsim.objects import load_object
from evaluate.estimators import (EstimatorCheckError, Hypothesis, UnknownEstimatorError, available,
                                 check_estimator, estimator_params, make, register, spec)
from evaluate.estimators.base import Estimator
from evaluate.estimators.check import conformance_scenes
from evaluate.estimators.icp import ICPRefined, refine
from evaluate.estimators.pose_clustering import cluster_poses
from evaluate.estimators.ppf_opencv import center_alpha
from evaluate.estimators.preprocess import crop_to_bin
from evaluate.registry import load


def _cropped_scene(model, count, *sets):
    """A tiny scene with its cloud cropped to the bin, as the runner hands it over."""
    setup = make_setup(tiny_config(*sets, count=(count, count)), [model])
    scene, _ = make_scene(setup, 0)
    keep = crop_to_bin(scene.points, scene.T_world_camera, setup.config["bin"]["inner"], margin=0.005)
    return replace(scene, points=scene.points[keep], pixel=scene.pixel[keep])


@pytest.fixture(scope="module")
def conrod_model():
    return load_object("conrod")


@pytest.fixture(scope="module")
def conrod(conrod_model):
    return stored(conrod_model)


@pytest.fixture(scope="module")
def conformance():
    """The conformance check's part and scenes: (model, single clean part, pile of 4)."""
    return conformance_scenes()


@pytest.fixture(scope="module")
def pile(conformance):
    return conformance[2]


@pytest.fixture(scope="module")
def clean(conrod_model):
    scene = _cropped_scene(conrod_model, 1, "sensor=ideal")
    assert scene.visib_fract[0] > 0.9
    return scene


def _assert_rigid(T):
    assert T.shape == (4, 4) and T.dtype == np.float64 and np.all(np.isfinite(T))
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0, atol=1e-6)
    assert np.array_equal(T[3], [0, 0, 0, 1])


def _errors(T, T_gt, symmetries):
    """(te [m], re [deg]) against the closest symmetric variant of T_gt (by rotation)."""
    out = []
    for S in [np.eye(4)] + [np.reshape(s, (4, 4)) for s in symmetries["discrete"]]:
        G = T_gt @ S
        cos = (np.trace(T[:3, :3].T @ G[:3, :3]) - 1) / 2
        out.append((np.linalg.norm(T[:3, 3] - G[:3, 3]), np.degrees(np.arccos(np.clip(cos, -1, 1)))))
    return min(out, key=lambda e: e[1])


# -- conformance: every registered estimator, same checks ---------------------------------------

@pytest.mark.parametrize("name", available())
def test_estimator_conformance(name, conformance):
    params = estimator_params(name, "conrod")
    if "mutual_filter" in params:
        # Algorithm 5's reciprocity test leaves FGR without correspondences even on one clean part
        # (docs/estimators.md): check the protocol on the variant that registers it
        params["mutual_filter"] = False
    est = make(name, **params)
    assert est.get_params() == params
    assert est.multi_pose == spec(name).multi_pose
    model, single, pile = conformance
    assert single.visib_fract[0] > 0.9
    check_estimator(est, model, single, pile, rebuild=lambda p: make(name, **p))
    if est.multi_pose:
        assert 1 <= len(est.estimate(single)) <= params["n_poses"] and len(est.estimate(pile)) <= params["n_poses"]


class _Broken(Estimator):
    """A well-behaved estimator, except for the one flaw it is made with."""

    multi_pose = True

    def __init__(self, flaw="none", seed=0):
        self.flaw, self.seed = flaw, seed

    def fit(self, model):
        self.centre_ = np.asarray(model.model_points, float).mean(axis=0)
        return None if self.flaw == "fit_returns_none" else self

    def estimate(self, scene):
        self._check_fitted()
        if len(scene.points) < 10 and self.flaw != "answers_tiny_scenes":
            return []
        T = np.eye(4)
        T[:3, 3] = np.asarray(scene.points, float).reshape(-1, 3).sum(axis=0) / max(len(scene.points), 1) - self.centre_
        if self.flaw == "not_rigid":
            T[0, 0] = 2.0
        scores = [0.5, 1.0] if self.flaw == "unsorted" else [1.0, 0.5]
        if self.flaw == "random":
            scores = sorted(np.random.default_rng().random(2).tolist(), reverse=True)
        return [Hypothesis(T, s) for s in scores]


@pytest.mark.parametrize("flaw, rule", [
    ("fit_returns_none", "fit\\(model\\) returns the estimator"),
    ("not_rigid", "rigid"),
    ("unsorted", "decreasing score"),
    ("random", "same poses and scores"),
    ("answers_tiny_scenes", "gives \\[\\]"),
])
def test_check_estimator_names_the_rule_broken(conformance, flaw, rule):
    check_estimator(_Broken(), *conformance)  # the flawless one passes
    with pytest.raises(EstimatorCheckError, match=rule):
        check_estimator(_Broken(flaw), *conformance)


def test_ppf_best_hypothesis_is_close_on_a_clean_scene(conrod, clean):
    params = estimator_params("ppf", "conrod")
    hyps = make("ppf", **params).fit(conrod).estimate(clean)
    te, re = _errors(hyps[0].T_camera_object, clean.gt_T_camera_object[0], conrod.symmetries)
    # Unrefined PPF poses are quantised by the voting: model points one sampling step apart and
    # rotations in 360 / n_angles degree bins (ICP refines them; see the ICP tests below).
    step = params["sampling_rate"] * conrod.bbox_diagonal
    assert te < step and re < 360 / params["n_angles"], (te, re)


# -- ICP -----------------------------------------------------------------------------------------

def test_refine_converges_from_a_nearby_pose(conrod, clean):
    T_gt = clean.gt_T_camera_object[0]
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    a = np.radians(4.0)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    off = np.eye(4)
    off[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    off[:3, 3] = [0.004, -0.003, 0.002]
    start = [Hypothesis(T_gt @ off, 2.0), Hypothesis(T_gt, 1.0)]
    out = refine(start, clean.points, conrod, **estimator_params("icp"))
    assert [h.score for h in out] == [2.0, 1.0]
    te, re = _errors(out[0].T_camera_object, T_gt, conrod.symmetries)
    assert te < 0.0015 and re < 1.0
    assert refine([], clean.points, conrod) == []
    assert refine(start, clean.points[:5], conrod) == start


def test_icp_variant_equals_refine_of_the_base_hypotheses(conrod, pile):
    params = estimator_params("ppf-opencv+icp", "conrod")
    wrapped = make("ppf-opencv+icp", **params).fit(conrod)
    assert isinstance(wrapped, ICPRefined)
    base = make("ppf-opencv", **estimator_params("ppf-opencv", "conrod")).fit(conrod).estimate(pile)
    reused = refine(base, pile.points, conrod, **wrapped.icp_params())
    direct = wrapped.estimate(pile)
    assert [h.score for h in direct] == [h.score for h in reused] == [h.score for h in base]
    assert all(np.array_equal(a.T_camera_object, b.T_camera_object) for a, b in zip(direct, reused))


def test_icp_parameters_go_to_the_refinement():
    est = make("ppf-opencv+icp", n_poses=3, icp_distance=0.1)
    assert est.estimator.n_poses == 3 and est.icp_distance == 0.1
    assert est.get_params()["n_poses"] == 3 and est.icp_params()["icp_distance"] == 0.1


def test_an_estimator_that_refines_itself_gets_its_own_icp_variant():
    from evaluate.estimators.ppf import PPF

    est = make("ppf+icp", **estimator_params("ppf+icp", "brake_disc"))
    assert type(est) is PPF and est.icp
    # thesis table 4.2, ICP = True column, brake disc
    assert (est.rescore, est.filter, est.filter_threshold_mm) == (False, True, 15.0)
    assert not make("ppf", **estimator_params("ppf", "brake_disc")).icp
    assert estimator_params("ppf", "brake_disc")["filter_threshold_mm"] == 5.0


# -- PPF internals -------------------------------------------------------------------------------

def _pose(angle_deg, t, axis=(0, 0, 1)):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(angle_deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    T[:3, 3] = t
    return T


def test_cluster_poses_merges_votes_within_both_thresholds():
    poses = np.array([_pose(0, [0, 0, 1]), _pose(5, [0.004, 0, 1]), _pose(-5, [0, 0.004, 1]),  # cluster A
                      _pose(90, [0, 0, 1]),                                                     # rotated apart
                      _pose(0, [0.2, 0, 1]), _pose(2, [0.201, 0, 1])])                          # cluster B
    votes = np.array([5.0, 4.0, 3.0, 6.0, 10.0, 1.0])
    T, score = cluster_poses(poses, votes, max_translation=0.02, max_rotation=np.radians(30))
    assert score.tolist() == [12.0, 11.0, 6.0]
    assert np.allclose(T[0][:3, 3], (5 * np.r_[0, 0, 1] + 4 * np.r_[0.004, 0, 1] + 3 * np.r_[0, 0.004, 1]) / 12)
    assert np.allclose(T[0][:3, :3], _pose((4 * 5 - 3 * 5) / 12, [0, 0, 0])[:3, :3], atol=1e-4)
    assert np.allclose(T[2], poses[3])
    for P in T:
        _assert_rigid(P)


def test_center_alpha_turns_about_the_scene_normal_through_the_reference_point():
    rng = np.random.default_rng(0)
    T = np.array([_pose(rng.uniform(0, 180), rng.normal(size=3), rng.normal(size=3)) for _ in range(5)])
    reference = np.hstack([rng.normal(size=(5, 3)), np.tile([0.0, 0.0, 1.0], (5, 1))])
    reference[4, 3:] = 0.0  # a normal OpenCV's grid cancelled
    out = center_alpha(T, reference, n_angles=30)
    for P, Q, r in zip(T, out, reference):
        _assert_rigid(Q)
        assert np.allclose(Q[:3, :3] @ r[:3] + Q[:3, 3], P[:3, :3] @ r[:3] + P[:3, 3])  # point stays
        assert np.allclose(Q[:3, :3] @ r[3:], P[:3, :3] @ r[3:])                        # normal stays
    turn = out[0][:3, :3] @ T[0][:3, :3].T
    assert np.isclose(np.degrees(np.arccos((np.trace(turn) - 1) / 2)), 12.0)  # half of 4 pi / 30
    assert np.array_equal(out[4], T[4])


# -- registry ------------------------------------------------------------------------------------

def test_available_lists_builtins_and_icp_variants():
    assert available() == ["fgr", "fgr+icp", "ppf", "ppf+icp", "ppf-opencv", "ppf-opencv+icp", "ransac",
                           "ransac+icp"]
    assert spec("ppf").multi_pose and not spec("fgr").multi_pose and not spec("ransac+icp").multi_pose
    assert spec("ppf").entry_point == "evaluate.estimators.ppf:PPF"


def test_unknown_name_suggests_the_closest_in_one_line():
    with pytest.raises(UnknownEstimatorError) as err:
        make("pff")
    assert isinstance(err.value, ValueError)
    assert "did you mean 'ppf'?" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(UnknownEstimatorError, match="did you mean 'fgr\\+icp'"):
        make("fgr+ipc")
    with pytest.raises(UnknownEstimatorError, match="unknown estimator 'zzzzzz'; allowed: fgr, fgr\\+icp, ppf"):
        make("zzzzzz")


def test_unknown_parameter_names_the_allowed_ones():
    pattern = r"unknown parameter 'sampling' in estimator 'ppf' \(did you mean 'sampling_rate'\?\)"
    with pytest.raises(UsageError, match=pattern) as err:
        make("ppf", sampling=0.1)
    assert "\n" not in str(err.value)
    # The +icp variant takes the wrapper's parameters too.
    with pytest.raises(UsageError, match=r"unknown parameter 'qqq' in estimator 'ppf-opencv\+icp'; allowed: "
                                         "sampling_rate, .*, seed, icp_distance, "):
        make("ppf-opencv+icp", qqq=0.1)


def test_register_validates(monkeypatch):
    monkeypatch.setattr(estimators, "_REGISTRY", dict(estimators._REGISTRY))
    with pytest.raises(UsageError, match=r"estimator field 'name' = 'mine\+icp': must be a non-empty name not "
                                         r"ending in '\+icp'"):
        register("mine+icp", "x:Y")
    with pytest.raises(UsageError, match="already registered"):
        register("ppf", "elsewhere:PPF")
    register("mine", "evaluate.estimators.ppf:PPF", kwargs={"n_poses": 2})
    assert "mine+icp" in available() and make("mine").n_poses == 2 and make("mine", n_poses=4).n_poses == 4


def test_registry_imports_no_estimator_or_backend():
    code = textwrap.dedent("""
        import sys
        import evaluate.estimators as e
        assert not {"cv2", "open3d", "evaluate.estimators.ppf"} & set(sys.modules), "registry import"
        e.available(); e.estimator_params("ppf+icp", "conrod"); e.make("ppf"); e.make("fgr+icp")
        assert not {"cv2", "open3d"} & set(sys.modules), "make"
    """)
    subprocess.run([sys.executable, "-c", code], check=True)


PLUGIN = '''
"""A third-party estimator for the entry-point test: the centroid offset, one pose."""
import numpy as np
from evaluate.estimators.base import Estimator, Hypothesis


class Centroid(Estimator):
    multi_pose = False

    def __init__(self, seed=0):
        self.seed = seed

    def fit(self, model):
        self.centre_ = np.asarray(model.model_points, float).mean(axis=0)
        return self

    def estimate(self, scene):
        if len(scene.points) < 10:
            return []
        T = np.eye(4)
        T[:3, 3] = np.asarray(scene.points, float).mean(axis=0) - self.centre_
        return [Hypothesis(T, 1.0)]
'''


def test_entry_point_plugin_is_found_through_package_metadata(tmp_path, monkeypatch, conrod, pile):
    (tmp_path / "binsim_centroid.py").write_text(PLUGIN)
    info = tmp_path / "binsim_centroid-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: binsim-centroid\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[binsim.estimators]\ncentroid = binsim_centroid:Centroid\n")
    monkeypatch.setattr(estimators, "_REGISTRY", dict(estimators._REGISTRY))
    monkeypatch.syspath_prepend(str(tmp_path))

    assert "centroid" not in available() and "centroid+icp" in available(plugins=True)
    est = make("centroid")
    assert type(est).__module__ == "binsim_centroid" and not spec("centroid").multi_pose
    assert "centroid" in available()  # registered once found
    hyps = est.fit(conrod).estimate(pile)
    assert len(hyps) == 1 and est.get_params() == {"seed": 0}
    refined = make("centroid+icp").fit(conrod).estimate(pile)
    assert len(refined) == 1 and refined[0].score == 1.0
    with pytest.raises(UnknownEstimatorError, match="did you mean 'centroid'"):
        make("centroyd")


# -- configs -------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["ppf", "ppf-opencv", "fgr", "ransac", "icp"])
def test_config_defaults_are_the_class_defaults(name):
    import inspect

    cls = ICPRefined if name == "icp" else load(spec(name).entry_point)
    signature = {k: p.default for k, p in inspect.signature(cls.__init__).parameters.items()
                 if k not in ("self", "estimator")}
    defaults = yaml.safe_load((estimators.params.CONFIG / f"{name}.yaml").read_text())["defaults"]
    assert defaults == signature


def test_estimator_params_merge_defaults_and_part():
    assert estimator_params("ppf", "conrod")["n_poses"] == 45
    assert estimator_params("ppf", "brake_disc")["n_poses"] == 23
    assert estimator_params("ppf", "crankshaft")["n_poses"] == 15
    assert estimator_params("ppf", "my_bracket")["n_poses"] == 15
    both = estimator_params("fgr+icp", "pipe")
    assert both["voxel_size"] == 0.05 and both["icp_iterations"] == 30
    assert estimator_params("not_configured") == {}


def test_estimator_params_reject_unknown_keys_in_one_line(tmp_path, monkeypatch):
    (tmp_path / "ppf.yaml").write_text("defaults: {n_poses: 15, seed: 0}\nparts:\n  conrod: {n_pose: 45}\n")
    monkeypatch.setattr(estimators.params, "CONFIG", tmp_path)
    with pytest.raises(UsageError) as err:
        estimator_params("ppf", "pipe")
    assert str(err.value) == (f"unknown parameter 'parts.conrod.n_pose' in {tmp_path / 'ppf.yaml'} "
                              "(did you mean 'parts.conrod.n_poses'?)")
    assert "\n" not in str(err.value)
    (tmp_path / "ppf.yaml").write_text("defaults: {n_poses: 15}\npart: {}\n")
    with pytest.raises(UsageError, match="unknown section 'part' in .*ppf.yaml \\(did you mean 'parts'\\?\\)"):
        estimator_params("ppf")
