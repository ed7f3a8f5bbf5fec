"""Estimator parameters per part from configs/estimators/<estimator>.yaml, validated.

This module reads files and knows no estimator: the registry's :func:`estimator_params`
says which files a name takes.
"""

from binsim.paths import CONFIG_DIR
from binsim.schema import check_keys, invalid, load_yaml

CONFIG = CONFIG_DIR / "estimators"
ICP_CONFIG = "icp"
SECTIONS = ("defaults", "parts", "icp")


def _mappings(path, data, where, allowed=None):
    """``defaults`` and ``parts`` of a parameter section, checked against the ``allowed`` names (default: its defaults)."""
    prefix = f"{where}." if where else ""
    defaults = data.get("defaults") or {}
    parts = data.get("parts") or {}
    for key, value in (("defaults", defaults), ("parts", parts)):
        if not isinstance(value, dict):
            raise invalid(f"{prefix}{key}", value, "a mapping", what="section", where=path)
    entries = [(f"{prefix}defaults", defaults)] if where else []
    for name, e in parts.items():
        if not isinstance(e, dict):
            raise invalid(f"{prefix}parts.{name}", e, "a mapping of parameters", what="section", where=path)
        entries.append((f"{prefix}parts.{name}", e))
    names = list(defaults) if allowed is None else allowed
    for label, e in entries:
        check_keys(e, names, what="parameter", prefix=f"{label}.", where=path)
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
    check_keys(data, SECTIONS, what="section", where=path)
    defaults, parts = _mappings(path, data, "")
    icp_section = data.get("icp") or {}
    if not isinstance(icp_section, dict):
        raise invalid("icp", icp_section, "a mapping with 'defaults' and 'parts'", what="section", where=path)
    icp_defaults, icp_parts = _mappings(path, icp_section, "icp", list(defaults))
    params = {**defaults, **(parts.get(part) or {})}
    if icp:
        params.update({**icp_defaults, **(icp_parts.get(part) or {})})
    return params


def file_params(stem, part=None, icp=False, own_icp=False):
    """
    Parameters of an estimator variant for a part, merged from the files in :data:`CONFIG`.

    Parameters
    ----------
    stem : str
      The base estimator's file name (``"ppf"``).
    part : str or None
      Part name; a part without an entry, or None, gets the defaults.
    icp : bool
      For the ``+icp`` variant.
    own_icp : bool
      The estimator refines by ICP itself: the variant takes its file's ``icp``
      section; otherwise ``icp.yaml`` (the ICP wrapper's) is added.

    Returns
    -------
    dict
      {} for an estimator without a file.

    Raises
    ------
    UsageError
      One line naming a section or parameter the file may not hold.
    """
    params = _section(stem, part, icp=icp and own_icp)
    if icp and not own_icp:
        params.update(_section(ICP_CONFIG, part))
    return params
