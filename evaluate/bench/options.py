"""What a bench run is asked: the bench config, the run's options, its scenes, estimators and parameter files."""

import dataclasses
from pathlib import Path

from binsim.errors import UsageError
from binsim.paths import CONFIG_DIR
from binsim.schema import Number, check_keys, invalid, load_yaml

from .. import estimators as est_mod
from .. import operating_point
from ..operating_point import OperatingPoint

DEFAULT_BENCH = CONFIG_DIR / "bench" / "default.yaml"
# How single-pose estimators are asked (evaluate.protocols).
PROTOCOLS = ("deleted", "resettled")
# Bench config field -> allowed numbers; the operating point's fields are checked by its own rules.
BENCH_RULES = {
    "workers": Number(min=1, integer=True, null="all CPUs"),
    "timeout": Number(min=0, min_open=True, unit="s"),  # also checks --timeout
    **operating_point.RULES,
}


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a bench run runs, one value passed down instead of a dozen arguments.

    Attributes
    ----------
    workers : int
        Worker processes (or Ray actors) per estimator.
    timeout : float or None
        Seconds per scene.
    executor : {"local", "ray"}
    address : str or None
        Ray cluster address; None starts a local Ray instance with ``workers`` CPUs.
    with_icp : bool
        Also report every estimator refined by ICP.
    protocol : {"deleted", "resettled"}
        How single-pose estimators are asked (:mod:`evaluate.protocols`).
    op : OperatingPoint
        Where scoring counts a pose correct.
    resume, overwrite : bool
        Continue a run in the folder / discard it.
    """

    workers: int = 1
    timeout: float = None
    executor: str = "local"
    address: str = None
    with_icp: bool = True
    protocol: str = "deleted"
    op: OperatingPoint = OperatingPoint()
    resume: bool = False
    overwrite: bool = False

    def __post_init__(self):
        if self.protocol not in PROTOCOLS:
            raise UsageError(f"protocol {self.protocol!r}: must be one of {', '.join(PROTOCOLS)}")
        if self.resume and self.overwrite:
            raise UsageError("--resume and --overwrite exclude each other")


def load_bench_config(path=None):
    """The benchmark config (``configs/bench/default.yaml`` fields), validated."""
    cfg = load_yaml(DEFAULT_BENCH)
    if path is not None:
        user = load_yaml(path)
        check_keys(user, cfg, what="bench config field", where=path)
        cfg.update(user)
    for key, rule in BENCH_RULES.items():
        cfg[key] = rule.check(cfg[key], key, what="bench config field")
    if cfg["protocol"] not in PROTOCOLS:
        raise invalid("protocol", cfg["protocol"], f"one of {', '.join(PROTOCOLS)}", what="bench config field")
    return cfg


def parse_scenes(text, n):
    """Scene indices from ``"0:10"`` (half-open), ``"3,5,8"`` or ``"0-9"`` (inclusive); None = all."""
    if text is None:
        return list(range(n))
    out = []
    try:
        for part in text.split(","):
            if ":" in part:
                a, b = part.split(":")
                out += range(int(a or 0), int(b) if b else n)
            elif "-" in part.strip("-"):
                a, b = part.split("-")
                out += range(int(a), int(b) + 1)
            else:
                out.append(int(part))
    except ValueError:
        raise UsageError(f"--scenes {text!r}: expected START:STOP, A-B or a comma list of indices") from None
    bad = [i for i in out if not 0 <= i < n]
    if bad:
        raise UsageError(f"--scenes {text!r}: scene {bad[0]} is out of range 0..{n - 1}")
    return sorted(set(out))


def span(indices):
    """Scene indices in a few characters: ``0..49 (50 scenes)``, ``3 (1 scene)``, ``none``."""
    if not indices:
        return "none"
    return f"{indices[0]} (1 scene)" if len(indices) == 1 else f"{indices[0]}..{indices[-1]} ({len(indices)} scenes)"


def variant_names(names, with_icp):
    """Base estimators to run and the variants to report, in the order given."""
    bases, variants = [], []
    for name in names:
        base, icp = est_mod.parse_name(name)
        est_mod.spec(base)  # unknown names fail here, with "did you mean"
        if base not in bases:
            bases.append(base)
        for v in ([base, base + est_mod.ICP_SUFFIX] if with_icp else [name]):
            if v not in variants:
                variants.append(v)
    return bases, variants


def parse_params_files(items, bases):
    """``--params`` values, ``ESTIMATOR=FILE`` or (with one estimator) ``FILE``, as ``{base: Path}``, checked.

    Each file must be an existing ``.yaml`` parameter file, each estimator one being run, once.
    """
    files = {}
    for item in items or []:
        name, _, path = str(item).rpartition("=") if "=" in str(item) else ("", "", str(item))
        if not name and len(bases) != 1:
            raise UsageError(f"--params {item}: name the estimator (ESTIMATOR=FILE) when running {', '.join(bases)}")
        name = name or bases[0]
        if name not in bases or name in files:
            raise UsageError(f"--params {item}: {name!r} must be one of the estimators run ({', '.join(bases)}), "
                             "once")
        if Path(path).suffix != ".yaml" or not Path(path).is_file():
            raise UsageError(f"--params {item}: {path} must be an existing .yaml parameter file")
        files[name] = Path(path)
    return files
