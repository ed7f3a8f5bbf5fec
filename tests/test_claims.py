"""The figures the docs quote, against the committed result files (issue 25, item 7).

Reads Markdown, JSON, CSV and YAML only; no scoring, well under a second.

**Tables.** A Markdown table that quotes a committed file has a marker on the line
right above its header::

    <!-- figures: results/{part}/summary.json -->
    <!-- figures: results/ablation/{part}/{ablation}/summary.json estimator=ppf -->

The path's placeholders come from the row's key columns (``part``, ``estimator``,
``run``, ``method``; ``variant``, the ablation's label, gives ``ablation``) or from
``key=value`` after the path. A ``study`` column names the study a row is of: ``re-run
<commit>`` (the first 7 digits of the commit the run's ``study.json``, next to its
``summary.json``, names) or ``old`` (no ``study.json``). Every other column must be one of
the column maps below (``POSE_COLUMNS`` for a pose run's ``summary.json``, its 95 %
intervals and tuning/held-out splits included, ``CHANGE_COLUMNS`` for a change run's;
``results/<part>/tune-ppf/best.yaml`` has its own check against the thesis' tables 4.1 and
4.2), and every number of a cell must be the file's value at
the printed precision (within half a unit of its last digit; the change costs as
their ``summary.md`` prints them, 3 significant digits). An unknown column, a
missing file, variant or key, a cell with too few or too many numbers, a wrong
figure: each fails, naming the file, line and cell.

``<!-- figures: none: <why> -->`` marks a table that no committed file backs (the
quickstart's, measured on a dataset that is not committed) or whose figures are
checked line by line in ``QUOTES``. Every table of ``results/README.md`` must have a
marker; in ``README.md`` every table with a column of the maps must.

**Sentences.** ``QUOTES`` lists (Markdown file, quoted text, sources): the text must
occur in the file (whitespace collapsed, so line breaks do not matter), and its
numbers, in order, must equal the sources' values at the printed precision. A
source is a function of nothing (the helpers below read the committed files),
``lit(x)`` for a number of the text that is no figure ("stage 2", "15 scenes"),
``doc_cell`` where two pages quote one measurement that no results file holds, or
``H`` (or ``params_at``) for a figure of an earlier committed study that the text
compares with, read from git (``git show <commit>:<path>``; the text names the commit).
A quote with ``{}`` slots (a table row of derived figures) takes the numbers there.

When a quoted figure changes, in the prose or in a file, this fails: update the
other side, or the entry here when the sentence itself was rewritten.
"""

import csv
import functools
import importlib.util
import json
import math
import re
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
CHECKED = ["README.md", "results/README.md", "docs/estimators.md", "docs/changes.md"]
MARKER = re.compile(r"^<!--\s*figures:\s*(.*?)\s*-->\s*$")
NUMBER = re.compile(r"(?<![\w.\-])\d+(?:\.\d+)?(?:e-?\d+)?")
DASHES = {"-", "–", "—"}
PARTS = ["conrod", "brake_disc", "pipe", "crankshaft"]
RUNS = ["kinect", "ideal", "gaussian", "kinect-gap1", "kinect-gap6"]
REDONE = ["conrod", "crankshaft"]                       # re-run with today's code (results/<part>/study.json)
OLD_PARTS = [p for p in PARTS if p not in REDONE]        # the study of 2026-12-15
OLD = "b007590"                                          # the last commit with the old study's conrod


# ---------------------------------------------------------------------------------------------
# reading the committed files


@functools.lru_cache(maxsize=None)
def load(rel):
    path = ROOT / rel
    if rel.endswith(".json"):
        return json.loads(path.read_text())
    if rel.endswith(".csv"):
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    if rel.endswith(".yaml"):
        return yaml.safe_load(path.read_text())
    return path.read_text()


@functools.lru_cache(maxsize=None)
def at_commit(commit, rel):
    """A committed file as it was at ``commit`` (``git show``): an earlier study the text compares with."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{rel}"], capture_output=True, text=True,
                          check=True).stdout
    return json.loads(text) if rel.endswith(".json") else yaml.safe_load(text)


def study_label(summary_rel):
    """``re-run <commit>`` when the run's folder has a study.json (the code it names), else ``old``."""
    path = ROOT / Path(summary_rel).parent / "study.json"
    if not path.is_file():
        return "old"
    data = json.loads(path.read_text())
    return f"re-run {data['commit'][:7]}" + (" (dirty)" if data["dirty"] else "")


def pose_obj(rel, variant, part):
    return load(rel)["variants"][variant]["objects"][part]


def pose_variant(rel, variant):
    return load(rel)["variants"][variant]


def P(part, variant, key, run=None):
    """A figure of a pose run's summary.json: ``results/<run or part>/summary.json``."""
    rel = f"results/{run or part}/summary.json"

    def get():
        v = pose_variant(rel, variant)
        if key == "seconds_per_scene":
            return v[key]
        if key == "misses":
            return v["misses"][part]
        if key == "frames":
            return v["scenes"]["ok"]
        return v["objects"][part][key]
    return get


def S(part, variant, split, key, i=None):
    """An interval figure of ``results/<part>/summary.json``: ``intervals`` (split None) or ``splits.<split>``."""
    def get():
        v = pose_variant(f"results/{part}/summary.json", variant)
        x = (v["intervals"] if split is None else v["splits"][split])[key]
        return x if i is None else x[i]
    return get


def H(commit, part, variant, key):
    """A figure of ``results/<part>/summary.json`` as committed at ``commit``."""
    return lambda: at_commit(commit, f"results/{part}/summary.json")["variants"][variant]["objects"][part][key]


def first_misses(part, stem):
    """Scenes whose first pick-and-remove call returned no pose, from a run's CSV sidecar."""
    return lambda: sum(bool(s.get("first_miss")) for s in load(f"results/{part}/{stem}.json")["scenes"].values())


def A(part, ablation, key):
    """A figure of the PPF ablation, ``results/ablation/<part>/<ablation>/summary.json``."""
    return P(part, "ppf", key, run=f"ablation/{part}/{ablation}")


def C(run, method, key):
    """A figure of a change run, ``results/changes/<run>/summary.json``; ``pairs.pick`` etc. nest."""
    def get():
        v = load(f"results/changes/{run}/summary.json")["methods"][method]
        for k in key.split("."):
            v = v[int(k)] if isinstance(v, list) else v[k]
        return v
    return get


def grid_rows(part, est):
    return load(f"results/{part}/tune-{est}/grid.csv")


def G(part, est, stage, variant, which, key="total"):
    """The start or best row of a tuning stage in ``results/<part>/tune-<est>/grid.csv``."""
    def get():
        rows = [r for r in grid_rows(part, est) if r["stage"] == stage and r["variant"] == variant
                and r[which] == "1"]
        assert len(rows) == 1, (part, est, stage, variant, which)
        return float(rows[0][key])
    return get


def ties(part, est, stage, variant):
    """How many points of a stage reach its best objective."""
    def get():
        rows = [r for r in grid_rows(part, est) if r["stage"] == stage and r["variant"] == variant]
        best = max(float(r["objective_total"]) for r in rows)
        return sum(float(r["objective_total"]) == best for r in rows)
    return get


def stage_rows(part, est, stage, variant):
    return [r for r in grid_rows(part, est) if r["stage"] == stage and r["variant"] == variant]


def ties_where(part, est, stage, variant, key, value):
    """How many points tied at a stage's best objective have parameter ``key`` at ``value``."""
    def get():
        rows = stage_rows(part, est, stage, variant)
        best = max(float(r["objective_total"]) for r in rows)
        return sum(float(r["objective_total"]) == best and float(r[key]) == value for r in rows)
    return get


TIE_FIGURES = ("objective_total", "ar_mssd", "total_greedy", "top1")  # evaluate.tune.TIE_ORDER, objective first


def full_tie_rows(part, est, stage, variant):
    """The points of a stage equal to its best on every figure bench tune breaks ties by."""
    rows = stage_rows(part, est, stage, variant)
    best = max(tuple(float(r[k]) for k in TIE_FIGURES) for r in rows)
    return [r for r in rows if tuple(float(r[k]) for k in TIE_FIGURES) == best]


def full_ties(part, est, stage, variant):
    return lambda: len(full_tie_rows(part, est, stage, variant))


def full_tie_values(part, est, stage, variant, key):
    """The values of parameter ``key`` among those points, ascending."""
    return lambda: sorted({float(r[key]) for r in full_tie_rows(part, est, stage, variant)})


def nth(source, i):
    return lambda: source()[i]


def only(source):
    """The one value of a list source (fails when there are several)."""
    def get():
        values = source()
        assert len(values) == 1, values
        return values[0]
    return get


def grid_fig(part, est, stage, variant, key, **match):
    """A figure shared by every point of a stage whose parameters match (fails when they differ)."""
    def get():
        rows = [r for r in stage_rows(part, est, stage, variant)
                if all(r[k].lower() == str(v).lower() for k, v in match.items())]
        values = {float(r[key]) for r in rows}
        assert len(values) == 1, (match, values)
        return values.pop()
    return get


def mean_seconds(part, est, stage, variant, key, value):
    """Mean seconds per scene of a stage's points with parameter ``key`` at ``value``."""
    def get():
        x = [float(r["seconds_per_scene"]) for r in stage_rows(part, est, stage, variant) if float(r[key]) == value]
        return sum(x) / len(x)
    return get


def stage_points(part, est, stage, variant):
    def get():
        return len([r for r in grid_rows(part, est) if r["stage"] == stage and r["variant"] == variant])
    return get


def unique_points(part, est):
    """Grid points run (a later stage's start repeats an earlier best, which is not run again)."""
    def get():
        return len({(r["variant"], r["point"]) for r in grid_rows(part, est)})
    return get


def grid_max(part, est, key="total"):
    def get():
        return max(float(r[key]) for r in grid_rows(part, est))
    return get


def params(rel, part, icp=False):
    """A ``bench tune`` / ``configs/estimators`` parameter file resolved for a part (and ICP = True)."""
    return resolve(load(rel), part, icp)


def resolve(data, part, icp=False):
    out = {**data["defaults"], **((data.get("parts") or {}).get(part) or {})}
    if icp:
        section = data.get("icp") or {}
        out.update(section.get("defaults") or {})
        out.update((section.get("parts") or {}).get(part) or {})
    return out


def params_at(commit, rel, part, icp=False):
    """A parameter file resolved for a part as committed at ``commit``."""
    return resolve(at_commit(commit, rel), part, icp)


def Y(part, est, key, icp=False):
    """A tuned parameter, ``results/<part>/tune-<est>/best.yaml``."""
    return lambda: params(f"results/{part}/tune-{est}/best.yaml", part, icp)[key]


def tune_grid(part, est, stage, key, i):
    """The i-th value of a parameter in a stage of the grid a tuning ran, ``results/<part>/tune-<est>/tune.json``."""
    return lambda: load(f"results/{part}/tune-{est}/tune.json")["grid"]["stages"][stage]["defaults"][key][i]


def tune_minutes(part, est, **where):
    """Estimator minutes of a tuning on two workers: its grid points' seconds per scene x 15 scenes / 2.

    ``where``: only the points with these parameter values (``sampling_rate=0.04``)."""
    def get():
        seconds = {(r["variant"], r["point"]): float(r["seconds_per_scene"]) for r in grid_rows(part, est)
                   if all(float(r[k]) == v for k, v in where.items())}
        return sum(seconds.values()) * 15 / 2 / 60
    return get


def unique_points_where(part, est, **where):
    def get():
        return len({(r["variant"], r["point"]) for r in grid_rows(part, est)
                    if all(float(r[k]) == v for k, v in where.items())})
    return get


def run_minutes(part, variants, scenes=50):
    """Estimator minutes of a 50-scene run on two workers, from summary.json's seconds per scene."""
    return lambda: sum(P(part, v, "seconds_per_scene")() for v in variants) * scenes / 2 / 60


RUN_VARIANTS = ["ppf", "ppf+icp", "fgr+icp"]  # fgr+icp's time includes fgr's (evaluate/protocols.py)
OPENCV_VARIANTS = ["ppf-opencv+icp"]          # likewise ppf-opencv's


def study_minutes(parts=tuple(PARTS)):
    """Estimator minutes of the study's parts: both tunings and the 50-scene runs."""
    return lambda: sum(tune_minutes(p, e)() for p in parts for e in ("ppf", "fgr")) + sum(
        run_minutes(p, RUN_VARIANTS + OPENCV_VARIANTS)() for p in parts)


def change_part_id(run, name):
    """A part's id in a change run: its index in the ``objects`` of the run's dataset.yaml."""
    return load(f"results/changes/{run}/dataset.yaml")["objects"].index(name)


def assemblies(runs, method=None, onto=None):
    """Assemble pairs of the runs (onto a part named ``onto``), or those whose partner ``method`` named right."""
    def get():
        n = 0
        for run in runs:
            target = None if onto is None else change_part_id(run, onto)
            for pair in load(f"results/changes/{run}/summary.json")["pairs"]:
                change = pair["change"]
                if change["type"] != "assemble" or (target is not None and change["onto"] != target):
                    continue
                n += 1 if method is None else bool(pair["scores"][method]["merged"])
        return n
    return get


def doc_cell(doc, row, column):
    """A figure of a table in another page that no results file holds (two pages quoting one measurement)."""
    def get():
        for _, _, header, rows in tables((ROOT / doc).read_text()):
            if column in header:
                for _, cells_ in rows:
                    if cells_[0] == row:
                        return float(cells_[header.index(column)])
        raise KeyError((doc, row, column))
    return get


def same(*sources):
    """The one value all sources agree on (fails when they differ)."""
    def get():
        values = [s() for s in sources]
        assert len(set(values)) == 1, values
        return values[0]
    return get


def lo(*sources):
    return lambda: min(s() for s in sources)


def hi(*sources):
    return lambda: max(s() for s in sources)


def lit(x):
    return lambda: x


def within(a, b, tol):
    """``a``'s value, after checking that ``b`` gives the same within ``tol`` (a file printed to fewer digits)."""
    def get():
        x, y = a(), b()
        assert abs(x - y) <= tol, (x, y)
        return x
    return get


def ratio(a, b):
    return lambda: a() / b()


def times(a, b):
    return lambda: a() * b()


def hundred_times_gain(a, b):
    return lambda: 100 * (b() - a())


# ---------------------------------------------------------------------------------------------
# numbers


def agrees(text, value, fmt=None):
    """True if the printed number ``text`` is ``value`` at the printed precision (``fmt``: exactly so)."""
    if value is None:
        return False
    if fmt is not None:
        return format(value, fmt) == text
    m = re.fullmatch(r"(\d+)(?:\.(\d+))?(?:e(-?\d+))?", text)
    if m is None or not math.isfinite(float(value)):
        return False
    unit = 10.0 ** (int(m[3] or 0) - len(m[2] or ""))
    return abs(float(text) - float(value)) <= 0.5 * unit * (1 + 1e-9) + 1e-15


def numbers(text):
    return NUMBER.findall(text.replace("**", ""))


# ---------------------------------------------------------------------------------------------
# tables


def obj(key):
    return lambda ctx: pose_obj(ctx["file"], ctx["estimator"], ctx["part"])[key]


POSE_COLUMNS = {
    "instances (all / visib ≥ 0.1)": [obj("instances_all"), obj("instances")],
    "top-1": [obj("top1")],
    "top-1 recall": [obj("top1")],
    "total, Hungarian (all / visib)": [obj("total_all"), obj("total")],
    "total, greedy (all / visib)": [obj("total_greedy_all"), obj("total_greedy")],
    "total, Hungarian": [obj("total")],
    "total, greedy": [obj("total_greedy")],
    "total recall, Hungarian": [obj("total")],
    "total recall, greedy": [obj("total_greedy")],
    "AR_MSSD": [obj("ar_mssd")],
    "AR_MSPD": [obj("ar_mspd")],
    "AR_VSD": [obj("ar_vsd")],
    "AR": [obj("ar")],
    "median te mm": [obj("median_te")],
    "median re °": [obj("median_re")],
    "s/scene": [lambda ctx: pose_variant(ctx["file"], ctx["estimator"])["seconds_per_scene"]],
}


def iv(key, i=None, split=None):
    """A figure of a variant's ``intervals`` (split None) or of ``splits.<split>``; ``i`` indexes an interval."""
    def get(ctx):
        v = pose_variant(ctx["file"], ctx["estimator"])
        x = (v["intervals"] if split is None else v["splits"][split])[key]
        return x if i is None else x[i]
    return get


def with_ci(key, split=None):
    return [iv(key, split=split), iv(f"{key}_ci", 0, split), iv(f"{key}_ci", 1, split)]


POSE_COLUMNS.update({
    "scenes (all / tuning / held-out)": [iv("scenes"), iv("scenes", split="tuning"), iv("scenes", split="held_out")],
    "instances (all / tuning / held-out)": [iv("instances"), iv("instances", split="tuning"),
                                            iv("instances", split="held_out")],
    "total, Hungarian (95 % CI)": with_ci("total"),
    "total recall, Hungarian (95 % CI)": with_ci("total"),
    # A single-pose estimator's pick-and-remove misses; a dash for a multi-pose one, which has none.
    "FGR misses": [lambda ctx: pose_variant(ctx["file"], ctx["estimator"]).get("misses", {}).get(ctx["part"])],
    "AR (95 % CI)": with_ci("ar"),
    "tuning: total (95 % CI)": with_ci("total", "tuning"),
    "tuning: AR (95 % CI)": with_ci("ar", "tuning"),
    "held-out: total (95 % CI)": with_ci("total", "held_out"),
    "held-out: AR (95 % CI)": with_ci("ar", "held_out"),
})


def method(key, fmt=None):
    def get(ctx):
        v = load(ctx["file"])["methods"][ctx["method"]]
        for k in key.split("."):
            v = v[int(k)] if isinstance(v, list) else v[k]
        return v
    get.fmt = fmt
    return get


CHANGE_COLUMNS = {
    "matching": [method("matching")],
    "removed": [method("removed")],
    "removed part": [method("removed")],
    "merged top-1": [method("merged_top1")],
    "merged pair, top-1": [method("merged_top1")],
    "merged top-3": [method("merged_top3")],
    "top-3": [method("merged_top3")],
    "plain removal": [method("plain")],
    "false change": [method("false_change")],
    # the median cost of right matches between two captures of an unchanged state, as summary.md prints it
    "cost, unchanged scene (median; IAOD: KL, nats)": [method("cost_identical.1", ".3g")],
    "cost between two captures of an unchanged scene (median; IAOD: KL)": [method("cost_identical.1", ".3g")],
    "s/pair": [method("seconds_per_pair")],
}

KEY_COLUMNS = {"part", "estimator", "run", "method", "variant", "study"}


@functools.lru_cache(maxsize=None)
def ablation_labels():
    """The ablation's row labels (scripts/ppf_ablation.py) -> its run folders."""
    spec = importlib.util.spec_from_file_location("ppf_ablation", ROOT / "scripts" / "ppf_ablation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return {label: name for name, (label, _) in module.VARIANTS.items()}


def cells(line):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def tables(text):
    """(marker or None, line number of the header, header cells, [(line number, cells)]) per table."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        if lines[i].startswith("|") and (i == 0 or not lines[i - 1].startswith("|")):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            m = MARKER.match(lines[i - 1]) if i > 0 else None
            rows = [(k + 1, cells(lines[k])) for k in range(i + 2, j)]
            out.append((m[1] if m else None, i + 1, cells(lines[i]), rows))
            i = j
        else:
            i += 1
    return out


def clean_key(text):
    return text.replace("`", "").replace("**", "").strip()


def check_cell(where, cell, getters, ctx):
    """Errors of one cell: every number in it against its getter, in order."""
    found = numbers(cell)
    if cell.strip() in DASHES:
        found = [None]
    if len(found) != len(getters):
        return [f"{where}: {cell!r} has {len(found)} numbers, the column's map {len(getters)}"]
    errors = []
    for text, get in zip(found, getters):
        try:
            value = get(ctx)
        except (KeyError, IndexError, FileNotFoundError, TypeError) as e:
            errors.append(f"{where}: {cell!r}: {ctx['file']} has no such figure ({e!r})")
            continue
        if text is None and value is None:  # a dash where the file has no such figure
            continue
        if text is None or value is None or not agrees(text, value, getattr(get, "fmt", None)):
            errors.append(f"{where}: {cell!r} but {ctx['file']} has {value!r}")
    return errors


def summary_table_errors(doc, marker, header_line, header, rows):
    template, *fixed = marker.split()
    fixed = dict(f.split("=", 1) for f in fixed)
    errors = []
    for line, row in rows:
        where = f"{doc}:{line}"
        if len(row) != len(header):
            errors.append(f"{where}: {len(row)} cells under {len(header)} columns")
            continue
        ctx = dict(fixed)
        for name, cell in zip(header, row):
            if name == "variant":
                label = clean_key(cell)
                if label not in ablation_labels():
                    errors.append(f"{where}: {label!r} is not an ablation variant of scripts/ppf_ablation.py")
                    break
                ctx["ablation"] = ablation_labels()[label]
            elif name in KEY_COLUMNS:
                ctx[name] = clean_key(cell).replace(" ", "_") if name == "part" else clean_key(cell)
        else:
            try:
                ctx["file"] = template.format(**ctx)
            except KeyError as e:
                errors.append(f"{where}: the marker's {template} needs {e} (a key column or key=value)")
                continue
            if not (ROOT / ctx["file"]).is_file():
                errors.append(f"{where}: {ctx['file']} is not committed")
                continue
            columns = POSE_COLUMNS if "variants" in load(ctx["file"]) else CHANGE_COLUMNS
            if "study" in ctx and ctx["study"] != study_label(ctx["file"]):
                errors.append(f"{where}: study {ctx['study']!r} but {ctx['file']} is of {study_label(ctx['file'])!r}")
            for name, cell in zip(header, row):
                if name in KEY_COLUMNS:
                    continue
                if name not in columns:
                    errors.append(f"{doc}:{header_line}: column {name!r} has no map to {ctx['file']}"
                                  " (add it to tests/test_claims.py)")
                    return errors
                errors += check_cell(f"{where}, {name!r}", cell, columns[name], ctx)
    return errors


# Lef 2019, tables 4.1 and 4.2 (/work/shared/seeds/001_303fe8d4e470d00b.txt, as transcribed here).
# Table 4.1's n_angle row is garbled in the text ("30 / 45° 30° 45°"); 30 is binsim's reading
# (configs/estimators/ppf.yaml), not a figure the text states clearly.
THESIS_4_1 = {
    "sampling_rate": dict(conrod=0.05, brake_disc=0.05, pipe=0.07, crankshaft=0.04),
    "n_angles": dict(conrod=30, brake_disc=30, pipe=30, crankshaft=30),
    "scene_ref_interval": dict(conrod=5, brake_disc=5, pipe=5, crankshaft=10),
    "cluster_translation": dict(conrod=5, brake_disc=2, pipe=5, crankshaft=2),
    "cluster_rotation_deg": dict(conrod=15, brake_disc=45, pipe=45, crankshaft=30),
    "n_poses": dict(conrod=45, brake_disc=23, pipe=45, crankshaft=15),
}
THESIS_4_2 = {  # None: "-", no threshold (the filter is off)
    False: {"rescore": dict(conrod=True, brake_disc=False, pipe=True, crankshaft=True),
            "filter": dict(conrod=False, brake_disc=True, pipe=False, crankshaft=True),
            "filter_threshold_mm": dict(conrod=None, brake_disc=5, pipe=None, crankshaft=10)},
    True: {"rescore": dict(conrod=True, brake_disc=False, pipe=False, crankshaft=True),
           "filter": dict(conrod=False, brake_disc=True, pipe=True, crankshaft=True),
           "filter_threshold_mm": dict(conrod=None, brake_disc=15, pipe=15, crankshaft=10)},
}
PARAM_ROWS = {
    "τ_d": (None, "sampling_rate"),
    "n_angle": (None, "n_angles"),
    "reference interval": (None, "scene_ref_interval"),
    "translation clustering (x d_dist)": (None, "cluster_translation"),
    "rotation clustering (°)": (None, "cluster_rotation_deg"),
    "poses returned": (None, "n_poses"),
    "ICP = False: re-score": (False, "rescore"),
    "ICP = False: filter": (False, "filter"),
    "ICP = False: filter threshold (mm)": (False, "filter_threshold_mm"),
    "ICP = True: re-score": (True, "rescore"),
    "ICP = True: filter": (True, "filter"),
    "ICP = True: filter threshold (mm)": (True, "filter_threshold_mm"),
}


def thesis_value(part, icp, key):
    return (THESIS_4_1 if icp is None else THESIS_4_2[icp])[key][part]


def effective(p, key):
    """A resolved parameter as the tables print it: no threshold while the filter is off."""
    if key == "filter_threshold_mm" and not p["filter"]:
        return None
    return p[key]


def parse_value(text):
    text = text.strip()
    if text in DASHES:
        return None
    if text in ("True", "False"):
        return text == "True"
    return float(text)


def same_value(a, b):
    if a is None or b is None or isinstance(a, bool) or isinstance(b, bool):
        return a is b or (a == b and type(a) is type(b))
    return math.isclose(float(a), float(b), rel_tol=1e-9)


def param_table_errors(doc, marker, header_line, header, rows):
    template = marker.split(";")[0].strip()
    parts = [h.split()[0] for h in header[1:]]
    errors = []
    for line, row in rows:
        label = row[0]
        if label not in PARAM_ROWS:
            errors.append(f"{doc}:{line}: row {label!r} has no parameter map")
            continue
        icp, key = PARAM_ROWS[label]
        for part, cell in zip(parts, row[1:]):
            where = f"{doc}:{line}, {label} / {part}: {cell!r}"
            rel = template.format(part=part)
            tuned = effective(params(rel, part, icp=bool(icp)), key)
            thesis = thesis_value(part, icp, key)
            if cell in DASHES:
                if not (thesis is None and tuned is None):
                    errors.append(f"{where}: thesis {thesis!r}, {rel} {tuned!r}")
                continue
            m = re.fullmatch(r"(\S+)\s*(?:(=)|→\s*\*\*([^*]+)\*\*)", cell)
            if m is None:
                errors.append(f"{where}: neither 'x =' nor 'x → **y**'")
                continue
            if not same_value(parse_value(m[1]), thesis):
                errors.append(f"{where}: the thesis has {thesis!r}")
            printed = parse_value(m[1]) if m[2] else parse_value(m[3])
            if not same_value(printed, tuned):
                errors.append(f"{where}: {rel} has {tuned!r}")
            if m[3] is not None and same_value(printed, thesis):
                errors.append(f"{where}: bold marks a change, but the values are equal")
            if m[2] and not same_value(tuned, thesis):
                errors.append(f"{where}: '=' but tuned {tuned!r} differs from the thesis' {thesis!r}")
    return errors


def table_errors(doc, text):
    errors = []
    for marker, header_line, header, rows in tables(text):
        if marker is None:
            known = set(header) & (set(POSE_COLUMNS) | set(CHANGE_COLUMNS))
            if doc == "results/README.md" or (doc == "README.md" and known):
                errors.append(f"{doc}:{header_line}: a table without a '<!-- figures: ... -->' marker")
            continue
        if marker.startswith("none:"):
            continue
        if not rows:
            errors.append(f"{doc}:{header_line}: a marked table without rows")
        elif marker.split(";")[0].strip().endswith("best.yaml"):
            errors += param_table_errors(doc, marker, header_line, header, rows)
        else:
            errors += summary_table_errors(doc, marker, header_line, header, rows)
    return errors


# ---------------------------------------------------------------------------------------------
# figures in sentences: (file, quoted text, sources of its numbers in order)

CR = "results/README.md"
ALL_PPF = [P(p, "ppf", "total_all") for p in PARTS]
QUOTES = [
    # results/README.md, the two studies
    (CR, "the PPF grid now holds every value of tables 4.1 and 4.2 (96 points a part)",
     [lit(4.1), lit(4.2), lambda: len(grid_rows("conrod", "ppf"))]),
    (CR, "**The conrod against the old study's conrod** (commit b007590, `results/conrod/summary.json`): `ppf` "
         "0.999 → 0.991, `ppf-opencv` 0.909 → 0.912, `fgr` 0.050 → 0.047 (total recall, all instances).",
     [s for v in ("ppf", "ppf-opencv", "fgr")
                    for s in (H(OLD, "conrod", v, "total_all"), P("conrod", v, "total_all"))]),
    (CR, "`fgr`'s top-1 fell from 0.320 to 0.140 by its definition: the first pose found, as the old study "
         "counted it, gives 0.360 on the new piles (`top1_first_pose`).",
     [H(OLD, "conrod", "fgr", "top1"), P("conrod", "fgr", "top1"), P("conrod", "fgr", "top1_first_pose")]),
    (CR, "**The crankshaft against the old study's crankshaft** (commit b007590, `results/crankshaft/summary.json`): "
         "`ppf` 0.947 → 0.968, `ppf-opencv` 0.858 → 0.855, `fgr` 0.000 → 0.007 (total recall, all instances)",
     [s for v in ("ppf", "ppf-opencv", "fgr")
      for s in (H(OLD, "crankshaft", v, "total_all"), P("crankshaft", v, "total_all"))]),
    # against the thesis' conclusions
    (CR, "finds 0.88–1.00 of all instances (top-1 0.88–1.00)",
     [lo(*ALL_PPF), hi(*ALL_PPF), lo(*[P(p, "ppf", "top1") for p in PARTS]),
      hi(*[P(p, "ppf", "top1") for p in PARTS])]),
    (CR, "0.01–0.05 (conrod 0.047, brake disc 0.012, pipe 0.037, crankshaft 0.007)",
     [lo(*[P(p, "fgr", "total_all") for p in PARTS]), hi(*[P(p, "fgr", "total_all") for p in PARTS])]
     + [P(p, "fgr", "total_all") for p in PARTS]),
    (CR, "misses: conrod 695 of 805, brake disc 389 of 414, pipe 754 of 805, crankshaft 266 of 282",
     [s for p in PARTS for s in (P(p, "fgr", "misses"), P(p, "fgr", "instances_all"))]),
    (CR, "On the conrod the 95 % intervals are far apart (`ppf` 0.984–0.998, `fgr` 0.034–0.063), and by the "
         "thesis' top-1 FGR answers a whole pile right in 7 of 50 scenes (0.140): its first call, on the whole "
         "scene, returns no pose in 37",
     [lit(95), S("conrod", "ppf", None, "total_ci", 0), S("conrod", "ppf", None, "total_ci", 1),
      S("conrod", "fgr", None, "total_ci", 0), S("conrod", "fgr", None, "total_ci", 1),
      times(P("conrod", "fgr", "top1"), S("conrod", "fgr", None, "scenes")), S("conrod", "fgr", None, "scenes"),
      P("conrod", "fgr", "top1"), first_misses("conrod", "fgr_conrod-test")]),
    (CR, "Algorithm 5 at its configured values finds 0.019 and the tuned point (τ = 0.9) 0.061",
     [lit(5), G("conrod", "fgr", "features", "fgr", "start"), Y("conrod", "fgr", "tuple_scale"),
      same(G("conrod", "fgr", "features", "fgr", "best"), G("conrod", "fgr", "optimisation", "fgr", "best"))]),
    (CR, "(conrod 0.991 vs 0.912, brake disc 0.877 vs 0.655, pipe 1.000 vs 0.894, crankshaft 0.968 vs 0.855, "
         "all instances; on the conrod the 95 % intervals do not overlap, 0.984–0.998 against 0.887–0.937)",
     [s for p in PARTS for s in (P(p, "ppf", "total_all"), P(p, "ppf-opencv", "total_all"))]
     + [lit(95), S("conrod", "ppf", None, "total_ci", 0), S("conrod", "ppf", None, "total_ci", 1),
        S("conrod", "ppf-opencv", None, "total_ci", 0), S("conrod", "ppf-opencv", None, "total_ci", 1)]),
    (CR, "greedy 0.87–1.00 against 0.56–0.69, AR_MSSD 0.75–1.00 against 0.53–0.69 "
         "(conrod AR 0.952 against 0.573)",
     [f(*[P(p, v, k) for p in PARTS]) for k in ("total_greedy_all", "ar_mssd")
      for v in ("ppf", "ppf-opencv") for f in (lo, hi)]
     + [P("conrod", "ppf", "ar"), P("conrod", "ppf-opencv", "ar")]),
    (CR, "less than a point (conrod 0.991 to 0.993) and moves the median rotation error little (conrod 0.9° to "
         "0.8°; on the brake disc 13.0° to 13.3°), while the conrod's median te rises from 0.9 to 1.7 mm (not "
         "investigated) and its AR_VSD from 0.878 to 0.907",
     [P("conrod", "ppf", "total_all"), P("conrod", "ppf+icp", "total_all"),
      P("conrod", "ppf", "median_re"), P("conrod", "ppf+icp", "median_re"),
      P("brake_disc", "ppf", "median_re"), P("brake_disc", "ppf+icp", "median_re"),
      P("conrod", "ppf", "median_te"), P("conrod", "ppf+icp", "median_te"),
      P("conrod", "ppf", "ar_vsd"), P("conrod", "ppf+icp", "ar_vsd")]),
    (CR, "hits on the conrod (0.047 to 0.056, 38 to 45 of 805 instances) and the pipe (0.037 to 0.039) and loses "
         "some on the brake disc (0.012 to 0.005)",
     [P("conrod", "fgr", "total_all"), P("conrod", "fgr+icp", "total_all"),
      times(P("conrod", "fgr", "total_all"), P("conrod", "fgr", "instances_all")),
      times(P("conrod", "fgr+icp", "total_all"), P("conrod", "fgr+icp", "instances_all")),
      same(P("conrod", "fgr", "instances_all"), P("conrod", "fgr+icp", "instances_all"))]
     + [P(p, v, "total_all") for p in ("pipe", "brake_disc") for v in ("fgr", "fgr+icp")]),
    (CR, "median rotation error is 13.0°", [P("brake_disc", "ppf", "median_re")]),
    (CR, "recall is 0.88; tuning does not change that (τ_d stays 0.05)",
     [P("brake_disc", "ppf", "top1"), Y("brake_disc", "ppf", "sampling_rate")]),
    # the tuned parameters
    (CR, "every value of tables 4.1 and 4.2 over the four parts: 72 stage-1 points and 12 per column in stage 2, "
         "95 runs (stage 2's `ppf` start is stage 1's best)",
     [lit(4.1), lit(4.2), stage_points("conrod", "ppf", "voting and clustering", "ppf"),
      same(stage_points("conrod", "ppf", "postprocessing", "ppf"),
           stage_points("conrod", "ppf", "postprocessing", "ppf+icp")), lit(2),
      unique_points("conrod", "ppf"), lit(2), lit(1)]),
    (CR, "the grid of that day, 56 points run, without τ_d 0.04 and a rotation threshold of 30°",
     [same(*[unique_points(p, "ppf") for p in OLD_PARTS]), lambda: min(THESIS_4_1["sampling_rate"].values()),
      lit(30)]),
    (CR, "conrod 0.992 → 0.996 (stage 1, from table 4.1 without postprocessing: 259 to 260 of 261 instances; all 12 "
         "stage-2 points tie at 0.996), crankshaft 0.934 → 0.978 (stage 1, 85 to 89 of 91 instances; stage 2 keeps "
         "its start), and in the old study, from the thesis' values: brake disc 0.909 → 0.917 "
         "(stage 1 ties, stage 2's filter gains), pipe 0.996 → 1.000 (stage 1)",
     [G("conrod", "ppf", "voting and clustering", "ppf", "start"),
      G("conrod", "ppf", "voting and clustering", "ppf", "best"), lit(1), lit(4.1),
      times(G("conrod", "ppf", "voting and clustering", "ppf", "start"), S("conrod", "ppf", "tuning", "instances")),
      times(G("conrod", "ppf", "voting and clustering", "ppf", "best"), S("conrod", "ppf", "tuning", "instances")),
      S("conrod", "ppf", "tuning", "instances"),
      same(ties("conrod", "ppf", "postprocessing", "ppf"), stage_points("conrod", "ppf", "postprocessing", "ppf")),
      G("conrod", "ppf", "postprocessing", "ppf", "best"),
      G("crankshaft", "ppf", "voting and clustering", "ppf", "start"),
      same(G("crankshaft", "ppf", "voting and clustering", "ppf", "best"),
           G("crankshaft", "ppf", "postprocessing", "ppf", "best"),
           G("crankshaft", "ppf", "postprocessing", "ppf", "start")), lit(1),
      times(G("crankshaft", "ppf", "voting and clustering", "ppf", "start"),
            S("crankshaft", "ppf", "tuning", "instances")),
      times(G("crankshaft", "ppf", "voting and clustering", "ppf", "best"),
            S("crankshaft", "ppf", "tuning", "instances")),
      S("crankshaft", "ppf", "tuning", "instances"), lit(2),
      G("brake_disc", "ppf", "voting and clustering", "ppf", "start"),
      G("brake_disc", "ppf", "postprocessing", "ppf", "best"), lit(1), lit(2),
      G("pipe", "ppf", "voting and clustering", "ppf", "start"),
      G("pipe", "ppf", "voting and clustering", "ppf", "best"), lit(1)]),
    (CR, "`ppf+icp` from stage 2's start to its best: conrod 0.996 → 0.996, brake disc 0.909 → 0.917, pipe "
         "1.000 → 1.000, crankshaft 0.978 → 0.989 (re-scoring on)",
     [lit(2)] + [G(p, "ppf", "postprocessing", "ppf+icp", w) for p in PARTS for w in ("start", "best")]),
    (CR, "so does the crankshaft's (0.978 and 0.011)",
     [within(S("crankshaft", "ppf", "tuning", "total"), G("crankshaft", "ppf", "postprocessing", "ppf", "best"), 5e-7),
      within(S("crankshaft", "fgr", "tuning", "total"), G("crankshaft", "fgr", "optimisation", "fgr", "best"),
             5e-7)]),
    (CR, "The conrod's run on all 50 scenes agrees with its grid: on the tuning scenes `ppf` and `fgr` score what "
         "their best grid points did (0.996 and 0.061)",
     [S("conrod", "ppf", None, "scenes"),
      within(S("conrod", "ppf", "tuning", "total"), G("conrod", "ppf", "postprocessing", "ppf", "best"), 5e-7),
      within(S("conrod", "fgr", "tuning", "total"), G("conrod", "fgr", "optimisation", "fgr", "best"), 5e-7)]),
    (CR, "conrod's and the pipe's ICP = True column and of both crankshaft columns still names a "
         "threshold, 10, 10, 10 and 5 mm, which does nothing",
     [Y("conrod", "ppf", "filter_threshold_mm", icp=True), Y("pipe", "ppf", "filter_threshold_mm", icp=True),
      Y("crankshaft", "ppf", "filter_threshold_mm"), Y("crankshaft", "ppf", "filter_threshold_mm", icp=True)]),
    (CR, "The old study kept the thesis' τ_d (brake disc and pipe 0.05/0.07; its grid: 0.05, "
         "0.07); the crankshaft re-run kept its 0.04; the conrod re-run, whose grid has 0.04, took 0.04 where the thesis has 0.05. In its stage 1, 28 "
         "of the 72 points tie at the best recall, 5 of them at τ_d 0.05; AR_MSSD decides, and the 6 points that "
         "tie on every figure are all at τ_d 0.04 and n_angle 45",
     [Y(p, "ppf", "sampling_rate") for p in OLD_PARTS]
     + [same(*[tune_grid(p, "ppf", 0, "sampling_rate", i) for p in OLD_PARTS]) for i in (0, 1)]
     + [same(Y("crankshaft", "ppf", "sampling_rate"), lambda: THESIS_4_1["sampling_rate"]["crankshaft"]),
        tune_grid("conrod", "ppf", 0, "sampling_rate", 0), Y("conrod", "ppf", "sampling_rate"),
        lambda: THESIS_4_1["sampling_rate"]["conrod"], lit(1),
        ties("conrod", "ppf", "voting and clustering", "ppf"),
        stage_points("conrod", "ppf", "voting and clustering", "ppf"),
        ties_where("conrod", "ppf", "voting and clustering", "ppf", "sampling_rate", 0.05), lit(0.05),
        full_ties("conrod", "ppf", "voting and clustering", "ppf"),
        only(full_tie_values("conrod", "ppf", "voting and clustering", "ppf", "sampling_rate")),
        only(full_tie_values("conrod", "ppf", "voting and clustering", "ppf", "n_angles"))]),
    (CR, "\"usually resulted in a higher recall\" at a higher execution time, and chose its values \"as a tradeoff "
         "between speed and accuracy\" (§4.1); binsim's tie rule does not weigh time, so it takes the slower value: "
         "stage 1's points at τ_d 0.04 take 1.69 s a scene on average, 3.4x those at 0.05",
     [lit(4.1), lit(1), lit(0.04),
      mean_seconds("conrod", "ppf", "voting and clustering", "ppf", "sampling_rate", 0.04),
      ratio(mean_seconds("conrod", "ppf", "voting and clustering", "ppf", "sampling_rate", 0.04),
            mean_seconds("conrod", "ppf", "voting and clustering", "ppf", "sampling_rate", 0.05)), lit(0.05)]),
    (CR, "the conrod, the brake disc and the pipe (intervals 5/5/5; the grids: 5, 10); the crankshaft re-run took 5 "
         "where the thesis has 10, and its 3 points tied on every figure all have 5. On the conrod, 5 and 10 are "
         "both among the 6 points tied on every figure, so 5 is the grid's order",
     [Y(p, "ppf", "scene_ref_interval") for p in ("conrod", "brake_disc", "pipe")]
     + [same(*[tune_grid(p, "ppf", 0, "scene_ref_interval", i) for p in PARTS]) for i in (0, 1)]
     + [Y("crankshaft", "ppf", "scene_ref_interval"), lambda: THESIS_4_1["scene_ref_interval"]["crankshaft"],
        full_ties("crankshaft", "ppf", "voting and clustering", "ppf"),
        only(full_tie_values("crankshaft", "ppf", "voting and clustering", "ppf", "scene_ref_interval"))]
     + [nth(full_tie_values("conrod", "ppf", "voting and clustering", "ppf", "scene_ref_interval"), 0),
        nth(full_tie_values("conrod", "ppf", "voting and clustering", "ppf", "scene_ref_interval"), -1),
        full_ties("conrod", "ppf", "voting and clustering", "ppf"), Y("conrod", "ppf", "scene_ref_interval")]),
    (CR, "on the conrod the 6 points tied on every figure span both translation thresholds and all three rotation "
         "thresholds, so the grid's order picked 2 d_dist and 15°",
     [full_ties("conrod", "ppf", "voting and clustering", "ppf"), Y("conrod", "ppf", "cluster_translation"),
      Y("conrod", "ppf", "cluster_rotation_deg")]),
    (CR, "the crankshaft re-run keeps the thesis' 2 d_dist and took 15° against 30°, where its 3 points tied on "
         "every figure span rotation thresholds 15° to 45°, so again the grid's order picked",
     [same(Y("crankshaft", "ppf", "cluster_translation"), lambda: THESIS_4_1["cluster_translation"]["crankshaft"]),
      Y("crankshaft", "ppf", "cluster_rotation_deg"), lambda: THESIS_4_1["cluster_rotation_deg"]["crankshaft"],
      full_ties("crankshaft", "ppf", "voting and clustering", "ppf"),
      nth(full_tie_values("crankshaft", "ppf", "voting and clustering", "ppf", "cluster_rotation_deg"), 0),
      nth(full_tie_values("crankshaft", "ppf", "voting and clustering", "ppf", "cluster_rotation_deg"), -1)]),
    (CR, "On the crankshaft re-scoring is off without ICP (the start, without postprocessing, is among the best "
         "and stays) and on with ICP, where it gains recall (0.989 against 0.978).",
     [G("crankshaft", "ppf", "postprocessing", "ppf+icp", "best"),
      G("crankshaft", "ppf", "postprocessing", "ppf+icp", "start")]),
    (CR, "all 12 points of each stage-2 column tie at 0.996, and AR_MSSD keeps re-scoring on without ICP (with the "
         "filter: 0.9962, against 0.9958 without postprocessing and 0.9885 with re-scoring alone) and off with ICP "
         "(0.9962 without re-scoring, 0.9920 with it;",
     [same(*[f("conrod", "ppf", "postprocessing", v) for f in (ties, stage_points) for v in ("ppf", "ppf+icp")]),
      same(G("conrod", "ppf", "postprocessing", "ppf", "best"),
                   G("conrod", "ppf", "postprocessing", "ppf+icp", "best")),
      same(grid_fig("conrod", "ppf", "postprocessing", "ppf", "ar_mssd", rescore=True, filter=True),
           G("conrod", "ppf", "postprocessing", "ppf", "best", "ar_mssd")),
      grid_fig("conrod", "ppf", "postprocessing", "ppf", "ar_mssd", rescore=False, filter=False),
      grid_fig("conrod", "ppf", "postprocessing", "ppf", "ar_mssd", rescore=True, filter=False),
      same(grid_fig("conrod", "ppf", "postprocessing", "ppf+icp", "ar_mssd", rescore=False),
           G("conrod", "ppf", "postprocessing", "ppf+icp", "best", "ar_mssd")),
      grid_fig("conrod", "ppf", "postprocessing", "ppf+icp", "ar_mssd", rescore=True)]),
    (CR, "flips on the conrod without ICP (on at 5 mm, where the thesis did not filter: the AR_MSSD tie-break "
         "above; its three thresholds tie on every figure and the grid's order gave 5 mm)",
     [Y("conrod", "ppf", "filter_threshold_mm"), Y("conrod", "ppf", "filter_threshold_mm")]),
    (CR, "half the stage-2 points tie at the best recall (6 of 12 each; the pipe at 1.000)",
     [same(ties("pipe", "ppf", "postprocessing", "ppf"), ties("pipe", "ppf", "postprocessing", "ppf+icp")),
      same(stage_points("pipe", "ppf", "postprocessing", "ppf"),
           stage_points("pipe", "ppf", "postprocessing", "ppf+icp")),
      G("pipe", "ppf", "postprocessing", "ppf", "best")]),
    (CR, "On the crankshaft without ICP 4 of the 12 points tie on every figure and the grid's order keeps the "
         "start; with ICP the 3 best points all have the filter off.",
     [full_ties("crankshaft", "ppf", "postprocessing", "ppf"), stage_points("crankshaft", "ppf", "postprocessing", "ppf"),
      ties("crankshaft", "ppf", "postprocessing", "ppf+icp")]),
    (CR, "**n_angle**: 45 on the conrod and the crankshaft (the thesis' row is garbled in our copy; 30 on the brake "
         "disc and the pipe): in both re-runs every point tied on every figure has 45.",
     [same(*[Y(p, "ppf", "n_angles") for p in REDONE]), same(*[Y(p, "ppf", "n_angles") for p in OLD_PARTS]),
      same(*[only(full_tie_values(p, "ppf", "voting and clustering", "ppf", "n_angles")) for p in REDONE])]),
    (CR, "as good on the brake disc (Hungarian 0.870 → 0.877, all instances)",
     [A("brake_disc", "ppf", "total_all"), P("brake_disc", "ppf", "total_all")]),
    (CR, "how parameters chosen on 15 scenes carry over to the other 35: `ppf` 0.996 (0.989–1.000) on the tuning "
         "scenes and 0.989 (0.977–0.998) held out, `ppf+icp` 0.996 and 0.991",
     [S("conrod", "ppf", "tuning", "scenes"), S("conrod", "ppf", "held_out", "scenes"),
      S("conrod", "ppf", "tuning", "total"), S("conrod", "ppf", "tuning", "total_ci", 0),
      S("conrod", "ppf", "tuning", "total_ci", 1), S("conrod", "ppf", "held_out", "total"),
      S("conrod", "ppf", "held_out", "total_ci", 0), S("conrod", "ppf", "held_out", "total_ci", 1),
      S("conrod", "ppf+icp", "tuning", "total"), S("conrod", "ppf+icp", "held_out", "total")]),
    (CR, "On the crankshaft `ppf` has 0.978 (0.948–1.000) on the tuning scenes and 0.963 (0.937–0.989) held out.",
     [S("crankshaft", "ppf", "tuning", "total"), S("crankshaft", "ppf", "tuning", "total_ci", 0),
      S("crankshaft", "ppf", "tuning", "total_ci", 1), S("crankshaft", "ppf", "held_out", "total"),
      S("crankshaft", "ppf", "held_out", "total_ci", 0), S("crankshaft", "ppf", "held_out", "total_ci", 1)]),
    (CR, "the tuned `ppf` reaches 1.000 (pipe) and 0.968 (crankshaft), `ppf+icp` 1.000 and 0.972, all instances",
     [P("pipe", "ppf", "total_all"), P("crankshaft", "ppf", "total_all"),
      P("pipe", "ppf+icp", "total_all"), P("crankshaft", "ppf+icp", "total_all")]),
    (CR, "the tuple scale 0.9 instead of 0.95 helped on the conrod in the re-run (0.019 → 0.061 on the 15 scenes) "
         "and on two parts in the old study (brake disc 0.000 → 0.030, pipe 0.004 → 0.038)",
     [Y("conrod", "fgr", "tuple_scale"), lambda: params("configs/estimators/fgr.yaml", "conrod")["tuple_scale"],
      G("conrod", "fgr", "features", "fgr", "start"), G("conrod", "fgr", "features", "fgr", "best"), lit(15),
      G("brake_disc", "fgr", "features", "fgr", "start"), G("brake_disc", "fgr", "features", "fgr", "best"),
      G("pipe", "fgr", "features", "fgr", "start"), G("pipe", "fgr", "features", "fgr", "best")]),
    (CR, "On the re-run's conrod stage 2 gains nothing: its start (the configured d_f 1.4, δ 1.0, 64 iterations) "
         "stays, tied on every figure with δ 0.5 (the old study had picked d_f 2 on the old piles).",
     [lit(2)] + [same(Y("conrod", "fgr", k), lambda k=k: params("configs/estimators/fgr.yaml", "conrod")[k])
                 for k in ("division_factor", "distance_threshold", "iteration_number")]
     + [nth(full_tie_values("conrod", "fgr", "optimisation", "fgr", "distance_threshold"), 0),
        lambda: params_at(OLD, "results/conrod/tune-fgr/best.yaml", "conrod")["division_factor"]]),
    (CR, "crankshaft stage 1 finds 1 of 91 instances at best (0.000 → 0.011, τ_d 0.06 and τ 0.9) and all 8 stage-2 "
         "points tie on every figure, so its start (d_f 1.4, δ 1.0, 64 iterations) stays by the grid's order",
     [lit(1), times(G("crankshaft", "fgr", "features", "fgr", "best"), S("crankshaft", "fgr", "tuning", "instances")),
      S("crankshaft", "fgr", "tuning", "instances"),
      G("crankshaft", "fgr", "features", "fgr", "start"), same(grid_max("crankshaft", "fgr"),
                                                               G("crankshaft", "fgr", "features", "fgr", "best")),
      Y("crankshaft", "fgr", "voxel_size"), Y("crankshaft", "fgr", "tuple_scale"),
      same(full_ties("crankshaft", "fgr", "optimisation", "fgr"), stage_points("crankshaft", "fgr", "optimisation", "fgr"))]
     + [same(Y("crankshaft", "fgr", k), lambda k=k: params("configs/estimators/fgr.yaml", "crankshaft")[k])
        for k in ("division_factor", "distance_threshold", "iteration_number")]),
    (CR, "0.047 (conrod, 95 % interval 0.034–0.063; 0.061 on the tuning scenes, 0.040 held out), 0.012 (brake "
         "disc), 0.037 (pipe) and 0.007 (crankshaft, 95 % interval 0.000–0.018), all instances",
     [P("conrod", "fgr", "total_all"), lit(95), S("conrod", "fgr", None, "total_ci", 0),
      S("conrod", "fgr", None, "total_ci", 1), S("conrod", "fgr", "tuning", "total"),
      S("conrod", "fgr", "held_out", "total")] + [P(p, "fgr", "total_all") for p in OLD_PARTS]
     + [P("crankshaft", "fgr", "total_all"), lit(95), S("crankshaft", "fgr", None, "total_ci", 0),
        S("crankshaft", "fgr", None, "total_ci", 1)]),
    (CR, "these runs used the old study's, τ 0.9 and d_f 2, as their sidecars record, where the re-run's has d_f 1.4",
     [same(*[lambda r=r, v=v: load(f"results/conrod-picks/{r}/{v}_conrod-picks-test.json")["params"]["conrod"]
             ["tuple_scale"] for r in ("deleted", "resettled") for v in ("fgr", "fgr-icp")],
           lambda: params_at(OLD, "results/conrod/tune-fgr/best.yaml", "conrod")["tuple_scale"]),
      same(*[lambda r=r, v=v: load(f"results/conrod-picks/{r}/{v}_conrod-picks-test.json")["params"]["conrod"]
             ["division_factor"] for r in ("deleted", "resettled") for v in ("fgr", "fgr-icp")],
           lambda: params_at(OLD, "results/conrod/tune-fgr/best.yaml", "conrod")["division_factor"]),
      Y("conrod", "fgr", "division_factor")]),
    # pick-and-remove
    (CR, "| all | 13 / 80 | 13 / 60 | 14 / 80 | 16 / 60 |",  # right picks / picks, per variant and protocol
     [s for v in ("fgr", "fgr+icp") for s in (
         times(P("conrod", v, "total_all", "conrod-picks/deleted"),
               P("conrod", v, "instances_all", "conrod-picks/deleted")),
         P("conrod", v, "instances_all", "conrod-picks/deleted"),
         times(P("conrod", v, "top1", "conrod-picks/resettled"), P("conrod", v, "frames", "conrod-picks/resettled")),
         P("conrod", v, "frames", "conrod-picks/resettled"))]),
    (CR, "(53 of 80 calls return no pose on deleted points, 33 of 60 on re-settled piles)",
     [same(*[P("conrod", v, "misses", "conrod-picks/deleted") for v in ("fgr", "fgr+icp")]),
      P("conrod", "fgr", "instances_all", "conrod-picks/deleted"),
      same(*[P("conrod", v, "misses", "conrod-picks/resettled") for v in ("fgr", "fgr+icp")]),
      P("conrod", "fgr", "frames", "conrod-picks/resettled")]),
    (CR, "(`results/conrod-picks/ppf`: total recall 1.000, 330 instances)",
     [P("conrod", "ppf", "total_all", "conrod-picks/ppf"), P("conrod", "ppf", "instances_all", "conrod-picks/ppf")]),
    # change inference
    (CR, "46 picks, 23 assemblies and 31 repeated shots",
     [same(*[C(r, m, f"pairs.{k}") for r in RUNS for m in ("iaod-model1", "iaod-model4", "geometric")])
      for k in ("pick", "assemble", "none")]),
    (CR, "yes, 0.996–1.000 matching accuracy under every sensor and gap",
     [lo(*[C(r, "iaod-model1", "matching") for r in RUNS]), hi(*[C(r, "iaod-model1", "matching") for r in RUNS])]),
    (CR, "in the 3 assemblies of the shaft onto the L-support of each run model_1 names the L-support every time "
         "(15 of 15 over the five runs;",
     [same(*[assemblies([r], onto="l_support") for r in RUNS]),
      assemblies(RUNS, "iaod-model1", "l_support"), assemblies(RUNS, onto="l_support")]),
    (CR, "3 = `l_support`, 5 = `shaft`",
     [same(*[functools.partial(change_part_id, r, "l_support") for r in RUNS]),
      same(*[functools.partial(change_part_id, r, "shaft") for r in RUNS])]),
    (CR, "partner in 21 of 23 assemblies (0.913), as with exact sensing, both misses shafts in the double gear "
         "(6 of 8 right); it drops to 0.783 only with 1 cm",
     [assemblies(["kinect"], "iaod-model1"), assemblies(["kinect"]),
      same(C("kinect", "iaod-model1", "merged_top1"), C("ideal", "iaod-model1", "merged_top1")),
      assemblies(["kinect"], "iaod-model1", "double_gear"), assemblies(["kinect"], onto="double_gear"),
      C("kinect-gap1", "iaod-model1", "merged_top1"), lit(1)]),
    (CR, "as well or better (0.986–1.000) but the partner less often (0.739 under Kinect v1, 0.565–0.609 at 1 and "
         "6 cm), and the L-support, the report's hard case, in 1 of those 15 assemblies",
     [lo(*[C(r, "iaod-model4", "removed") for r in RUNS]), hi(*[C(r, "iaod-model4", "removed") for r in RUNS]),
      C("kinect", "iaod-model4", "merged_top1"), C("kinect-gap1", "iaod-model4", "merged_top1"),
      C("kinect-gap6", "iaod-model4", "merged_top1"), lit(1), lit(6),
      assemblies(RUNS, "iaod-model4", "l_support"), assemblies(RUNS, onto="l_support")]),
    (CR, "5.6x under Kinect v1 (median 0.00165 against 0.00928 nats)",
     [ratio(C("kinect", "iaod-model1", "cost_identical.1"), C("kinect", "iaod-model4", "cost_identical.1")),
      C("kinect", "iaod-model4", "cost_identical.1"), C("kinect", "iaod-model1", "cost_identical.1")]),
    (CR, "pooled the two captures without alignment at a mean divergence of 0.0052 nats against 0.0060 aligned: "
         "what lowers it is pooling two captures and leaving colour out (model_1 on xyz alone: 0.0022)",
     [doc_cell("docs/changes.md", "model_4, captures pooled without alignment", "mean"),
      doc_cell("docs/changes.md", "model_4", "mean"), doc_cell("docs/changes.md", "model_1, (x, y, z) only", "mean")]),
    (CR, "(at the 6 mm margin of those runs) is as good at the removed part (0.986–1.000) and worse at the partner "
         "(0.696–0.870)",
     [lit(6), lo(*[C(r, "geometric", "removed") for r in RUNS]), hi(*[C(r, "geometric", "removed") for r in RUNS]),
      lo(*[C(r, "geometric", "merged_top1") for r in RUNS]), hi(*[C(r, "geometric", "merged_top1") for r in RUNS])]),
    # how long it takes
    (CR, "`bench tune ppf` (x 15 scenes) | `bench tune fgr` (13 grid points x 15 scenes) | `bench run ppf fgr` "
         "(50 scenes:",
     [lit(15), same(*[unique_points(p, "fgr") for p in PARTS]), lit(15), lit(50)]),
    *[(CR, f"| {part.replace('_', ' ')} ({study_label(f'results/{part}/summary.json').split()[0]}) "
           "| {} | {} | {} | {} | {} |",
       [unique_points(part, "ppf"), tune_minutes(part, "ppf"), tune_minutes(part, "fgr"),
        run_minutes(part, RUN_VARIANTS), run_minutes(part, OPENCV_VARIANTS)]) for part in PARTS],
    (CR, "The conrod's 36 minutes of estimation are most of its 45 of wall time",
     [study_minutes(("conrod",)), lit(45)]),
    (CR, "and the crankshaft's 26 of its about 40. The old study's brake disc and pipe took 102 minutes of "
         "estimation", [study_minutes(("crankshaft",)), lit(40), study_minutes(tuple(OLD_PARTS))]),
    (CR, "today's 96-point grid, whose τ_d 0.04 points are the slow ones (on the conrod its 47 runs at τ_d 0.04 "
         "take 14.6 of the tuning's 16.6 minutes)",
     [lambda: len(grid_rows("conrod", "ppf")), lit(0.04), unique_points_where("conrod", "ppf", sampling_rate=0.04),
      lit(0.04), tune_minutes("conrod", "ppf", sampling_rate=0.04), tune_minutes("conrod", "ppf")]),
    # README.md
    ("README.md", "the first pick-and-remove call): 0.060; the first pose it found is right in 0.240",
     [lambda: load("results/quickstart/summary.json")["variants"]["fgr"]["objects"]["conrod"]["top1"],
      lambda: load("results/quickstart/summary.json")["variants"]["fgr"]["objects"]["conrod"]["top1_first_pose"]]),
    ("README.md", "FGR returned no pose at all in 30 of the 50 scenes",
     [lambda: load("results/quickstart/summary.json")["variants"]["fgr"]["scenes"]["no pose"], lit(50)]),
    ("README.md", "(every value of tables 4.1 and 4.2, 96 points a part)",
     [lit(4.1), lit(4.2), lambda: len(grid_rows("conrod", "ppf"))]),
    ("README.md", "(15 of 15 such assemblies over the five runs of `results/changes/`)",
     [assemblies(RUNS, "iaod-model1", "l_support"), assemblies(RUNS, onto="l_support")]),
    # docs
    ("docs/estimators.md", "(conrod 0.913 / 0.614 / 0.651 against the old study's `ppf-opencv` on the same piles, "
                           "0.909 / 0.643 / 0.658, `results/conrod/summary.json` at commit b007590)",
     [A("conrod", "drost", k) for k in ("total", "total_greedy", "ar_mssd")]
     + [H(OLD, "conrod", "ppf-opencv", k) for k in ("total", "total_greedy", "ar_mssd")]),
    ("docs/estimators.md", "(conrod +3, brake disc +4)",
     [hundred_times_gain(A(p, "drost", "total"), A(p, "drost+ext", "total")) for p in ("conrod", "brake_disc")]),
    ("docs/estimators.md", "to 0.99 (conrod) and 0.73 (brake disc)",
     [A(p, "ppf", "ar_mssd") for p in ("conrod", "brake_disc")]),
    ("docs/estimators.md", "(`results/conrod/tune-fgr/grid.csv` at commit b007590; the re-run on today's piles "
                           "starts at 0.019)", [G("conrod", "fgr", "features", "fgr", "start")]),
    ("docs/changes.md", "15 of 15 shaft-onto-L-support assemblies",
     [assemblies(RUNS, "iaod-model1", "l_support"), assemblies(RUNS, onto="l_support")]),
]


def squeeze(text):
    return " ".join(text.split())


def quote_errors(doc, text, quote, sources):
    """Errors of one QUOTES entry; a quote with ``{}`` slots matches any numbers there (table rows)."""
    flat = squeeze(text)
    if "{}" in quote:
        pattern = r"(?:^| )" + re.escape(squeeze(quote)).replace(r"\{\}", r"(\S+)") + r"(?= |$)"
        m = re.search(pattern, flat)
        if m is None:
            return [f"{doc}: no line matches {quote!r} (rewritten? update QUOTES in tests/test_claims.py)"]
        found = list(m.groups())
    else:
        if squeeze(quote) not in flat:
            return [f"{doc}: {quote!r} is not in the text (rewritten? update QUOTES in tests/test_claims.py)"]
        found = numbers(quote)
    if len(found) != len(sources):
        return [f"{doc}: {quote!r} has {len(found)} numbers, QUOTES gives {len(sources)} sources"]
    errors = []
    for i, (printed, source) in enumerate(zip(found, sources)):
        value = source()
        if not agrees(printed, value):
            errors.append(f"{doc}: {quote!r}: number {i + 1}, {printed}, but the files give {value!r}")
    return errors


# ---------------------------------------------------------------------------------------------
# the tests


def read(doc):
    return (ROOT / doc).read_text()


@pytest.mark.parametrize("doc", CHECKED)
def test_marked_tables_equal_their_files(doc):
    errors = table_errors(doc, read(doc))
    assert not errors, "\n".join(errors)


def test_the_tables_that_quote_results_are_marked():
    marked = {doc: [m for m, *_ in tables(read(doc)) if m is not None] for doc in CHECKED}
    assert any(m.startswith("results/{part}/summary.json") for m in marked["results/README.md"])
    assert any(m.startswith("results/changes/{run}/summary.json") for m in marked["results/README.md"])
    assert any("best.yaml" in m for m in marked["results/README.md"])
    assert "results/changes/kinect/summary.json" in marked["README.md"]
    assert "results/quickstart/summary.json part=conrod" in marked["README.md"]  # the quickstart run, committed
    assert any(m.startswith("results/ablation/") for m in marked["docs/estimators.md"])


@pytest.mark.parametrize("doc", sorted({q[0] for q in QUOTES}))
def test_quoted_figures_equal_the_files(doc):
    text = read(doc)
    errors = [e for d, quote, sources in QUOTES if d == doc for e in quote_errors(d, text, quote, sources)]
    assert not errors, "\n".join(errors)


def test_the_old_grid_lacked_only_the_crankshafts_thesis_values():
    """results/README.md: the old study's PPF grid held every table 4.1 value but tau_d 0.04 and 30 degrees;
    the re-run's holds every value of tables 4.1 and 4.2."""
    for part in PARTS:
        stages = load(f"results/{part}/tune-ppf/tune.json")["grid"]["stages"]
        missing = {(key, v) for key, values in THESIS_4_1.items() if key in stages[0]["defaults"]
                   for v in values.values() if not any(same_value(v, g) for g in stages[0]["defaults"][key])}
        if part in REDONE:
            thresholds = {v for column in THESIS_4_2.values() for v in column["filter_threshold_mm"].values()}
            missing |= {("filter_threshold_mm", v) for v in thresholds - {None}
                        if not any(same_value(v, g) for g in stages[1]["defaults"]["filter_threshold_mm"])}
            assert missing == set(), (part, missing)
        else:
            assert missing == {("sampling_rate", 0.04), ("cluster_rotation_deg", 30)}, (part, missing)


def test_the_study_column_and_the_rerun_are_named_by_study_json():
    """results/README.md: the parts re-run have a study.json, and the text names its commit and finish."""
    assert [p for p in PARTS if (ROOT / f"results/{p}/study.json").is_file()] == REDONE
    text = squeeze(read(CR))
    for part in REDONE:
        study = load(f"results/{part}/study.json")
        assert not study["dirty"]
        assert f"commit {study['commit'][:7]}, finished {study['finished'][:10]}" in text
        assert f"only its finish, {study['finished']}" in text
        assert f"(commit {study['commit'][:7]}, {study['finished'][:10]}," in squeeze(read("README.md"))


def test_the_conrods_tie_claims():
    """results/README.md: which of the conrod's tuned values the figures chose and which the grid's order did."""
    rows = full_tie_rows("conrod", "ppf", "voting and clustering", "ppf")
    # the 6 points tied on every figure span both translation and all three rotation thresholds
    stage = load("results/conrod/tune-ppf/tune.json")["grid"]["stages"][0]["defaults"]
    assert {float(r["cluster_translation"]) for r in rows} == set(stage["cluster_translation"])
    assert {float(r["cluster_rotation_deg"]) for r in rows} == set(stage["cluster_rotation_deg"])
    # the chosen point is the first of them in the grid's order
    assert rows[0]["best"] == "1"
    # without ICP the three thresholds with re-scoring and the filter tie on every figure; 5 mm comes first
    post = [r for r in full_tie_rows("conrod", "ppf", "postprocessing", "ppf")]
    assert {(r["rescore"], r["filter"]) for r in post} == {("true", "true")}
    assert sorted(float(r["filter_threshold_mm"]) for r in post) == [5.0, 10.0, 15.0] and post[0]["best"] == "1"
    # with ICP the start (no postprocessing) is among the best and stays
    icp = full_tie_rows("conrod", "ppf", "postprocessing", "ppf+icp")
    assert icp[0]["start"] == "1" and icp[0]["best"] == "1"
    # FGR's stage 2 keeps its start, tied on every figure with the point at delta 0.5
    fgr = full_tie_rows("conrod", "fgr", "optimisation", "fgr")
    assert fgr[0]["start"] == "1" and fgr[0]["best"] == "1" and len(fgr) == 2


def test_the_configured_ppf_parameters_are_the_thesis_tables():
    """configs/estimators/ppf.yaml, the thesis' values of the study's start point, against tables 4.1 and 4.2."""
    rel = "configs/estimators/ppf.yaml"
    for part in PARTS:
        for icp in (False, True):
            p = params(rel, part, icp)
            for key in THESIS_4_1:
                assert same_value(p[key], THESIS_4_1[key][part]), (part, key, p[key])
            for key in THESIS_4_2[icp]:
                assert same_value(effective(p, key), THESIS_4_2[icp][key][part]), (part, icp, key, effective(p, key))


def test_a_changed_figure_fails():
    """The checks catch a figure changed in the prose (the files are read as committed)."""
    text = read(CR)
    assert not table_errors(CR, text)
    row = "| conrod | re-run 813ac1b | ppf | 805 / 805 | 1.000 | 0.991 / 0.991 |"
    assert row in text
    assert table_errors(CR, text.replace(row, row.replace("0.991 / 0.991 |", "0.992 / 0.991 |", 1)))
    assert table_errors(CR, text.replace(row, row.replace("re-run 813ac1b", "old", 1)))
    old_row = "| pipe | old | ppf | 805 / 805 |"
    assert old_row in text and table_errors(CR, text.replace(old_row, old_row.replace("old", "re-run 813ac1b")))
    interval_row = "| conrod | ppf | 50 / 15 / 35 | 805 / 261 / 544 | 0.991 (0.984–0.998) |"
    assert interval_row in text
    assert table_errors(CR, text.replace(interval_row, interval_row.replace("(0.984–0.998)", "(0.980–0.998)")))
    assert table_errors(CR, text.replace(interval_row, interval_row.replace("50 / 15 / 35", "50 / 14 / 36")))
    assert table_errors(CR, text.replace("| 30 → **45** |", "| 30 =  |"))
    assert table_errors(CR, text.replace("| 0.05 → **0.04** |", "| 0.05 =  |"))
    assert table_errors(CR, text.replace("| - → **15** |", "| 10 → **15** |"))
    assert table_errors(CR, text.replace("| - → **5** |", "| - |"))
    doc, quote, sources = next(q for q in QUOTES if q[1].startswith("0.01–0.05 (conrod"))
    assert not quote_errors(doc, text, quote, sources)
    assert quote_errors(doc, text.replace("pipe 0.037, crankshaft", "pipe 0.038, crankshaft"),
                        quote.replace("0.037", "0.038"), sources)
    assert not agrees("0.0017", 0.0016477707) and agrees("0.0016", 0.0016477707) and agrees("0.00165", 0.0016477)
    assert agrees("1.44e-05", 1.4421e-05) and not agrees("1.45e-05", 1.4421e-05)
    assert agrees("0", 0.0, ".3g") and not agrees("0", 0.3, ".3g")
