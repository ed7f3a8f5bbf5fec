"""Scene configuration: YAML defaults, user overrides, validated once at the edge."""

import copy

import numpy as np
import yaml

from .errors import UsageError
from . import presets
from .paths import CONFIG_DIR
from .pinhole import look_at
from .schema import Number, invalid, load_yaml, unknown

DEFAULT_SCENE = CONFIG_DIR / "scene" / "default.yaml"
# A layout's own defaults, applied over DEFAULT_SCENE before the user's layers.
LAYOUTS = {"bin": None, "table": CONFIG_DIR / "scene" / "table.yaml"}
CHOICES = {"layout.type": tuple(LAYOUTS), "sequence.pick": ("top", "random")}
CHANGES = ("pick", "assemble", "none")

_LENGTH = Number(min=0, min_open=True, noun="a length", unit="m")
_SHARE = Number(min=0, max=1, noun="a fraction")
_ALBEDO = Number(min=0, max=1, noun="an albedo")
# Field -> allowed numbers (each entry of a vector). Other numeric fields only need the default's type.
_RULES = {
    "seed": Number(min=0, max=2**63 - 1, integer=True),  # stored as an int64 attribute
    "bin.inner": _LENGTH,
    "bin.wall": _LENGTH,
    "bin.friction": Number(min=0),
    "bin.reflectance": Number(min=0, max=1, noun="a reflectance"),
    "bin.specular": _SHARE,
    "bin.color": _ALBEDO,
    "layout.area": _LENGTH,
    "layout.min_gap": Number(min=0, noun="a length", unit="m"),
    "layout.drop_height": Number(min=0, noun="a length", unit="m"),
    "table.size": _LENGTH,
    "table.thickness": _LENGTH,
    "table.friction": Number(min=0),
    "table.color": _ALBEDO,
    "table.reflectance": Number(min=0, max=1, noun="a reflectance"),
    "table.specular": _SHARE,
    "light.ambient": _SHARE,
    "light.diffuse": _SHARE,
    "light.background": _ALBEDO,
    "sequence.steps": Number(min=0, max=10_000, integer=True),
    "sequence.captures": Number(min=1, max=1_000, integer=True),
    **{f"sequence.changes.{kind}": Number(min=0, noun="a weight") for kind in CHANGES},
    "sequence.pick_min_visib": _SHARE,
    "physics.timestep": Number(min=0, max=0.02, min_open=True, noun="a step", unit="s"),
    "physics.solver_iterations": Number(min=1, integer=True),
    "physics.rolling_friction": Number(min=0, noun="a coefficient"),
    "physics.max_time": Number(min=0, min_open=True, noun="a duration", unit="s"),
    "physics.settle_window": Number(min=0, min_open=True, noun="a duration", unit="s"),
    "physics.settle_linear": Number(min=0, min_open=True, noun="a speed", unit="m/s"),
    "physics.settle_angular": Number(min=0, min_open=True, noun="a rate", unit="rad/s"),
    "physics.spawn_clearance": Number(min=0, noun="a length", unit="m"),
    "physics.max_spawn_attempts": Number(min=1, integer=True),
    "physics.resettle_time": Number(min=0, min_open=True, noun="a duration", unit="s"),
    "physics.substeps": Number(min=1, max=64, integer=True),
    "camera.width": Number(min=1, max=8192, integer=True),
    "camera.height": Number(min=1, max=8192, integer=True),
    "camera.fx": Number(min=0, min_open=True, noun="a focal length", unit="px"),
    "camera.fy": Number(min=0, min_open=True, noun="a focal length", unit="px"),
    "camera.cx": Number(null="the image centre, (width - 1) / 2", unit="px"),
    "camera.cy": Number(null="the image centre, (height - 1) / 2", unit="px"),
    "camera.tilt": Number(min=0, max=80, noun="an angle from straight down", unit="degrees",
                          null="position as given"),
    "camera.distance": Number(min=0, min_open=True, noun="a length", unit="m", null="|position - look_at|"),
    "model_points": Number(min=16, max=1_000_000, integer=True),
}
_VECTORS = {"bin.inner": 3, "bin.color": 3, "layout.area": 2, "table.size": 2, "table.color": 3,
            "light.position": 3, "light.background": 3, "camera.position": 3, "camera.look_at": 3, "camera.up": 3}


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
        for i, p in enumerate(parents):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):  # e.g. sensor.effects.range_noise=false, then its .sigma
                raise invalid(".".join(parents[:i + 1]), node, f"a mapping to set '{key}' in")
        node[leaf] = value
    return out


def merge(base, override, prefix=""):
    """Deep-merge ``override`` into a copy of ``base``; unknown fields are errors with a suggestion."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        field = f"{prefix}{key}"
        if key not in base:
            raise unknown(key, base, prefix=prefix)
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise invalid(field, value, "a mapping of its fields")
            out[key] = merge(base[key], value, f"{field}.")
        else:
            out[key] = value
    return out


def _check_leaf(field, value, default):
    if field == "count":
        return _check_count(value)
    if field in CHOICES:
        if value not in CHOICES[field]:
            raise invalid(field, value, f"one of {', '.join(CHOICES[field])}")
        return value
    if field == "bin.mesh":
        if value is not None and not isinstance(value, str):
            raise invalid(field, value, "null or a mesh path")
        return value
    if field in _VECTORS:
        n = _VECTORS[field]
        if not (isinstance(value, (list, tuple)) and len(value) == n):
            raise invalid(field, value, f"a list of {n} numbers")
        rule = _RULES.get(field, Number())
        return [rule.check(v, f"{field}[{i}]") for i, v in enumerate(value)]
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise invalid(field, value, "true or false")
        return value
    if isinstance(default, (int, float)) or field in _RULES:
        return _RULES.get(field, Number(integer=isinstance(default, int))).check(value, field)
    if isinstance(default, str) and not isinstance(value, str):
        raise invalid(field, value, "a string")
    return value


def _check_count(value):
    if value == "each":
        return value
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise invalid("count", value, "[min, max], a list of 2, or \"each\"")
    lo = Number(min=0, integer=True).check(value[0], "count[0]")
    hi = Number(min=max(lo, 1), integer=True, null="the part's max_count").check(value[1], "count[1]")
    return [lo, hi]


def _check_sequence(cfg):
    # Each weight is checked by _validate (the merge refused unknown ones); here only what they mean together.
    seq = cfg["sequence"]
    weights = seq["changes"]
    if seq["steps"] and sum(weights.values()) <= 0:
        raise invalid("sequence.changes", weights, "weights with a positive sum (steps need a change)")
    if seq["steps"] and weights.get("assemble", 0) > 0 and cfg["layout"]["type"] != "table":
        raise invalid("sequence.changes.assemble", weights["assemble"],
                      "0 with layout.type bin (parts are assembled on a table only)")


def _place_camera(cam):
    """With ``tilt`` set, the camera sits ``distance`` from ``look_at``, tilted from straight down towards -y."""
    if cam["tilt"] is None:
        return
    target = np.asarray(cam["look_at"], dtype=float)
    d = cam["distance"] or float(np.linalg.norm(np.asarray(cam["position"], dtype=float) - target))
    if d <= 0:
        raise invalid("camera.distance", cam["distance"], "a length > 0 (m) when position equals look_at")
    t = np.radians(cam["tilt"])
    cam["position"] = (target + d * np.array([0.0, -np.sin(t), np.cos(t)])).round(12).tolist()
    cam["distance"] = d


def _resolve_camera(cam):
    """Fill in a centred principal point and refuse a camera that cannot see the bin.

    The world origin is the centre of the bin floor (box bin and bin mesh alike) or of the
    table, so it must lie in front of the camera and inside the image.
    """
    _place_camera(cam)
    for c, size in (("cx", "width"), ("cy", "height")):
        if cam[c] is None:
            cam[c] = (cam[size] - 1) / 2
        Number(min=0, max=cam[size] - 1, noun=f"a coordinate inside the {cam['width']}x{cam['height']} image,",
               unit="px").check(cam[c], f"camera.{c}")
    try:
        T_world_camera = look_at(cam["position"], cam["look_at"], cam["up"])
    except ValueError as e:
        raise UsageError(f"config field 'camera' = position {cam['position']}, look_at {cam['look_at']}, "
                         f"up {cam['up']}: {e}") from None
    x, y, z = np.linalg.inv(T_world_camera)[:3, 3]  # the bin floor centre in the camera frame
    if z <= 0:
        where = "behind the camera"
    else:
        u, v = cam["fx"] * x / z + cam["cx"], cam["fy"] * y / z + cam["cy"]
        if 0 <= u <= cam["width"] - 1 and 0 <= v <= cam["height"] - 1:
            return
        where = f"at pixel ({u:.0f}, {v:.0f}), outside the {cam['width']}x{cam['height']} image"
    raise UsageError(f"config field 'camera' = position {cam['position']}, look_at {cam['look_at']}: "
                     f"must see the bin floor centre (the world origin), which is {where}")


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
        ``layout="table"`` sets ``layout.type`` (``--layout``).

    Returns
    -------
    dict
        Every field, validated and typed; ``camera.cx`` / ``cy`` filled in when null;
        ``sensor`` is the resolved preset (see :func:`binsim.presets.resolve`).
    """
    defaults = load_yaml(DEFAULT_SCENE)
    sets = list(sets or ())
    layout = fields.pop("layout", None)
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
    if layout is not None:
        flag_layer["layout"] = {"type": layout}
    cfg = copy.deepcopy(defaults)
    for layer in (file_layer, set_layer, flag_layer):
        cfg = merge(cfg, layer)
    layout_file = LAYOUTS.get(cfg["layout"]["type"])
    if layout_file is not None:  # the layout's defaults under the user's layers
        cfg = merge(defaults, load_yaml(layout_file))
        for layer in (file_layer, set_layer, flag_layer):
            cfg = merge(cfg, layer)
    _validate(cfg, defaults)
    _check_sequence(cfg)
    _resolve_camera(cfg["camera"])
    cfg["sensor"] = presets.resolve(sensor, refine)
    return cfg
