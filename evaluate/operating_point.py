"""The operating point of scoring: when a pose is correct, which instances count, how finely symmetries are sampled."""

from dataclasses import asdict, dataclass, fields, replace

from binsim.schema import Number

# Field -> allowed numbers (the bench config checks its fields of these names with them too).
RULES = {"tau_trans": Number(min=0, min_open=True, unit="mm"),
         "tau_rot": Number(min=0, min_open=True, unit="degrees"),
         "min_visib": Number(min=0, max=1),
         "max_sym_disc_step": Number(min=0, max=1, min_open=True)}


@dataclass(frozen=True)
class OperatingPoint:
    """One value passed through scoring instead of thresholds in every signature.

    Attributes
    ----------
    tau_trans : float
        A pose is correct when its translation error is below this [mm] (thesis: 40 mm) ...
    tau_rot : float
        ... and its rotation error below this [deg] (thesis: 30°).
    min_visib : float
        Instances with a visible fraction below this do not count (BOP: 0.1; 0 counts all,
        the thesis' denominator).
    max_sym_disc_step : float
        Continuous symmetries are sampled so that neighbouring rotations move surface points
        by at most this fraction of the diameter (bop_toolkit's ``max_sym_disc_step``, 0.01).
    """

    tau_trans: float = 40.0
    tau_rot: float = 30.0
    min_visib: float = 0.1
    max_sym_disc_step: float = 0.01

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, RULES[f.name].check(getattr(self, f.name), f.name,
                                                                  what="operating point field"))

    def as_dict(self):
        """The point as ``summary.json`` stores it (units in the keys)."""
        return {"tau_trans_mm": self.tau_trans, "tau_rot_deg": self.tau_rot, "min_visib": self.min_visib,
                "max_sym_disc_step": self.max_sym_disc_step}

    @classmethod
    def from_dict(cls, stored):
        """The inverse of :meth:`as_dict`; summaries written before ``max_sym_disc_step`` get its default."""
        return cls(stored["tau_trans_mm"], stored["tau_rot_deg"], stored["min_visib"],
                   stored.get("max_sym_disc_step", cls.max_sym_disc_step))

    @classmethod
    def from_config(cls, cfg):
        """The point of a bench config (``configs/bench/default.yaml``: its fields of the same names)."""
        return cls(**{k: cfg[k] for k in asdict(cls()) if k in cfg})

    def all_instances(self):
        """The same point counting every instance (``min_visib`` 0, the thesis' denominator)."""
        return replace(self, min_visib=0.0)
