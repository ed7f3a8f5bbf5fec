"""Scene configuration: YAML defaults, user overrides, validated once at the edge."""

import copy
import difflib
from pathlib import Path

import yaml

from .errors import UsageError
from . import presets
from .paths import CONFIG_DIR
from .schema import load_yaml

DEFAULT_SCENE = CONFIG_DIR / "scene" / "default.yaml"


def _positive(v):
    return v > 0


def _non_negative(v):
    return v >= 0


# Field -> (check, what is allowed). Fields not listed only need the default's type.
_RULES = {
    "seed": (_non_negative, "an integer >= 0"),
    "bin.wall": (_positive, "a length > 0 (m)"),
    "bin.friction": (_non_negative, "a number >= 0"),
    "bin.reflectance": (lambda v: 0 <= v <= 1, "a reflectance in [0, 1]"),
    "bin.specular": (lambda v: 0 <= v <= 1, "a fraction in [0, 1]"),
    "physics.timestep": (lambda v: 0 < v <= 0.02, "a step in (0, 0.02] s"),
    "physics.solver_iterations": (_positive, "an integer > 0"),
    "physics.rolling_friction": (_non_negative, "a coefficient >= 0"),
    "physics.max_time": (_positive, "a duration > 0 s"),
    "physics.settle_window": (_positive, "a duration > 0 s"),
    "physics.settle_linear": (_positive, "a speed > 0 m/s"),
    "physics.settle_angular": (_positive, "a rate > 0 rad/s"),
    "physics.spawn_clearance": (_non_negative, "a length >= 0 (m)"),
    "physics.max_spawn_attempts": (_positive, "an integer > 0"),
    "camera.width": (lambda v: 0 < v <= 8192, "an integer in 1..8192"),
    "camera.height": (lambda v: 0 < v <= 8192, "an integer in 1..8192"),
    "camera.fx": (_positive, "a focal length > 0 px"),
    "camera.fy": (_positive, "a focal length > 0 px"),
    "model_points": (lambda v: 16 <= v <= 1_000_000, "an integer in 16..1000000"),
}
_VECTORS = {"bin.inner": 3, "camera.position": 3, "camera.look_at": 3, "camera.up": 3, "count": 2}
_NULLABLE = {"bin.mesh", "count"}


def parse_set(items):
    """Turn ``["camera.width=640", ...]`` into a nested override mapping (values parsed as YAML)."""
    out = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set {item!r}: expected key=value, e.g. camera.width=640")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise UsageError(f"--set {item!r}: value {text!r} is not valid YAML") from None
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def merge(base, override, prefix=""):
    """Deep-merge ``override`` into a copy of ``base``; unknown fields are errors with a suggestion."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        field = f"{prefix}{key}"
        if key not in base:
            hint = difflib.get_close_matches(str(key), [str(k) for k in base], n=1)
            extra = f" (did you mean '{prefix}{hint[0]}'?)" if hint else ""
            raise UsageError(f"unknown config field '{field}'{extra}")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise UsageError(f"config field '{field}' must be a mapping, got {value!r}")
            out[key] = merge(base[key], value, f"{field}.")
        else:
            out[key] = value
    return out


def _check_leaf(field, value, default):
    if value is None and field in _NULLABLE:
        return value
    if field in _VECTORS:
        n = _VECTORS[field]
        if not (isinstance(value, (list, tuple)) and len(value) == n):
            raise UsageError(f"config field '{field}' = {value!r}: must be a list of {n} numbers")
        if field == "count":
            return _check_count(value)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise UsageError(f"config field '{field}' = {value!r}: must be a list of {n} numbers")
        if field == "bin.inner" and min(value) <= 0:
            raise UsageError(f"config field '{field}' = {value!r}: all sizes must be > 0 (m)")
        return [float(v) for v in value]
    if isinstance(default, bool) or isinstance(value, bool):
        if not isinstance(value, bool) or not isinstance(default, bool):
            raise UsageError(f"config field '{field}' = {value!r}: must be true or false")
    elif isinstance(default, int) and not isinstance(value, int):
        raise UsageError(f"config field '{field}' = {value!r}: must be an integer")
    elif isinstance(default, float) and not isinstance(value, (int, float)):
        raise UsageError(f"config field '{field}' = {value!r}: must be a number")
    elif isinstance(default, str) and not isinstance(value, str):
        raise UsageError(f"config field '{field}' = {value!r}: must be a string")
    if field in _RULES:
        ok, allowed = _RULES[field]
        if not ok(value):
            raise UsageError(f"config field '{field}' = {value!r}: must be {allowed}")
    return float(value) if isinstance(default, float) else value


def _check_count(value):
    lo, hi = value
    if not isinstance(lo, int) or isinstance(lo, bool) or lo < 0:
        raise UsageError(f"config field 'count' = {value!r}: min must be an integer >= 0")
    if hi is not None and (not isinstance(hi, int) or isinstance(hi, bool) or hi < max(lo, 1)):
        raise UsageError(f"config field 'count' = {value!r}: max must be null or an integer >= max(min, 1)")
    return [lo, hi]


def _validate(cfg, defaults, prefix=""):
    for key, default in defaults.items():
        field = f"{prefix}{key}"
        if isinstance(default, dict):
            _validate(cfg[key], default, f"{field}.")
        else:
            cfg[key] = _check_leaf(field, cfg[key], default)


def resolve(config_file=None, sets=None, **fields):
    """Build the full, validated scene config.

    Parameters
    ----------
    config_file : path or None
        A YAML file holding any subset of the fields of ``configs/scene/default.yaml``.
    sets : list of str
        ``key=value`` overrides, dotted keys (``camera.width=640``), applied last.
    **fields
        Top-level overrides from CLI flags (e.g. ``seed=3``); ``None`` values are ignored.

    Returns
    -------
    dict
        Every field, validated and typed; ``sensor`` is the resolved preset (see
        :func:`binsim.presets.resolve`).
    """
    defaults = load_yaml(DEFAULT_SCENE)
    sets = list(sets or ())
    picks = [s for s in sets if s.partition("=")[0] == "sensor"]  # --set sensor=NAME picks a preset
    file_layer = load_yaml(config_file) if config_file else {}
    set_layer = parse_set([s for s in sets if s not in picks])
    flag_layer = {k: v for k, v in fields.items() if v is not None}
    # The sensor is a preset (name, YAML path or mapping): the last one given wins, and
    # --set sensor.<field>=... (e.g. sensor.effects.range_noise.sigma=0.001) refines it.
    sensor = defaults.pop("sensor")
    for layer in (file_layer, parse_set(picks), flag_layer):
        sensor = layer.pop("sensor", sensor)
    refine = set_layer.pop("sensor", {})
    cfg = copy.deepcopy(defaults)
    for layer in (file_layer, set_layer, flag_layer):
        cfg = merge(cfg, layer)
    _validate(cfg, defaults)
    cfg["sensor"] = presets.resolve(sensor, refine)
    if cfg["bin"]["mesh"] is not None and not isinstance(cfg["bin"]["mesh"], str):
        raise UsageError(f"config field 'bin.mesh' = {cfg['bin']['mesh']!r}: must be null or a mesh path")
    return cfg
