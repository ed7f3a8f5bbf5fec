"""Estimator parameters per part from configs/estimators/<estimator>.yaml, validated."""

from binsim.schema import load_yaml
from binsim.errors import UsageError
from binsim.paths import CONFIG_DIR

CONFIG = CONFIG_DIR / "estimators"
ICP_CONFIG = "icp"


def _mappings(path, data, where, allowed=None):
    """``defaults`` and ``parts`` of a parameter section, checked against the ``allowed`` names (default: its defaults)."""
    prefix = f"{where}." if where else ""
    defaults = data.get("defaults") or {}
    parts = data.get("parts") or {}
    if not isinstance(defaults, dict) or not isinstance(parts, dict):
        raise UsageError(f"{path}: '{prefix}defaults' and '{prefix}parts' must be mappings")
    entries = [(f"{prefix}defaults", defaults)] if where else []
    for name, e in parts.items():
        if not isinstance(e, dict):
            raise UsageError(f"{path}: {prefix}parts.{name} must be a mapping of parameters")
        entries.append((f"{prefix}parts.{name}", e))
    names = list(defaults) if allowed is None else allowed
    for label, e in entries:
        unknown = sorted(set(e) - set(names))
        if unknown:
            raise UsageError(f"{path}: {label}.{unknown[0]} is not a parameter; allowed: {', '.join(names)}")
    return defaults, parts


def _section(stem, part, icp=False):
    """
    Defaults of ``<stem>.yaml`` updated with the part's entries ({} without a file).

    With ``icp`` the file's ``icp`` section (its own ``defaults`` and
    ``parts``, over the same parameter names) is applied on top: the settings
    of an estimator's own ``+icp`` variant.
    """
    path = CONFIG / f"{stem}.yaml"
    if not path.exists():
        return {}
    data = load_yaml(path)
    extra = sorted(set(data) - {"defaults", "parts", "icp"})
    if extra:
        raise UsageError(f"{path}: unknown section {extra[0]!r}; allowed: defaults, parts, icp")
    defaults, parts = _mappings(path, data, "")
    icp_section = data.get("icp") or {}
    if not isinstance(icp_section, dict):
        raise UsageError(f"{path}: 'icp' must be a mapping with 'defaults' and 'parts'")
    icp_defaults, icp_parts = _mappings(path, icp_section, "icp", list(defaults))
    params = {**defaults, **(parts.get(part) or {})}
    if icp:
        params.update({**icp_defaults, **(icp_parts.get(part) or {})})
    return params


def estimator_params(name, part=None):
    """
    Parameters of an estimator for a part: the YAML defaults updated with the part's entries.

    Parameters
    ----------
    name : str
      Estimator name; ``"fgr+icp"`` merges ``fgr.yaml`` and ``icp.yaml``, and
      for an estimator that refines itself (``"ppf+icp"``) ``ppf.yaml``'s
      ``icp`` section.
    part : str or None
      Part name (``"conrod"``); a part without an entry, or None, gets the defaults.

    Returns
    -------
    dict
      Keyword arguments for ``make(name, **params)``; {} for an estimator without a config file.

    Raises
    ------
    UsageError
      One line naming a key that is not among the file's ``defaults``, and the allowed ones.
    """
    from . import parse_name, spec

    base, icp = parse_name(name)
    own = icp and spec(base).icp_param is not None
    params = _section(base, part, icp=own)
    if icp and not own:
        params.update(_section(ICP_CONFIG, part))
    return params
