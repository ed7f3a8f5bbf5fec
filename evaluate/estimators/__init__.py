"""Registry of pose estimators, Gymnasium style: specs as plain data, entry points imported only when made.

>>> est = make("ppf", **estimator_params("ppf", "conrod")).fit(model)
>>> hypotheses = est.estimate(scene)          # list of Hypothesis, best first

A ``+icp`` suffix (``"ppf+icp"``) wraps the base estimator with ICP refinement
of every pose, unless its spec names an ``icp_param``: then the estimator
refines inside its own pipeline (PPF's Algorithm 4 refines before it re-scores
and filters) and ``+icp`` switches that parameter on, with the ``icp`` section
of its parameter file. Third-party estimators register under the entry-point group
``binsim.estimators`` (name = estimator name, value = ``"module:Class"``),
which is read only when a name is not among the registered ones.
"""

from dataclasses import dataclass
from pathlib import Path

from binsim.errors import UsageError
from binsim.schema import check_keys, invalid, unknown

from ..registry import Spec, load
from .base import Hypothesis
from .check import EstimatorCheckError, check_estimator
from .params import file_params

__all__ = ["EstimatorCheckError", "EstimatorSpec", "Hypothesis", "UnknownEstimatorError", "available",
           "check_estimator", "estimator_params", "make", "parse_name", "register", "spec"]

ENTRY_POINT_GROUP = "binsim.estimators"
ICP_SUFFIX = "+icp"
ICP_ENTRY_POINT = "evaluate.estimators.icp:ICPRefined"


class UnknownEstimatorError(UsageError):
    """An estimator name that is neither registered nor an installed entry point."""


@dataclass(frozen=True)
class EstimatorSpec(Spec):
    """
    How to make an estimator: a :class:`evaluate.registry.Spec` with

    Attributes
    ----------
    multi_pose : bool
      True if one ``estimate`` call returns several hypotheses; False for
      single-pose estimators that the runner drives by pick-and-remove.
    icp_param : str or None
      A boolean parameter that makes the estimator refine by ICP itself; the
      ``+icp`` variant sets it instead of wrapping the estimator.
    """

    multi_pose: bool = True
    icp_param: str | None = None


_REGISTRY = {s.name: s for s in (
    EstimatorSpec("ppf", "evaluate.estimators.ppf:PPF", multi_pose=True, icp_param="icp"),
    EstimatorSpec("ppf-opencv", "evaluate.estimators.ppf_opencv:PPFOpenCV", multi_pose=True),
    EstimatorSpec("fgr", "evaluate.estimators.fgr:FGR", multi_pose=False),
    EstimatorSpec("ransac", "evaluate.estimators.ransac:RANSAC", multi_pose=False),
)}


def parse_name(name):
    """Split ``"ppf+icp"`` into ``("ppf", True)``; ``"ppf"`` gives ``("ppf", False)``."""
    if name.endswith(ICP_SUFFIX):
        return name[:-len(ICP_SUFFIX)], True
    return name, False


def register(name, entry_point, kwargs=None, multi_pose=True):
    """
    Add an estimator to the registry.

    Parameters
    ----------
    name : str
      Must not end in ``+icp`` (every estimator gets that variant).
    entry_point : str
      ``"module:Class"``.
    kwargs : dict or None
      Default parameters.
    multi_pose : bool
      See :class:`EstimatorSpec`.

    Returns
    -------
    EstimatorSpec
    """
    new = EstimatorSpec(name, entry_point, dict(kwargs or {}), multi_pose)
    if parse_name(name)[1] or not name:
        raise invalid("name", name, f"a non-empty name not ending in '{ICP_SUFFIX}'", what="estimator field")
    if _REGISTRY.get(name, new) != new:
        raise UsageError(f"estimator {name!r} is already registered as {_REGISTRY[name].entry_point}")
    _REGISTRY[name] = new
    return new


def _entry_points():
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available(plugins=False):
    """
    Names :func:`make` accepts, sorted, each with its ``+icp`` variant.

    Parameters
    ----------
    plugins : bool
      Also list installed ``binsim.estimators`` entry points (reads package metadata).
    """
    names = set(_REGISTRY) | (set(_entry_points()) if plugins else set())
    return sorted(names | {n + ICP_SUFFIX for n in names})


def spec(name):
    """
    The spec of a base estimator name (``+icp`` is stripped: the variant shares it).

    Registered names first; otherwise the ``binsim.estimators`` entry points,
    whose class is imported to read its ``multi_pose`` attribute.

    Raises
    ------
    UnknownEstimatorError
      One line, with a "did you mean" suggestion.
    """
    base, _ = parse_name(name)
    if base in _REGISTRY:
        return _REGISTRY[base]
    plugins = _entry_points()
    if base in plugins:
        ep = plugins[base]
        return register(base, ep.value, multi_pose=bool(getattr(ep.load(), "multi_pose", True)))
    known = available() + sorted(set(plugins) | {n + ICP_SUFFIX for n in plugins})
    raise unknown(name, known, what="estimator", error=UnknownEstimatorError)


def estimator_params(name, part=None, params_file=None):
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
    params_file : path or None
      A file in the format of ``configs/estimators/<base>.yaml`` (such as ``bench tune``'s
      ``best.yaml``) read in place of the base's config file, merged the same way.

    Returns
    -------
    dict
      Keyword arguments for ``make(name, **params)``; {} for an estimator without a config file.

    Raises
    ------
    UsageError
      One line naming a section or parameter the file may not hold (see :func:`.params.file_params`).
    """
    base, icp = parse_name(name)
    # Only a +icp name asks the registry: an unregistered name may still have (or lack) a file.
    # The config directory joined with an absolute path is that path: a params file is read and
    # validated exactly as a config file.
    stem = base if params_file is None else str(Path(params_file).resolve().with_suffix(""))
    return file_params(stem, part, icp, own_icp=icp and spec(base).icp_param is not None)


def make(name, **params):
    """
    A new, unfitted estimator.

    Parameters
    ----------
    name : str
      E.g. ``"ppf"``, ``"fgr+icp"``, or a plugin's name.
    **params
      Override the spec's defaults. For ``+icp`` names the ICP parameters
      (``icp_*``) go to the refinement, the rest to the base estimator.

    Returns
    -------
    estimator
      With ``fit``, ``estimate``, ``get_params`` and ``multi_pose``. For an
      estimator with an ``icp_param`` the ``+icp`` variant is the estimator
      itself with that parameter True.

    Raises
    ------
    UnknownEstimatorError
      For an unknown name.
    UsageError
      For a parameter the estimator does not take (one line, naming the allowed ones).
    """
    s = spec(name)
    icp = parse_name(name)[1]
    params = {**s.kwargs, **params}
    cls = load(s.entry_point)
    if icp and s.icp_param:
        params[s.icp_param] = True
        icp = False
    wrapper = load(ICP_ENTRY_POINT) if icp else None
    own = [k for k in wrapper.param_names() if k != "estimator"] if icp else []
    if hasattr(cls, "param_names"):  # plugins need not derive from base.Estimator
        check_keys(params, cls.param_names() + own, what="parameter", where=f"estimator '{name}'")
    estimator = cls(**{k: v for k, v in params.items() if k not in own})
    return wrapper(estimator, **{k: v for k, v in params.items() if k in own}) if icp else estimator
