"""Grid search of an estimator's parameters on a few scenes (the thesis' §3.2.5 tuning), in declared stages."""

import csv
import hashlib
import io
import itertools
import json
import os
from pathlib import Path

import numpy as np
import yaml

from binsim import dataset as ds_mod
from binsim import parallel
from binsim.schema import load_yaml
from binsim.errors import UsageError
from binsim.paths import CONFIG_DIR

from . import estimators as est_mod
from . import results, runner
from .bench import dataset_sha256, parse_scenes, score_variants
from .operating_point import OperatingPoint

GRID_DIR = CONFIG_DIR / "tune"
TUNE_SCENES = 15  # the thesis tuned on 15 of each data set's 50 scenes (chapter 4)
# Objective name -> key of evaluate.score.summarize.
OBJECTIVES = {"top1": "top1", "total": "total", "greedy": "total_greedy", "ar_mssd": "ar_mssd"}
FIGURES = ("top1", "total", "total_greedy", "total_all", "total_greedy_all", "ar_mssd")
# Ties on the objective go to these, in order: pose accuracy, then ranking. Not to time: it varies
# from run to run, and a choice that follows it makes the tuned parameters irreproducible.
TIE_ORDER = ("total", "ar_mssd", "total_greedy", "top1")


def load_grid(path, estimator):
    """A grid file, validated: ``{"objective": str, "stages": [{"name", "variants", "defaults", "parts"}]}``.

    Parameters
    ----------
    path : path
        YAML with ``objective`` (optional, one of :data:`OBJECTIVES`) and ``stages``: a list of
        ``{name, variants (optional, default [estimator]), defaults: {param: [values]},
        parts: {part: {param: [values]}}}``.
    estimator : str
        The base estimator tuned; a stage's variants are it or, for an estimator that refines
        itself (``icp_param``), its ``+icp`` variant.

    Raises
    ------
    UsageError
        One line naming the field, the value and what is allowed.
    """
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise UsageError(f"{path}: a grid file is a mapping with 'stages' (and 'objective')")
    unknown = sorted(set(data) - {"objective", "stages"})
    if unknown:
        raise UsageError(f"{path}: unknown field {unknown[0]!r}; allowed: objective, stages")
    objective = data.get("objective", "total")
    _check_objective(objective, f"{path}: objective")
    stages = data.get("stages")
    if not isinstance(stages, list) or not stages:
        raise UsageError(f"{path}: 'stages' must be a non-empty list of stages")
    allowed = [estimator] + ([estimator + est_mod.ICP_SUFFIX] if est_mod.spec(estimator).icp_param else [])
    out = []
    for n, stage in enumerate(stages):
        where = f"{path}: stages[{n}]"
        if not isinstance(stage, dict):
            raise UsageError(f"{where} must be a mapping with name, variants, defaults, parts")
        extra = sorted(set(stage) - {"name", "variants", "defaults", "parts"})
        if extra:
            raise UsageError(f"{where}: unknown field {extra[0]!r}; allowed: name, variants, defaults, parts")
        variants = stage.get("variants", [estimator])
        bad = [v for v in (variants if isinstance(variants, list) else [variants]) if v not in allowed]
        if not isinstance(variants, list) or not variants or bad:
            raise UsageError(f"{where}.variants = {variants!r}: must be a non-empty list of {', '.join(allowed)}")
        defaults, parts = stage.get("defaults") or {}, stage.get("parts") or {}
        if not isinstance(defaults, dict) or not isinstance(parts, dict):
            raise UsageError(f"{where}: 'defaults' and 'parts' must be mappings")
        for label, grid in [("defaults", defaults)] + [(f"parts.{p}", g) for p, g in parts.items()]:
            if not isinstance(grid, dict):
                raise UsageError(f"{where}.{label} must be a mapping of parameter: [values]")
            for key, values in grid.items():
                if not isinstance(values, list) or not values:
                    raise UsageError(f"{where}.{label}.{key} = {values!r}: must be a non-empty list of values")
        out.append({"name": str(stage.get("name", f"stage {n + 1}")), "variants": variants,
                    "defaults": defaults, "parts": parts})
    return {"objective": objective, "stages": out}


def _check_objective(objective, where):
    if objective not in OBJECTIVES:
        raise UsageError(f"{where} = {objective!r}: must be one of {', '.join(OBJECTIVES)}")


def stage_grid(stage, part):
    """The stage's ``{param: [values]}`` for a part: its defaults updated with the part's entry."""
    return {**stage["defaults"], **(stage["parts"].get(part) or {})}


def start_params(variant, part, tuned):
    """A variant's parameters before a stage: configured, then the tuned base estimator's values, then its own.

    Parameters
    ----------
    variant, part : str
    tuned : dict
        ``{variant: {param: best value}}`` of the stages so far.
    """
    base = est_mod.parse_name(variant)[0]
    return {**est_mod.estimator_params(variant, part), **tuned.get(base, {}), **tuned.get(variant, {})}


def grid_points(start, grid):
    """Parameter sets of a stage: its start point first, then every combination of ``grid`` over it.

    Parameters
    ----------
    start : dict
        Parameters before the stage (:func:`start_params`).
    grid : dict
        ``{param: [values]}``, combined in file order (the last parameter varies fastest). A
        parameter with one value is fixed by the stage, so the start point takes it too: else the
        start would differ from every other point in it (PPF's stage 1, without postprocessing,
        was won by a start point with postprocessing).

    Returns
    -------
    list of dict
        Without repeats; the start point (``start`` with the fixed values) keeps the hand-picked
        values among the candidates.
    """
    out = [{**start, **{k: v[0] for k, v in grid.items() if len(v) == 1}}]
    for combo in itertools.product(*grid.values()):
        p = {**start, **dict(zip(grid, combo))}
        if p not in out:
            out.append(p)
    return out


def point_id(variant, params):
    """A grid point's stable name: 12 hex digits of the SHA-1 of the variant and its parameters."""
    text = json.dumps([variant, params], sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def best_point(rows, objective):
    """The best of a stage's rows for one variant: highest objective, then the other figures of :data:`TIE_ORDER`, then first.

    Ties go to figures, never to the measured time, so the choice (and every later stage, which
    starts from it) is the same on every run and executor; the first row is the stage's start,
    so among points that tie on everything the configured value stays.

    Parameters
    ----------
    rows : list of dict
        With the :data:`TIE_ORDER` keys; NaN figures rank last.
    objective : str

    Returns
    -------
    dict
        One of ``rows``.
    """
    keys = [OBJECTIVES[objective], *(k for k in TIE_ORDER if k != OBJECTIVES[objective])]

    def rank(item):
        n, r = item
        return (*(-r[k] if np.isfinite(r[k]) else np.inf for k in keys), n)

    return min(enumerate(rows), key=rank)[1]


def _stored_meta(path):
    """``tune.json`` as written; its operating point normalised (tunings before ``max_sym_disc_step`` used 0.01)."""
    meta = json.loads(Path(path).read_text())
    if "operating_point" in meta:
        meta["operating_point"] = OperatingPoint.from_dict(meta["operating_point"]).as_dict()
    return meta


def run_tune(estimator, data_path, out_dir, part=None, scenes=None, grid_path=None, objective=None, workers=1,
             timeout=None, resume=False, overwrite=False, op=OperatingPoint(), progress=None, executor="local",
             address=None):
    """Tune an estimator's parameters for one part by grid search, stage after stage.

    Every grid point x scene is a task of :func:`evaluate.runner.run_tasks` (worker processes or
    Ray actors, a crash or timeout costs that task, each finished task appended to
    ``<out>/progress.jsonl`` at once, so a killed run resumes without losing or repeating a task).
    A stage's start point (the earlier stages' result with the stage's fixed values,
    :func:`grid_points`) is always among its candidates, so the best is at least as good as it.

    Parameters
    ----------
    estimator : str
        Base estimator name.
    data_path : path
        binsim dataset or BOP directory.
    out_dir : path
        Writes ``tune.json``, ``progress.jsonl``, ``grid.csv``, ``best.yaml``, ``tune.png``.
    part : str or None
        Part to tune; None: the dataset's only part.
    scenes : str or None
        Scene selection (:func:`evaluate.bench.parse_scenes`); default the first 15.
    grid_path : path or None
        Grid file (:func:`load_grid`); default ``configs/tune/<estimator>.yaml``.
    objective : str or None
        One of :data:`OBJECTIVES`; default the grid file's.
    workers, timeout, executor, address
        As :func:`evaluate.bench.run_benchmark`.
    resume, overwrite : bool
        Continue the tuning in ``out_dir`` / discard it.
    op : OperatingPoint
        Where scoring counts a pose correct.
    progress : callable or None
        ``progress(stage name, None, n_todo)`` when a stage starts, ``progress(stage name, result)`` per task.

    Returns
    -------
    dict
        ``estimator``, ``objective``, ``part``, ``scenes``, ``stages`` (per stage: ``name``,
        ``rows``, ``best`` per variant) and ``params`` (the final parameters per variant).
    """
    base, icp = est_mod.parse_name(estimator)
    est_mod.spec(base)
    if icp:
        raise UsageError(f"bench tune {estimator!r}: tune the base estimator {base!r}; a grid file's stages "
                         "name the variants")
    try:
        import matplotlib  # noqa: F401 - an optional dependency, for tune.png
    except ImportError:
        raise UsageError("bench tune needs matplotlib: pip install 'binsim[plots]'") from None
    grid_path = Path(grid_path) if grid_path is not None else GRID_DIR / f"{base}.yaml"
    if not grid_path.exists():
        have = ", ".join(sorted(p.stem for p in GRID_DIR.glob("*.yaml")))
        raise UsageError(f"--grid {grid_path}: no such grid file (default grids exist for {have})")
    grid = load_grid(grid_path, base)
    objective = objective or grid["objective"]
    _check_objective(objective, "--objective")
    with ds_mod.open(data_path) as data:
        names, n = sorted(data.objects), len(data)
    if part is None:
        if len(names) != 1:
            raise UsageError(f"--part: the dataset holds parts {', '.join(names)}; choose one")
        part = names[0]
    elif part not in names:
        raise UsageError(f"--part {part!r}: not in the dataset; its parts: {', '.join(names)}")
    indices = parse_scenes(scenes if scenes is not None else f"0:{min(TUNE_SCENES, n)}", n)
    # Every stage's parameters fail here, before the output folder is made (later stages start
    # from earlier stages' best values, which are grid values checked here too).
    for stage in grid["stages"]:
        for v in stage["variants"]:
            for params in grid_points(start_params(v, part, {}), stage_grid(stage, part)):
                est_mod.make(v, **params)

    out_dir = Path(out_dir)
    meta_path, progress_path = out_dir / "tune.json", out_dir / "progress.jsonl"
    sha = dataset_sha256(data_path)
    meta = {"estimator": base, "part": part, "scenes": indices, "grid": grid, "objective": objective,
            "dataset_sha256": sha,
            "operating_point": op.as_dict()}
    if progress_path.exists() and not (resume or overwrite):
        raise UsageError(f"{out_dir} holds an earlier tuning; pass --resume to finish it or --overwrite")
    if progress_path.exists() and resume and _stored_meta(meta_path) != json.loads(json.dumps(meta)):
        raise UsageError(f"--resume: {out_dir} was tuned with another grid, part, scenes, objective or dataset; "
                         "use --overwrite to start again")
    out_dir.mkdir(parents=True, exist_ok=True)
    if overwrite and progress_path.exists():
        progress_path.unlink()
    results.write_json(meta_path, meta)

    tuned = {}  # variant -> {param: best value} of the stages so far
    stages = []
    with parallel.session(executor, workers, address):
        for stage in grid["stages"]:
            g = stage_grid(stage, part)
            jobs, rows = {}, []
            for v in stage["variants"]:
                for n, params in enumerate(grid_points(start_params(v, part, tuned), g)):
                    pid = point_id(v, params)
                    jobs[pid] = {"data": str(data_path), "estimator": v, "params": {part: params}, "with_icp": False}
                    rows.append({"stage": stage["name"], "variant": v, "point": pid, "params": params,
                                 "start": n == 0})
            tasks = [(pid, i) for pid in jobs for i in indices]
            if progress:
                have = runner.read_progress(progress_path)
                progress(stage["name"], None, sum(t not in have for t in tasks))
            found, _ = runner.run_tasks(jobs, tasks, progress_path, workers, timeout,
                                        on_result=(lambda r, s=stage["name"]: progress(s, r)) if progress else None,
                                        executor=executor)
            per_point = {pid: {i: [(o, np.array(T), s) for o, T, s in found[pid, i]["hyps"]] for i in indices}
                         for pid in jobs}
            scored = score_variants(data_path, per_point, op, workers, executor)
            for row in rows:
                fig = scored["variants"][row["point"]]["objects"].get(part, {})
                statuses = [found[row["point"], i]["status"] for i in indices]
                row.update({k: float(fig.get(k, np.nan)) for k in FIGURES})
                row["seconds_per_scene"] = float(np.mean([found[row["point"], i]["time"] for i in indices]))
                row["scenes"] = {s: statuses.count(s) for s in ("ok", "error", "timeout")}
            best = {}
            for v in stage["variants"]:
                best[v] = best_point([r for r in rows if r["variant"] == v], objective)
                best[v]["best"] = True
                tuned[v] = {**tuned.get(v, {}), **{k: best[v]["params"][k] for k in g}}
            stages.append({"name": stage["name"], "rows": rows, "best": best})

    final = {v: start_params(v, part, tuned) for v in tuned}
    summary = {"estimator": base, "objective": objective, "part": part, "scenes": indices, "stages": stages,
               "params": final}
    results.atomic_write_text(out_dir / "grid.csv", grid_csv(stages, objective))
    results.atomic_write_text(out_dir / "best.yaml", best_yaml(base, part, final, grid_path, objective, indices))
    tune_figure(stages, objective).savefig(out_dir / "tune.png", dpi=150)
    return summary


def grid_csv(stages, objective):
    """``grid.csv``: one row per stage, variant and grid point, with its figures, time and parameters."""
    names = list(dict.fromkeys(k for s in stages for r in s["rows"] for k in r["params"]))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["stage", "variant", "point", "start", "best", f"objective_{objective}", *FIGURES,
                "seconds_per_scene", "ok", "error", "timeout", *names])
    for s in stages:
        for r in s["rows"]:
            w.writerow([s["name"], r["variant"], r["point"], int(r["start"]), int(r.get("best", False)),
                        f"{r[OBJECTIVES[objective]]:.6f}", *(f"{r[k]:.6f}" for k in FIGURES),
                        f"{r['seconds_per_scene']:.4f}", r["scenes"]["ok"], r["scenes"]["error"],
                        r["scenes"]["timeout"], *(json.dumps(r["params"].get(k)) for k in names)])
    return buf.getvalue()


def best_yaml(base, part, final, grid_path, objective, indices):
    """``best.yaml`` in the format of ``configs/estimators/<base>.yaml``: defaults, the part's tuned values, icp.

    ``defaults`` are the configured defaults; ``parts.<part>`` what differs from them in the
    tuned base estimator; for an estimator that refines itself, ``icp.parts.<part>`` what its
    tuned ``+icp`` variant sets differently from the tuned base (its ``icp_param`` aside). The
    header names the grid file relative to the current directory (a relative path as given), so
    it records neither a checkout's nor a temporary absolute path.
    """
    defaults = est_mod.estimator_params(base)
    mine = final.get(base, est_mod.estimator_params(base, part))
    doc = {"defaults": defaults, "parts": {part: {k: v for k, v in mine.items() if defaults.get(k) != v}}}
    flag = est_mod.spec(base).icp_param
    icp = base + est_mod.ICP_SUFFIX
    if flag and icp in final:
        doc["icp"] = {"defaults": {flag: True}, "parts": {part: {k: v for k, v in final[icp].items()
                                                                  if k != flag and mine.get(k) != v}}}
    head = (f"# bench tune {base}: the best parameters for {part} by {objective} recall on scenes "
            f"{indices[0]}..{indices[-1]} ({len(indices)} scenes), grid {os.path.relpath(grid_path)}.\n"
            f"# Use: bench run {base} --params best.yaml\n")
    return head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def tune_figure(stages, objective):
    """Recall against seconds per scene of every grid point, one panel per stage; the best marked by a star.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .plots import estimator_colors, panel_grid

    key = OBJECTIVES[objective]
    fig, axes = panel_grid(len(stages), 5.0, 3.6)
    variants = list(dict.fromkeys(r["variant"] for s in stages for r in s["rows"]))
    colors = estimator_colors(variants)
    for ax, s in zip(axes, stages):
        for v in dict.fromkeys(r["variant"] for r in s["rows"]):
            mine = [r for r in s["rows"] if r["variant"] == v]
            ax.scatter([r["seconds_per_scene"] for r in mine], [r[key] for r in mine], s=14, alpha=0.7,
                       color=colors[v], label=v)
            start = next(r for r in mine if r["start"])
            ax.scatter([start["seconds_per_scene"]], [start[key]], s=60, facecolors="none", edgecolors="k",
                       label=f"{v} start" if len(s["best"]) > 1 else "start")
            b = s["best"][v]
            ax.scatter([b["seconds_per_scene"]], [b[key]], s=160, marker="*", color=colors[v], edgecolors="k",
                       label=f"{v} best" if len(s["best"]) > 1 else "best")
        ax.set_title(f"{s['name']} ({len(s['rows'])} points)")
        ax.set_xlabel("seconds per scene")
        ax.set_ylabel(f"{objective} recall" if objective != "ar_mssd" else "AR_MSSD")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize=7)
    return fig


def tune_table(summary):
    """The tuning's result as Markdown: per stage and variant the start and the best point."""
    key = OBJECTIVES[summary["objective"]]
    lines = ["| stage | variant | points | start | best | s/scene (best) | best values |", "|---" * 7 + "|"]
    for s in summary["stages"]:
        for v, b in s["best"].items():
            mine = [r for r in s["rows"] if r["variant"] == v]
            start = next(r for r in mine if r["start"])
            changed = {k: b["params"][k] for k in b["params"] if b["params"][k] != start["params"].get(k)}
            lines.append(f"| {s['name']} | {v} | {len(mine)} | {start[key]:.3f} | {b[key]:.3f} | "
                         f"{b['seconds_per_scene']:.2f} | {json.dumps(changed) if changed else '(the start)'} |")
    return "\n".join(lines) + "\n"
