"""Reading and checking user data (YAML files, config fields, names) with one-line errors of one shape.

Bad values read ``<what> '<field>' = <value>: must be <allowed>``; unknown names read
``unknown <what> '<field>' (did you mean '<x>'?)``, or ``...; allowed: a, b`` when nothing is
close. Both may name the file after the field (`` in <where>``). The CLIs turn the
:class:`~binsim.errors.UsageError` into that line and exit code 2.

>>> Number(min=0, min_open=True, noun="a length", unit="m").check(-1, "bin.wall")
Traceback (most recent call last):
...
binsim.errors.UsageError: config field 'bin.wall' = -1: must be a length > 0 (m)
"""

import difflib
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from .errors import UsageError


# Config files are hand-written and a few kB; the YAML parser needs minutes for tens of MB.
MAX_YAML_BYTES = 1 << 20


def load_yaml(path):
    """Read a YAML mapping, with a one-line error when the file is missing, too large, not text or malformed.

    Files over :data:`MAX_YAML_BYTES` (1 MiB) are refused before they are parsed.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise UsageError(f"config file {path} is {size / 2**20:.1f} MiB: must be at most "
                             f"{MAX_YAML_BYTES >> 20} MiB of YAML")
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"config file not found: {path}") from None
    except IsADirectoryError:
        raise UsageError(f"config file {path} is a directory: must be a YAML file") from None
    except UnicodeDecodeError as e:
        raise UsageError(f"config file {path} is not text (byte {e.start} is not UTF-8): must be a YAML file") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark else ""
        raise UsageError(f"config file {path} is not valid YAML{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UsageError(f"config file {path} must hold a mapping of fields, got {type(data).__name__}")
    return data


def suggest(name, known, prefix=""):
    """The tail of an "unknown name" message: the closest known name, else all of them.

    Parameters
    ----------
    name : str
    known : iterable of str
    prefix : str
        Put before the suggestion: the parent of the field (``"camera."``).

    Returns
    -------
    str
        ``" (did you mean 'camera.width'?)"``, or ``"; allowed: a, b"`` (``"; allowed: none"``).
    """
    known = [str(k) for k in known]
    hint = difflib.get_close_matches(str(name), known, n=1)
    if hint:
        return f" (did you mean '{prefix}{hint[0]}'?)"
    return f"; allowed: {', '.join(known) or 'none'}"


def _in(where):
    return f" in {where}" if where else ""


def unknown(name, known, *, what="config field", prefix="", where=None, error=UsageError):
    """The error to raise for a name that is not among ``known``.

    Parameters
    ----------
    name : str
        As given, without ``prefix``.
    known : iterable of str
    what : str
        What the name names: ``"config field"``, ``"estimator"``, ``"sensor preset"``.
    prefix : str
        Parent of the field, shown before the name and the suggestion.
    where : str or Path or None
        The file it was read from.
    error : type
        :class:`~binsim.errors.UsageError` or a subclass.

    Returns
    -------
    UsageError
        ``unknown <what> '<prefix><name>'[ in <where>]`` and :func:`suggest`'s tail.
    """
    return error(f"unknown {what} '{prefix}{name}'{_in(where)}{suggest(name, known, prefix)}")


def invalid(field, value, allowed, *, what="config field", where=None):
    """The error to raise for a bad value: ``<what> '<field>' = <value>[ in <where>]: must be <allowed>``."""
    return UsageError(f"{what} '{field}' = {value!r}{_in(where)}: must be {allowed}")


def check_keys(mapping, known, *, what="config field", prefix="", where=None):
    """Raise :func:`unknown` for the first key of ``mapping`` that is not in ``known``."""
    for key in mapping:
        if key not in known:
            raise unknown(key, known, what=what, prefix=prefix, where=where)


def _bound(x):
    return str(int(x)) if float(x).is_integer() else str(x)


@dataclass(frozen=True)
class Number:
    """The numbers a field allows, as plain data: bounds, integers only, and how messages name them.

    Attributes
    ----------
    min, max : float or None
        Bounds; None for none.
    min_open, max_open : bool
        Exclude the bound itself.
    integer : bool
        Only integers; :meth:`check` then returns an int, else a float.
    noun : str or None
        What a value is, for messages (``"a length"``); default "a number" or "an integer".
    unit : str
        Shown in brackets after the bounds (``"m"``).
    null : str or None
        None is allowed too, and means this (``"all CPUs"``).

    Booleans and non-finite numbers are never allowed.
    """

    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    integer: bool = False
    noun: str | None = None
    unit: str = ""
    null: str | None = None

    def allowed(self):
        """What is allowed, as messages say it: ``"an integer in 1..8192"``, ``"a fraction in [0, 1)"``."""
        text = self.noun or ("an integer" if self.integer else "a number")
        lo, hi = (None if b is None else _bound(b) for b in (self.min, self.max))
        if lo is not None and hi is not None:
            if self.integer and not (self.min_open or self.max_open):
                text += f" in {lo}..{hi}"
            else:
                text += f" in {'(' if self.min_open else '['}{lo}, {hi}{')' if self.max_open else ']'}"
        elif lo is not None:
            text += f" {'>' if self.min_open else '>='} {lo}"
        elif hi is not None:
            text += f" {'<' if self.max_open else '<='} {hi}"
        if self.unit:
            text += f" ({self.unit})"
        return text if self.null is None else f"null ({self.null}) or {text}"

    def accepts(self, value):
        """Whether ``value`` is allowed."""
        if value is None:
            return self.null is not None
        if isinstance(value, bool) or not isinstance(value, int if self.integer else (int, float)):
            return False
        if not math.isfinite(value):
            return False
        if self.min is not None and (value <= self.min if self.min_open else value < self.min):
            return False
        return self.max is None or (value < self.max if self.max_open else value <= self.max)

    def check(self, value, field, *, what="config field", where=None):
        """``value`` as an int (``integer``) or float, or None; else :func:`invalid`'s error.

        Parameters
        ----------
        value : object
        field : str
            Its name in the message (``"camera.width"``).
        what, where : str
            See :func:`invalid`.
        """
        if not self.accepts(value):
            raise invalid(field, value, self.allowed(), what=what, where=where)
        if value is None:
            return None
        return int(value) if self.integer else float(value)
