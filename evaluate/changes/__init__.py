"""Registry of change-inference methods: specs as plain data, entry points imported only when made.

>>> method = make("iaod-model4").fit(reader.objects)
>>> result = method.infer(before, after)      # lists of ChangeInput -> ChangeResult

The protocol (:class:`ChangeInput`, :class:`Segment`, :class:`ChangeResult`,
:class:`ChangeEstimator`) is in :mod:`.base`; the methods are the IAOD report's model_1 and
model_4 (:mod:`.iaod`) and a colour-free geometric baseline (:mod:`.geometric`).
``docs/changes.md`` describes them step by step.
"""

from dataclasses import dataclass

from binsim.errors import UsageError
from binsim.schema import check_keys, unknown

from ..registry import Spec, load
from .base import ChangeEstimator, ChangeInput, ChangeResult, Segment

__all__ = ["ChangeEstimator", "ChangeInput", "ChangeResult", "ChangeSpec", "Segment", "UnknownMethodError",
           "available", "make", "spec"]


class UnknownMethodError(UsageError):
    """A change-method name that is not registered."""


@dataclass(frozen=True)
class ChangeSpec(Spec):
    """
    How to make a change method: a :class:`evaluate.registry.Spec` with

    Attributes
    ----------
    captures : int
      Captures per state the method uses (the harness passes at least this many when it has them).
    """

    captures: int = 1


# model_4 = model_1 with tight contours, two aligned captures, xyz only (the report's section 3.5).
_MODEL4 = dict(erosion=False, min_contour_points=30, features="xyz", captures=2, capture_alignment=True)

_REGISTRY = {s.name: s for s in (
    ChangeSpec("iaod-model1", "evaluate.changes.iaod:IAOD"),
    ChangeSpec("iaod-model4", "evaluate.changes.iaod:IAOD", _MODEL4, captures=2),
    ChangeSpec("geometric", "evaluate.changes.geometric:Geometric"),
)}


def available():
    """Names :func:`make` accepts, sorted."""
    return sorted(_REGISTRY)


def spec(name):
    """
    The spec of a method name.

    Raises
    ------
    UnknownMethodError
      One line, with a "did you mean" suggestion.
    """
    if name in _REGISTRY:
        return _REGISTRY[name]
    raise unknown(name, available(), what="change method", error=UnknownMethodError)


def make(name, **params):
    """
    A new, unfitted change method.

    Parameters
    ----------
    name : str
      ``"iaod-model1"``, ``"iaod-model4"`` or ``"geometric"``.
    **params
      Override the spec's defaults.

    Returns
    -------
    ChangeEstimator

    Raises
    ------
    UnknownMethodError
      For an unknown name.
    UsageError
      For a parameter the method does not take (one line, naming the allowed ones).
    """
    s = spec(name)
    cls = load(s.entry_point)
    params = {**s.kwargs, **params}
    check_keys(params, cls.param_names(), what="parameter", where=f"change method '{name}'")
    return cls(**params)
