"""What the estimator and change-method registries share: a spec as plain data and its lazy entry point."""

import importlib
from dataclasses import dataclass, field
from functools import reduce


@dataclass(frozen=True)
class Spec:
    """
    How to make a registered class.

    Attributes
    ----------
    name : str
    entry_point : str
      ``"module:Class"``, imported only by :func:`load` (when the class is made).
    kwargs : dict
      Parameters passed to the class, below the caller's overrides.
    """

    name: str
    entry_point: str
    kwargs: dict = field(default_factory=dict)


def load(entry_point):
    """The object an ``"module:attr.attr"`` entry point names, importing its module now."""
    module, _, attr = entry_point.partition(":")
    return reduce(getattr, attr.split("."), importlib.import_module(module))
