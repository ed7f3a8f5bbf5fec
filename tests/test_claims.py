"""The figures the docs quote, against the committed result files (issue 25, item 7).

Reads Markdown, JSON, CSV and YAML only; no scoring, well under a second.

**Tables.** A Markdown table that quotes a committed file has a marker on the line
right above its header::

    <!-- figures: results/{part}/summary.json -->
    <!-- figures: results/ablation/{part}/{ablation}/summary.json estimator=ppf -->

The path's placeholders come from the row's key columns (``part``, ``estimator``,
``run``, ``method``; ``variant``, the ablation's label, gives ``ablation``) or from
``key=value`` after the path. Every other column must be one of the column maps
below (``POSE_COLUMNS`` for a pose run's ``summary.json``, ``CHANGE_COLUMNS`` for a
change run's; ``results/<part>/tune-ppf/best.yaml`` has its own check against the
thesis' tables 4.1 and 4.2), and every number of a cell must be the file's value at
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
or ``doc_cell`` where two pages quote one measurement that no results file holds.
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
    data = load(rel)
    out = {**data["defaults"], **((data.get("parts") or {}).get(part) or {})}
    if icp:
        section = data.get("icp") or {}
        out.update(section.get("defaults") or {})
        out.update((section.get("parts") or {}).get(part) or {})
    return out


def Y(part, est, key, icp=False):
    """A tuned parameter, ``results/<part>/tune-<est>/best.yaml``."""
    return lambda: params(f"results/{part}/tune-{est}/best.yaml", part, icp)[key]


def tune_grid(part, est, stage, key, i):
    """The i-th value of a parameter in a stage of the grid a tuning ran, ``results/<part>/tune-<est>/tune.json``."""
    return lambda: load(f"results/{part}/tune-{est}/tune.json")["grid"]["stages"][stage]["defaults"][key][i]


def tune_minutes(part, est):
    """Estimator minutes of a tuning on two workers: its grid points' seconds per scene x 15 scenes / 2."""
    def get():
        seconds = {(r["variant"], r["point"]): float(r["seconds_per_scene"]) for r in grid_rows(part, est)}
        return sum(seconds.values()) * 15 / 2 / 60
    return get


def run_minutes(part, variants, scenes=50):
    """Estimator minutes of a 50-scene run on two workers, from summary.json's seconds per scene."""
    return lambda: sum(P(part, v, "seconds_per_scene")() for v in variants) * scenes / 2 / 60


RUN_VARIANTS = ["ppf", "ppf+icp", "fgr+icp"]  # fgr+icp's time includes fgr's (evaluate/protocols.py)
OPENCV_VARIANTS = ["ppf-opencv+icp"]          # likewise ppf-opencv's


def study_minutes():
    return sum(tune_minutes(p, e)() for p in PARTS for e in ("ppf", "fgr")) + sum(
        run_minutes(p, RUN_VARIANTS + OPENCV_VARIANTS)() for p in PARTS)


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

KEY_COLUMNS = {"part", "estimator", "run", "method", "variant"}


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
        if text is None or not agrees(text, value, getattr(get, "fmt", None)):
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
    # results/README.md, against the thesis' conclusions
    (CR, "finds 0.88–1.00 of all instances (top-1 0.88–1.00)",
     [lo(*ALL_PPF), hi(*ALL_PPF), lo(*[P(p, "ppf", "top1") for p in PARTS]),
      hi(*[P(p, "ppf", "top1") for p in PARTS])]),
    (CR, "0.00–0.05 (conrod 0.050, brake disc 0.012, pipe 0.037, crankshaft 0.000)",
     [lo(*[P(p, "fgr", "total_all") for p in PARTS]), hi(*[P(p, "fgr", "total_all") for p in PARTS])]
     + [P(p, "fgr", "total_all") for p in PARTS]),
    (CR, "misses: conrod 701 of 805, brake disc 389 of 414, pipe 754 of 805, crankshaft 273 of 282",
     [s for p in PARTS for s in (P(p, "fgr", "misses"), P(p, "fgr", "instances_all"))]),
    (CR, "Algorithm 5 at its configured values finds 0.004 and the tuned points (τ = 0.9) 0.034–0.042",
     [lit(5), G("conrod", "fgr", "features", "fgr", "start"), Y("conrod", "fgr", "tuple_scale"),
      G("conrod", "fgr", "features", "fgr", "best"), G("conrod", "fgr", "optimisation", "fgr", "best")]),
    (CR, "(conrod 0.999 vs 0.909, brake disc 0.877 vs 0.655, pipe 1.000 vs 0.894, crankshaft 0.947 vs 0.858, "
         "all instances)",
     [s for p in PARTS for s in (P(p, "ppf", "total_all"), P(p, "ppf-opencv", "total_all"))]),
    (CR, "greedy 0.87–1.00 against 0.56–0.69, AR_MSSD 0.75–1.00 against 0.53–0.70",
     [f(*[P(p, v, k) for p in PARTS]) for k in ("total_greedy_all", "ar_mssd")
      for v in ("ppf", "ppf-opencv") for f in (lo, hi)]),
    (CR, "(conrod 1.2° to 0.8°; on the brake disc it stays, 13.0° to 13.3°)",
     [P("conrod", "ppf", "median_re"), P("conrod", "ppf+icp", "median_re"),
      P("brake_disc", "ppf", "median_re"), P("brake_disc", "ppf+icp", "median_re")]),
    (CR, "hits on the conrod (0.050 to 0.056) and the pipe (0.037 to 0.039) and loses some on the brake disc "
         "(0.012 to 0.005)",
     [P(p, v, "total_all") for p in ("conrod", "pipe", "brake_disc") for v in ("fgr", "fgr+icp")]),
    (CR, "median rotation error is 13.0°", [P("brake_disc", "ppf", "median_re")]),
    (CR, "recall is 0.88; tuning does not change that (τ_d stays 0.05)",
     [P("brake_disc", "ppf", "top1"), Y("brake_disc", "ppf", "sampling_rate")]),
    # the tuned parameters
    (CR, "conrod 0.996 → 1.000 (stage 1; stage 2 ties at 1.000), brake disc 0.909 → 0.917 (stage 1 ties, "
         "stage 2's filter gains), pipe 0.996 → 1.000 (stage 1), crankshaft 0.944 → 0.955",
     [G("conrod", "ppf", "voting and clustering", "ppf", "start"),
      G("conrod", "ppf", "voting and clustering", "ppf", "best"), lit(1), lit(2),
      G("conrod", "ppf", "postprocessing", "ppf", "best"),
      G("brake_disc", "ppf", "voting and clustering", "ppf", "start"),
      G("brake_disc", "ppf", "postprocessing", "ppf", "best"), lit(1), lit(2),
      G("pipe", "ppf", "voting and clustering", "ppf", "start"),
      G("pipe", "ppf", "voting and clustering", "ppf", "best"), lit(1),
      G("crankshaft", "ppf", "voting and clustering", "ppf", "start"),
      G("crankshaft", "ppf", "postprocessing", "ppf", "best")]),
    (CR, "`ppf+icp` from stage 2's start to its best: conrod 1.000 → 1.000, brake disc 0.909 → 0.917, pipe "
         "1.000 → 1.000, crankshaft 0.955 → 0.966",
     [lit(2)] + [G(p, "ppf", "postprocessing", "ppf+icp", w) for p in PARTS for w in ("start", "best")]),
    (CR, "False column still names a threshold, 10 and 5 mm, which does nothing",
     [Y("pipe", "ppf", "filter_threshold_mm", icp=True), Y("crankshaft", "ppf", "filter_threshold_mm")]),
    (CR, "ran (`<part>/tune-ppf/tune.json`: 0.05, 0.07; 5, 10)",
     [same(*[tune_grid(p, "ppf", 0, "sampling_rate", i) for p in PARTS]) for i in (0, 1)]
     + [same(*[tune_grid(p, "ppf", 0, "scene_ref_interval", i) for p in PARTS]) for i in (0, 1)]),
    (CR, "but τ_d 0.04 and a rotation threshold of 30°, which only the crankshaft's start point had",
     [lambda: min(THESIS_4_1["sampling_rate"].values()), lit(30)]),
    (CR, "τ_d 0.05/0.05/0.07/0.04 and the intervals 5/5/5/10",
     [Y(p, "ppf", "sampling_rate") for p in PARTS] + [Y(p, "ppf", "scene_ref_interval") for p in PARTS]),
    (CR, "half the stage-2 points tie at the best recall (6 of 12 each; the pipe at 1.000)",
     [same(ties("pipe", "ppf", "postprocessing", "ppf"), ties("pipe", "ppf", "postprocessing", "ppf+icp"),
                   ties("crankshaft", "ppf", "postprocessing", "ppf")),
      same(stage_points("pipe", "ppf", "postprocessing", "ppf"),
           stage_points("crankshaft", "ppf", "postprocessing", "ppf")),
      G("pipe", "ppf", "postprocessing", "ppf", "best")]),
    (CR, "better on the conrod (total 0.994 → 0.999, greedy 0.991 → 0.999, AR_MSSD 0.986 → 0.998) and as good "
         "on the brake disc (Hungarian 0.870 → 0.877, all instances)",
     [A("conrod", "ppf", "total"), P("conrod", "ppf", "total"),
      A("conrod", "ppf", "total_greedy"), P("conrod", "ppf", "total_greedy"),
      A("conrod", "ppf", "ar_mssd"), P("conrod", "ppf", "ar_mssd"),
      A("brake_disc", "ppf", "total_all"), P("brake_disc", "ppf", "total_all")]),
    (CR, "the tuned `ppf` reaches 1.000 (pipe) and 0.947 (crankshaft), `ppf+icp` 1.000 and 0.954, all instances",
     [P("pipe", "ppf", "total_all"), P("crankshaft", "ppf", "total_all"),
      P("pipe", "ppf+icp", "total_all"), P("crankshaft", "ppf+icp", "total_all")]),
    (CR, "(conrod 0.004 → 0.034 on the 15 scenes, brake disc 0.000 → 0.030, pipe 0.004 → 0.038)",
     [G("conrod", "fgr", "features", "fgr", "start"), G("conrod", "fgr", "features", "fgr", "best"), lit(15),
      G("brake_disc", "fgr", "features", "fgr", "start"), G("brake_disc", "fgr", "features", "fgr", "best"),
      G("pipe", "fgr", "features", "fgr", "start"), G("pipe", "fgr", "features", "fgr", "best")]),
    (CR, "stage 2 only on the conrod (0.034 → 0.042, d_f = 2)",
     [lit(2), G("conrod", "fgr", "optimisation", "fgr", "start"), G("conrod", "fgr", "optimisation", "fgr", "best"),
      Y("conrod", "fgr", "division_factor")]),
    (CR, "(total recall 0.000 at all 13 points)", [grid_max("crankshaft", "fgr"), unique_points("crankshaft", "fgr")]),
    (CR, "(τ_d 0.07, τ 0.9, d_f 2, 32 iterations)",
     [Y("crankshaft", "fgr", k) for k in ("voxel_size", "tuple_scale", "division_factor", "iteration_number")]),
    (CR, "0.050 (conrod), 0.012 (brake disc), 0.037 (pipe) and 0.000 (crankshaft), all instances",
     [P(p, "fgr", "total_all") for p in PARTS]),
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
    (CR, "`bench tune ppf` (56 grid points x 15 scenes) | `bench tune fgr` (13 grid points x 15 scenes) | "
         "`bench run ppf fgr` (50 scenes:",
     [same(*[unique_points(p, "ppf") for p in PARTS]), lit(15), same(*[unique_points(p, "fgr") for p in PARTS]),
      lit(15), lit(50)]),
    *[(CR, f"| {part.replace('_', ' ')} | {{}} | {{}} | {{}} | {{}} |",
       [tune_minutes(part, "ppf"), tune_minutes(part, "fgr"), run_minutes(part, RUN_VARIANTS),
        run_minutes(part, OPENCV_VARIANTS)]) for part in PARTS],
    (CR, "That is 174 minutes of estimation", [study_minutes]),
    # README.md
    ("README.md", "(`bench tune`; conrod `ppf` total recall 0.999, `fgr` 0.050)",
     [P("conrod", "ppf", "total_all"), P("conrod", "fgr", "total_all")]),
    ("README.md", "(15 of 15 such assemblies over the five runs of `results/changes/`)",
     [assemblies(RUNS, "iaod-model1", "l_support"), assemblies(RUNS, onto="l_support")]),
    # docs
    ("docs/estimators.md", "(conrod 0.913 / 0.614 / 0.651 against `ppf-opencv`'s 0.909 / 0.643 / 0.658)",
     [A("conrod", "drost", k) for k in ("total", "total_greedy", "ar_mssd")]
     + [P("conrod", "ppf-opencv", k) for k in ("total", "total_greedy", "ar_mssd")]),
    ("docs/estimators.md", "(conrod +3, brake disc +4)",
     [hundred_times_gain(A(p, "drost", "total"), A(p, "drost+ext", "total")) for p in ("conrod", "brake_disc")]),
    ("docs/estimators.md", "to 0.99 (conrod) and 0.73 (brake disc)",
     [A(p, "ppf", "ar_mssd") for p in ("conrod", "brake_disc")]),
    ("docs/estimators.md", "of the last row the recall, 0.004", [G("conrod", "fgr", "features", "fgr", "start")]),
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
    assert any(m.startswith("none:") and "quickstart" in m for m in marked["README.md"])
    assert any(m.startswith("results/ablation/") for m in marked["docs/estimators.md"])


@pytest.mark.parametrize("doc", sorted({q[0] for q in QUOTES}))
def test_quoted_figures_equal_the_files(doc):
    text = read(doc)
    errors = [e for d, quote, sources in QUOTES if d == doc for e in quote_errors(d, text, quote, sources)]
    assert not errors, "\n".join(errors)


def test_the_study_grid_lacked_only_the_crankshafts_thesis_values():
    """results/README.md: the PPF grid the study ran held every table 4.1 value but tau_d 0.04 and 30 degrees."""
    for part in PARTS:
        stage = load(f"results/{part}/tune-ppf/tune.json")["grid"]["stages"][0]["defaults"]
        missing = {(key, v) for key, values in THESIS_4_1.items() if key in stage
                   for v in values.values() if not any(same_value(v, g) for g in stage[key])}
        assert missing == {("sampling_rate", 0.04), ("cluster_rotation_deg", 30)}, (part, missing)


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
    row = "| conrod | ppf | 805 / 805 | 1.000 | 0.999 / 0.999 |"
    assert row in text
    assert table_errors(CR, text.replace(row, row.replace("0.999 / 0.999 |", "0.998 / 0.999 |", 1)))
    assert table_errors(CR, text.replace("| 30 → **45** |", "| 30 =  |"))
    assert table_errors(CR, text.replace("| - → **15** |", "| 10 → **15** |"))
    doc, quote, sources = next(q for q in QUOTES if q[1].startswith("0.00–0.05 (conrod"))
    assert not quote_errors(doc, text, quote, sources)
    assert quote_errors(doc, text.replace("pipe 0.037, crankshaft", "pipe 0.038, crankshaft"),
                        quote.replace("0.037", "0.038"), sources)
    assert not agrees("0.0017", 0.0016477707) and agrees("0.0016", 0.0016477707) and agrees("0.00165", 0.0016477)
    assert agrees("1.44e-05", 1.4421e-05) and not agrees("1.45e-05", 1.4421e-05)
    assert agrees("0", 0.0, ".3g") and not agrees("0", 0.3, ".3g")
