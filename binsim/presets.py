"""Sensor presets: a device's geometry and its effects' parameters (configs/sensor/*.yaml), validated once."""

import copy
import difflib
from pathlib import Path

from .errors import UsageError
from .paths import CONFIG_DIR
from .schema import load_yaml

SENSOR_DIR = CONFIG_DIR / "sensor"


def _positive(v):
    return v > 0


def _non_negative(v):
    return v >= 0


def _fraction(v):
    return 0 <= v < 1


def _unit(v):
    return 0 <= v <= 1


# Effect -> parameter -> (default, check, what is allowed). binsim.sensors.apply runs them in this order.
EFFECTS = {
    "lateral_jitter": {"sigma_px": (0.8, _non_negative, "a standard deviation >= 0 (device pixels)"),
                       "angle_gain": (0.035, _non_negative, "a number >= 0 (device pixels)")},
    "projector_shadow": {"tolerance": (0.0005, _positive, "a length > 0 (m)")},
    "mixed_pixels": {"jump": (0.01, _positive, "a depth step > 0 (m)"),
                     "fraction": (1.0, _unit, "a fraction in [0, 1]")},
    "nguyen_noise": {},
    "disparity_noise": {"sigma_px": (0.08, _non_negative, "a standard deviation >= 0 (device pixels)")},
    "range_noise": {"sigma": (0.0003, _non_negative, "a standard deviation >= 0 (m)")},
    "tof_noise": {"sigma": (0.0015, _non_negative, "a standard deviation >= 0 (m)")},
    "disparity_quantisation": {"step_px": (0.125, _positive, "a disparity step > 0 (device pixels)")},
    "dropout": {"threshold": (0.05, _non_negative, "a signal level >= 0"),
                "softness": (0.02, _positive, "a signal spread > 0"),
                "rate": (0.0, _fraction, "a fraction in [0, 1)")},
    "outliers": {"fraction": (0.001, _fraction, "a fraction in [0, 1)")},
    "storage_quantisation": {"step": (0.0001, _positive, "a depth step > 0 (m)")},
}
# Geometry fields an effect cannot do without.
NEEDS = {"lateral_jitter": ("focal_px",), "projector_shadow": ("projector",),
         "disparity_noise": ("focal_px", "projector"), "disparity_quantisation": ("focal_px", "projector")}
GEOMETRY = ("focal_px", "projector", "range")
TEXT = ("name", "class", "description")
FIELDS = TEXT + ("sources", "geometry", "effects")


def builtin_names():
    """Names of the presets shipped in ``configs/sensor/``."""
    return sorted(p.stem for p in SENSOR_DIR.glob("*.yaml"))


def _unknown(field, key, known):
    hint = difflib.get_close_matches(str(key), [str(k) for k in known], n=1)
    extra = f" (did you mean '{field}{hint[0]}'?)" if hint else f"; allowed: {', '.join(known)}"
    return UsageError(f"unknown config field '{field}{key}'{extra}")


def _load(spec):
    if isinstance(spec, dict):
        return copy.deepcopy(spec)
    if not isinstance(spec, str):
        raise UsageError(f"config field 'sensor' = {spec!r}: must be a preset name, a YAML file or a mapping")
    if Path(spec).suffix.lower() in {".yaml", ".yml"}:
        raw = load_yaml(spec)
        raw.setdefault("name", Path(spec).stem)
        return raw
    if not (SENSOR_DIR / f"{spec}.yaml").exists():
        hint = difflib.get_close_matches(spec, builtin_names(), n=1)
        extra = f"did you mean '{hint[0]}'?" if hint else f"presets: {', '.join(builtin_names())}"
        raise UsageError(f"sensor {spec!r}: no such preset or .yaml file; {extra} ('binsim sensors' lists them)")
    return load_yaml(SENSOR_DIR / f"{spec}.yaml")


def _merge(preset, override):
    """``override`` (nested, from ``--set sensor.<field>=...``) into ``preset``; ``false`` removes an effect."""
    for key, value in override.items():
        if key not in FIELDS:
            raise _unknown("sensor.", key, FIELDS)
        if key in ("geometry", "effects"):
            if not isinstance(value, dict):
                raise UsageError(f"config field 'sensor.{key}' must be a mapping, got {value!r}")
            node = preset[key] = dict(preset.get(key) or {})
            for name, sub in value.items():
                if key == "effects" and isinstance(sub, dict) and isinstance(node.get(name), dict):
                    node[name] = {**node[name], **sub}
                else:
                    node[name] = sub
        else:
            preset[key] = value
    return preset


def _number(field, value, check=None, allowed=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UsageError(f"config field '{field}' = {value!r}: must be a number")
    if check is not None and not check(value):
        raise UsageError(f"config field '{field}' = {value!r}: must be {allowed}")
    return float(value)


def _geometry(raw):
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise UsageError(f"config field 'sensor.geometry' = {raw!r}: must be a mapping")
    for key in raw:
        if key not in GEOMETRY:
            raise _unknown("sensor.geometry.", key, GEOMETRY)
    out = {"focal_px": None, "projector": None, "range": None}
    if raw.get("focal_px") is not None:
        out["focal_px"] = _number("sensor.geometry.focal_px", raw["focal_px"], _positive, "a focal length > 0 px")
    for key, n in (("projector", 3), ("range", 2)):
        value = raw.get(key)
        if value is None:
            continue
        if not (isinstance(value, (list, tuple)) and len(value) == n):
            raise UsageError(f"config field 'sensor.geometry.{key}' = {value!r}: must be null or a list of {n} numbers")
        out[key] = [_number(f"sensor.geometry.{key}", v) for v in value]
    if out["projector"] is not None and sum(v * v for v in out["projector"]) == 0:
        raise UsageError("config field 'sensor.geometry.projector' = [0, 0, 0]: must be off the camera centre "
                         "(it sets the baseline)")
    if out["range"] is not None and not 0 <= out["range"][0] < out["range"][1]:
        raise UsageError(f"config field 'sensor.geometry.range' = {raw['range']!r}: must be [min, max] "
                         "with 0 <= min < max (m)")
    return out


def _effects(raw, geometry):
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise UsageError(f"config field 'sensor.effects' = {raw!r}: must be a mapping of effect names")
    out = {}
    for name in raw:
        if name not in EFFECTS:
            raise _unknown("sensor.effects.", name, list(EFFECTS))
    for name, schema in EFFECTS.items():  # in the order of application
        params = raw.get(name, False)
        if params is False:
            continue
        params = {} if params is None else params
        if not isinstance(params, dict):
            raise UsageError(f"config field 'sensor.effects.{name}' = {params!r}: must be a mapping of "
                             "parameters, {} for the defaults, or false to leave it out")
        for key in params:
            if not schema:
                raise UsageError(f"config field 'sensor.effects.{name}.{key}': the effect '{name}' takes no parameters")
            if key not in schema:
                raise _unknown(f"sensor.effects.{name}.", key, list(schema))
        out[name] = {key: _number(f"sensor.effects.{name}.{key}", params.get(key, default), check, allowed)
                     for key, (default, check, allowed) in schema.items()}
        for need in NEEDS.get(name, ()):
            if geometry[need] is None:
                raise UsageError(f"config field 'sensor.geometry.{need}' is needed by the effect '{name}'")
    return out


def resolve(spec, override=None):
    """Load and validate a sensor preset.

    Parameters
    ----------
    spec : str or dict
        A built-in preset name (``configs/sensor/<name>.yaml``), a path to a preset YAML, or a
        preset mapping (e.g. the resolved ``sensor`` of a dataset's config).
    override : dict or None
        Nested fields to change, as parsed from ``--set sensor.<field>=value``.

    Returns
    -------
    dict
        ``name``, ``class``, ``description``, ``sources`` (list of str), ``geometry``
        (``focal_px`` px, ``projector`` (3,) m in the camera frame, ``range`` [min, max] m; each
        possibly None) and ``effects`` (name -> every parameter, in the order of application).
        Resolving the result again returns it unchanged.
    """
    raw = _merge(_load(spec), override or {})
    for key in raw:
        if key not in FIELDS:
            raise _unknown("sensor.", key, FIELDS)
    out = {}
    for key in TEXT:
        value = raw.get(key, "")
        if not isinstance(value, str) or (key == "name" and not value):
            raise UsageError(f"config field 'sensor.{key}' = {value!r}: must be a{' non-empty' * (key == 'name')} string")
        out[key] = value
    sources = raw.get("sources") or []
    if not (isinstance(sources, list) and all(isinstance(s, str) for s in sources)):
        raise UsageError(f"config field 'sensor.sources' = {sources!r}: must be a list of strings")
    out["sources"] = list(sources)
    out["geometry"] = _geometry(raw.get("geometry"))
    out["effects"] = _effects(raw.get("effects"), out["geometry"])
    return out


def baseline(preset):
    """Camera-to-projector distance, metres (the triangulation baseline)."""
    return sum(v * v for v in preset["geometry"]["projector"]) ** 0.5
