"""Reading and checking user data (YAML files, config fields) with one-line errors."""

from pathlib import Path

import yaml

from .errors import UsageError


def load_yaml(path):
    """Read a YAML mapping, with a one-line error when the file is missing or malformed."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise UsageError(f"config file not found: {path}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark else ""
        raise UsageError(f"config file {path} is not valid YAML{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UsageError(f"config file {path} must hold a mapping of fields, got {type(data).__name__}")
    return data
