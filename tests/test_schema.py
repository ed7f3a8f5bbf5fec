"""One shape for every bad-input message (binsim.schema), and the sensor effect registry it checks."""

import numpy as np
import pytest

from binsim import config, presets, sensors
from binsim.errors import UsageError
from binsim.objects import load_object, parse_symmetries
from binsim.paths import CAD_DIR
from binsim.schema import Number, suggest
from evaluate import _checks
from evaluate import estimators
from evaluate.bench import load_bench_config
from evaluate.cli import main as bench_main

VALUE = r"^{}: must be .+$"  # <what> '<field>' = <value>[ in <file>]


def _sidecar(tmp_path, text="", units="mm"):
    path = tmp_path / "part.yaml"
    path.write_text(f"mesh: {CAD_DIR / 'conrod.stl'}\nunits: {units}\n{text}\n")
    return path


def _bench(tmp_path, text):
    path = tmp_path / "bench.yaml"
    path.write_text(text)
    return path


def _params(tmp_path, monkeypatch, text):
    (tmp_path / "ppf.yaml").write_text(text)
    monkeypatch.setattr(estimators.params, "CONFIG", tmp_path)
    return "ppf"


# (call of tmp_path and monkeypatch, the whole message as a regex)
CASES = [
    # scene config
    (lambda t, m: config.resolve(None, ["camera.width=0"]),
     r"^config field 'camera\.width' = 0: must be an integer in 1\.\.8192$"),
    (lambda t, m: config.resolve(None, ["camera.widht=3"]),
     r"^unknown config field 'camera\.widht' \(did you mean 'camera\.width'\?\)$"),
    (lambda t, m: config.resolve(None, ["bin.inner=[1, -2, 1]"]),
     r"^config field 'bin\.inner\[1\]' = -2: must be a length > 0 \(m\)$"),
    (lambda t, m: config.resolve(None, ["count=[5, 2]"]),
     r"^config field 'count\[1\]' = 2: must be null \(the part's max_count\) or an integer >= 5$"),
    (lambda t, m: config.resolve(None, ["physics.freeze_at_rest=1"]),
     r"^config field 'physics\.freeze_at_rest' = 1: must be true or false$"),
    (lambda t, m: config.resolve(None, ["physics.timestep=true"]),
     r"^config field 'physics\.timestep' = True: must be a step in \(0, 0\.02\] \(s\)$"),
    # sensor preset
    (lambda t, m: config.resolve(None, ["sensor.effects.dropout.rate=1.5"]),
     r"^config field 'sensor\.effects\.dropout\.rate' = 1\.5: must be a fraction in \[0, 1\)$"),
    (lambda t, m: presets.resolve("kinect"), r"^unknown sensor preset 'kinect' \(did you mean 'kinect-v1'\?\)$"),
    (lambda t, m: presets.resolve({"name": "x", "effects": {"nguyen_noise": {"sigma": 1}}}),
     r"^unknown config field 'sensor\.effects\.nguyen_noise\.sigma'; allowed: none$"),
    (lambda t, m: presets.resolve({"name": "x", "geometry": {"focal_px": -1}}),
     r"^config field 'sensor\.geometry\.focal_px' = -1: must be null \(not set\) or a focal length > 0 \(px\)$"),
    (lambda t, m: presets.resolve({"name": "x", "effects": {"projector_shadow": {}}}),
     r"^config field 'sensor\.geometry\.projector' = None: must be set \(the effect 'projector_shadow' needs it\)$"),
    # part and sidecar
    (lambda t, m: load_object("conrd"), r"^unknown part 'conrd' \(did you mean 'conrod'\?\)$"),
    (lambda t, m: load_object(_sidecar(t, "density: 0.5")),
     r"^sidecar field 'density' = 0\.5 in \S+part\.yaml: must be a density >= 1 \(kg/m\^3\)$"),
    (lambda t, m: load_object(_sidecar(t, "max_count: 2.5")),
     r"^sidecar field 'max_count' = 2\.5 in \S+part\.yaml: must be an integer >= 1$"),
    (lambda t, m: load_object(_sidecar(t, units="mmm")),
     r"^unknown unit 'mmm' in \S+part\.yaml \(did you mean 'mm'\?\)$"),
    (lambda t, m: parse_symmetries({"discret": []}, "x.yaml"),
     r"^unknown sidecar field 'symmetries\.discret' in x\.yaml \(did you mean 'symmetries\.discrete'\?\)$"),
    # estimator registry and parameters
    (lambda t, m: estimators.make("pff"), r"^unknown estimator 'pff' \(did you mean 'ppf'\?\)$"),
    (lambda t, m: estimators.make("ppf", sampling=0.1),
     r"^unknown parameter 'sampling' in estimator 'ppf' \(did you mean 'sampling_rate'\?\)$"),
    (lambda t, m: estimators.estimator_params(_params(t, m, "defaults: {n_poses: 1}\nparts: {conrod: {n_pose: 2}}\n")),
     r"^unknown parameter 'parts\.conrod\.n_pose' in \S+ppf\.yaml \(did you mean 'parts\.conrod\.n_poses'\?\)$"),
    (lambda t, m: estimators.estimator_params(_params(t, m, "defaults: {}\nicp: 3\n")),
     r"^section 'icp' = 3 in \S+ppf\.yaml: must be a mapping with 'defaults' and 'parts'$"),
    # bench config
    (lambda t, m: load_bench_config(_bench(t, "tau_rot: 0\n")),
     r"^bench config field 'tau_rot' = 0: must be a number > 0 \(degrees\)$"),
    (lambda t, m: load_bench_config(_bench(t, "workers: 0\n")),
     r"^bench config field 'workers' = 0: must be null \(all CPUs\) or an integer >= 1$"),
    (lambda t, m: load_bench_config(_bench(t, "tau_rott: 30\n")),
     r"^unknown bench config field 'tau_rott' in \S+bench\.yaml \(did you mean 'tau_rot'\?\)$"),
]


@pytest.mark.parametrize("call, pattern", CASES)
def test_bad_input_is_one_line_of_one_shape(call, pattern, tmp_path, monkeypatch):
    with pytest.raises(UsageError, match=pattern) as err:
        call(tmp_path, monkeypatch)
    assert "\n" not in str(err.value)


def test_bad_bench_config_ends_in_exit_code_2(tmp_path, capsys):
    path = _bench(tmp_path, "min_visib: 2\n")
    assert bench_main(["score", "x.csv", "--data", "x.h5", "--config", str(path)]) == 2
    assert capsys.readouterr().err.strip() == ("bench: error: bench config field 'min_visib' = 2: "
                                               "must be a number in [0, 1]")


def test_argument_checks_raise_the_usage_error_of_the_clis():
    with pytest.raises(UsageError, match="diameter"):
        _checks.positive(-1.0, "diameter")
    with pytest.raises(ValueError):  # still a ValueError for callers of the Python API
        _checks.rotations(2 * np.eye(3), "R")


@pytest.mark.parametrize("rule, allowed", [
    (Number(), "a number"),
    (Number(integer=True, min=0), "an integer >= 0"),
    (Number(min=1, max=8192, integer=True), "an integer in 1..8192"),
    (Number(min=0, max=0.02, min_open=True, noun="a step", unit="s"), "a step in (0, 0.02] (s)"),
    (Number(min=0, max=1, max_open=True, noun="a fraction"), "a fraction in [0, 1)"),
    (Number(max=5, max_open=True), "a number < 5"),
    (Number(min=1, integer=True, null="all CPUs"), "null (all CPUs) or an integer >= 1"),
])
def test_number_says_what_it_allows(rule, allowed):
    assert rule.allowed() == allowed


def test_number_checks_types_and_bounds():
    assert Number(min=0).check(3, "x") == 3.0 and isinstance(Number(integer=True).check(3, "x"), int)
    assert Number(null="unset").check(None, "x") is None
    for bad in (True, "1", float("nan"), float("inf"), None, -1):
        assert not Number(min=0).accepts(bad)
    assert not Number(integer=True).accepts(2.0)
    assert Number(min=0, min_open=True).accepts(1e-9) and not Number(min=0, min_open=True).accepts(0)


def test_suggest_names_the_closest_or_all():
    assert suggest("widht", ["width", "height"], "camera.") == " (did you mean 'camera.width'?)"
    assert suggest("zzz", ["a", "b"]) == "; allowed: a, b"
    assert suggest("zzz", []) == "; allowed: none"


# -- the sensor effect registry ------------------------------------------------------------------

def test_effects_are_listed_stage_by_stage_and_their_defaults_are_allowed():
    stages = [sensors.STAGES.index(fx.stage) for fx in sensors.EFFECTS.values()]
    assert stages == sorted(stages)  # the registry's order is the order of application
    for name, fx in sensors.EFFECTS.items():
        assert fx.name == name and set(fx.needs) <= set(presets.GEOMETRY)
        for key, (default, rule) in fx.params.items():
            assert rule.check(default, key) == default


def test_a_preset_lists_its_effects_in_the_order_of_application():
    names = list(sensors.EFFECTS)
    geometry = {"focal_px": 500.0, "projector": [0.05, 0, 0]}
    preset = presets.resolve({"name": "all", "geometry": geometry, "effects": {n: {} for n in reversed(names)}})
    assert list(preset["effects"]) == names
    assert sensors.needs_normals(preset) and not sensors.needs_normals(presets.resolve("gaussian"))


def test_depth_sigma_adds_the_effects_variances():
    geometry = {"focal_px": 500.0, "projector": [0.05, 0, 0]}
    preset = presets.resolve({"name": "x", "geometry": geometry, "effects": {
        "range_noise": {"sigma": 0.001}, "disparity_noise": {"sigma_px": 0.1}, "storage_quantisation": {"step": 0.001},
        "lateral_jitter": {}}})
    z = 1.5
    expected = np.sqrt(0.001 ** 2 + (z ** 2 * 0.1 / (500 * 0.05)) ** 2 + 0.001 ** 2 / 12)
    assert sensors.depth_sigma(preset, z) == pytest.approx(expected, rel=1e-12)
