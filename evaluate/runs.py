"""Bench run folders read back: the summary, the BOP CSVs with their sidecars, and the dataset they were scored on."""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from binsim.errors import UsageError

from . import estimators as est_mod
from . import results
from .bench import DatasetRef

OVERLAY_SCENES = 3


@dataclass
class Run:
    """A bench run folder, read.

    Attributes
    ----------
    path : Path
    label : str
        Name in figures and the report (the folder name, made unique among the runs).
    summary : dict
        ``summary.json``.
    sidecars : dict
        ``{variant: sidecar dict}`` of the BOP CSVs.
    csvs : dict
        ``{variant: Path}`` of the BOP CSVs.
    """

    path: Path
    label: str
    summary: dict
    sidecars: dict
    csvs: dict
    _hyps: dict = field(default_factory=dict, init=False, repr=False)

    def hypotheses(self, variant, scene):
        """``[(object, T_camera_object (4, 4) m, score)]`` of one variant in one scene, from its CSV."""
        if variant not in self._hyps:
            meta = self.sidecars[variant]
            # Runs before image ids were recorded are binsim datasets: scene index = scene_id.
            index = {tuple(ids): int(i) for i, ids in meta["image_ids"].items()} if "image_ids" in meta else None
            self._hyps[variant] = results.read_hypotheses(self.csvs[variant], meta["obj_ids"], index)
        return self._hyps[variant].get(scene, [])


def load_run(run_dir, label=None):
    """Read a run folder made by ``bench run``.

    Parameters
    ----------
    run_dir : path
    label : str, optional
        Default: the folder name.

    Returns
    -------
    Run

    Raises
    ------
    UsageError
        Not a run folder, a variant without its CSV and sidecar, or a summary from
        before the error arrays (with the command that re-scores it).
    """
    path = Path(run_dir)
    summary_path = path / "summary.json"
    if not summary_path.is_file():
        raise UsageError(f"{path} is not a bench run folder (no summary.json)")
    summary = _read_json(summary_path)
    missing = [k for k in ("operating_point", "variants", "dataset", "scenes") if k not in summary]
    if missing:
        raise UsageError(f"{summary_path}: not a bench summary (no {missing[0]!r})")
    sidecars, csvs = {}, {}
    for p in sorted(path.glob("*.json")):
        if p.name == "summary.json" or p.name.endswith(".job.json") or not p.with_suffix(".csv").exists():
            continue
        meta = _read_json(p)
        if isinstance(meta, dict) and "estimator" in meta:
            sidecars[meta["estimator"]], csvs[meta["estimator"]] = meta, p.with_suffix(".csv")
    variants = summary["variants"]
    for v, result in variants.items():
        if v not in sidecars:
            raise UsageError(f"{path}: no BOP CSV with a JSON sidecar for variant {v!r}")
        if any("errors" not in o for o in result["objects"].values()):
            bases = " ".join(dict.fromkeys(est_mod.parse_name(name)[0] for name in variants))
            icp = "" if any(est_mod.parse_name(name)[1] for name in variants) else " --no-icp"
            raise UsageError(f"{summary_path} predates the error arrays; re-score it (no re-estimation): "
                             f"bench run {bases} --data {summary['dataset']} --out {path} --resume{icp}")
    return Run(path, label or path.resolve().name, summary, sidecars, csvs)


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise UsageError(f"{path}: not valid JSON ({e.msg}, line {e.lineno})") from None


def dataset_path(run):
    """The run's dataset: as recorded, else relative to a folder above the run; checked by SHA-256, else by
    the ground-truth digest of the scenes the run scored (a regenerated file of the same piles is accepted)."""
    recorded = Path(run.summary["dataset"])
    candidates = [recorded] + ([] if recorded.is_absolute() else
                               [p / recorded for p in run.path.resolve().parents])
    path = next((p for p in candidates if p.exists()), None)
    if path is None:
        raise UsageError(f"{run.path}: its dataset {recorded} is not found (run bench report where bench run ran)")
    sha, recorded = run.summary.get("dataset_sha256"), run.summary.get("ground_truth")
    if not sha:
        return path
    ref = DatasetRef.open(path)  # hashes the file once, and knows its ground truth
    if ref.sha256 == sha:
        return path
    if recorded is None:
        raise UsageError(f"{path} is not the dataset {run.path} was scored on (its SHA-256 differs, and the run "
                         "predates ground-truth digests)")
    found = ref.digest(run.summary["scenes"])
    if found != recorded:
        raise UsageError(f"{path} is not the dataset {run.path} was scored on: ground truth {found[:12]} at its "
                         f"scenes, the run's {recorded[:12]} (other piles)")
    return path  # the same ground truth in another file: a regenerated dataset


def check_scenes(run, scenes):
    """Raise a one-line error for a scene the run did not score."""
    have = run.summary["scenes"]
    for i in scenes:
        if i not in have:
            span = f"{len(have)} scenes, {have[0]}..{have[-1]}" if have else "no scenes"
            raise UsageError(f"scene {i} is not in the run {run.path} ({span})")


def default_scenes(run):
    """``OVERLAY_SCENES`` evenly spaced scenes of the run."""
    have = run.summary["scenes"]
    return sorted({have[round(x)] for x in np.linspace(0, len(have) - 1, min(OVERLAY_SCENES, len(have)))})
