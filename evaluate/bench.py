"""The benchmark job: run estimators on a dataset, write BOP results, score, summarise."""

import json
from pathlib import Path

import numpy as np

from binsim import dataset as ds_mod
from binsim.bop_read import locate
from binsim.bop_write import bop_name, vsd_delta
from binsim.schema import Number, check_keys, invalid, load_yaml
from binsim.errors import UsageError
from binsim import parallel
from binsim.paths import CONFIG_DIR

from . import estimators as est_mod
from . import operating_point, results, runner
from .operating_point import OperatingPoint
from .recall import bop19_scores
from .score import object_tables, scene_records, summarize
from .vsd import VSD_DELTA

DEFAULT_BENCH = CONFIG_DIR / "bench" / "default.yaml"
_VERSIONS = ("binsim", "numpy", "scipy", "open3d", "opencv-contrib-python-headless", "h5py")


# How single-pose estimators are asked (evaluate.protocols).
PROTOCOLS = ("deleted", "resettled")
# Bench config field -> allowed numbers; the operating point's fields are checked by its own rules.
BENCH_RULES = {
    "workers": Number(min=1, integer=True, null="all CPUs"),
    "timeout": Number(min=0, min_open=True, unit="s"),  # also checks --timeout
    **operating_point.RULES,
}

# How a scene's answer is counted in a summary: "no pose" is an answer without a single pose.
SCENE_STATUSES = ("ok", "no pose", "error", "timeout")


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


def dataset_sha256(path):
    """SHA-256 of a dataset: the .h5 file's bytes, or what a BOP directory's reader reads (paths and bytes)."""
    with ds_mod.open(path) as data:
        return data.sha256()


def dataset_name(path):
    """A dataset's name in file names: the .h5 file's stem, or a BOP dataset's root folder name."""
    if Path(path).is_dir():
        return locate(path)[0].name
    return Path(path).stem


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


def make_job(base, data_path, objects, with_icp, params_file=None, protocol="deleted"):
    """The plain-data description of an estimator run that a worker process needs."""
    params = {o: est_mod.estimator_params(base, o, params_file) for o in objects}
    variant = {o: est_mod.estimator_params(base + est_mod.ICP_SUFFIX, o, params_file) for o in objects}
    job = {"data": str(data_path), "estimator": base, "params": params, "with_icp": with_icp}
    if protocol != "deleted" and not est_mod.spec(base).multi_pose:  # jobs of earlier runs stay equal on resume
        job["protocol"] = protocol
    if est_mod.spec(base).icp_param:  # the +icp variant is an estimator of its own
        return {**job, "icp_params": variant}
    return {**job, "icp": {o: {k: v for k, v in p.items() if k.startswith("icp_")} for o, p in variant.items()}}


def _csv_name(variant, data_path):
    """BOP's results file name, ``METHOD_DATASET-SPLIT.csv``, as bop_toolkit parses it back.

    DATASET is the dataset's name without ``_`` and ``-`` (:func:`binsim.bop_write.bop_name`), the
    name ``binsim export-bop`` registers an export under; SPLIT a BOP dataset's split (``test`` for
    a .h5 file). METHOD holds no underscore.
    """
    split = locate(data_path)[1].name.replace("_", "-") if Path(data_path).is_dir() else "test"
    return f"{variant.replace('+', '-').replace('_', '-')}_{bop_name(dataset_name(data_path))}-{split}.csv"


def run_benchmark(names, data_path, out_dir, scenes=None, workers=1, timeout=None, resume=False,
                  overwrite=False, with_icp=True, op=OperatingPoint(), progress=None, executor="local",
                  address=None, params_files=None, protocol="deleted"):
    """Run, write and score estimators on a dataset.

    Parameters
    ----------
    names : list of str
        Estimator names (``ppf``, ``fgr``, ``ppf+icp``, plugins).
    data_path : path
        binsim dataset (.h5) or BOP dataset directory (:func:`binsim.dataset.open`).
    out_dir : path
        Run folder for results CSVs, sidecars, progress and summary.
    scenes : str or None
        Scene selection (:func:`parse_scenes`).
    workers : int
        Worker processes per estimator.
    timeout : float or None
        Seconds per scene.
    resume, overwrite : bool
        Continue a run in ``out_dir`` / discard it.
    with_icp : bool
        Also report every estimator refined by ICP.
    op : OperatingPoint
        Where scoring counts a pose correct.
    progress : callable or None
        ``progress(base, result)`` per scene, and ``progress(base, None, n_todo)`` when a base starts.
    executor : {"local", "ray"}
        Worker processes on this machine, or Ray actors.
    address : str or None
        Ray cluster address; None starts a local Ray instance with ``workers`` CPUs.
    params_files : list of str or None
        ``ESTIMATOR=FILE`` (or ``FILE`` with one estimator): parameter files used instead of
        ``configs/estimators/<base>.yaml`` (:func:`parse_params_files`).
    protocol : {"deleted", "resettled"}
        How single-pose estimators are asked (:mod:`evaluate.protocols`): the thesis'
        pick-and-remove on each frame's deleted points, or one pick per frame.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    if protocol not in PROTOCOLS:
        raise UsageError(f"protocol {protocol!r}: must be one of {', '.join(PROTOCOLS)}")
    out_dir = Path(out_dir)
    bases, variants = variant_names(names, with_icp)
    params_files = parse_params_files(params_files, bases)
    with ds_mod.open(data_path) as data:
        objects, n = dict(data.objects), len(data)
        ids, images = results.dataset_ids(data)
    indices = parse_scenes(scenes, n)
    # Parameter files are read and every variant made here, so bad parameters fail before the run folder exists.
    jobs = {base: make_job(base, data_path, objects, with_icp, params_files.get(base), protocol) for base in bases}
    made = {v: {o: est_mod.make(v, **est_mod.estimator_params(v, o, params_files.get(est_mod.parse_name(v)[0])))
                .get_params() for o in objects} for v in variants}
    runner.open_run_folder(out_dir, resume, overwrite)
    sha = dataset_sha256(data_path)
    run_meta = {}
    with parallel.session(executor, workers, address):
        for base, job in jobs.items():
            runner.record_job(out_dir / f"{base}.job.json", job, sha, resume)
            if progress:
                todo = set(indices) - {i for _, i in runner.read_progress(out_dir / f"{base}.progress.jsonl")}
                progress(base, None, len(todo))
            found, fit_time = runner.run(job, indices, out_dir / f"{base}.progress.jsonl", workers, timeout,
                                         on_result=(lambda r, b=base: progress(b, r)) if progress else None,
                                         executor=executor)
            run_meta[base] = {"results": found, "fit_time": fit_time}

        vers = ds_mod.package_versions(_VERSIONS)
        csvs, figures = {}, {}
        for v in variants:
            base, icp = est_mod.parse_name(v)
            found = run_meta[base]["results"]
            key, tkey = ("icp_hyps", "icp_time") if icp else ("hyps", "time")
            csv = csvs[v] = out_dir / _csv_name(v, data_path)
            rows = [{"scene_id": images[i][0], "im_id": images[i][1], "obj_id": ids[o], "score": s,
                     "T": np.array(T), "time": found[i][tkey]} for i in indices for o, T, s in found[i][key]]
            results.write_bop_csv(csv, rows)
            params_file = params_files.get(base)
            results.write_json(csv.with_suffix(".json"), {
                "estimator": v, "params": made[v], "params_file": None if params_file is None else str(params_file),
                "dataset": str(data_path), "dataset_sha256": sha,
                "obj_ids": ids, "image_ids": {i: images[i] for i in indices}, "versions": vers,
                "fit_time": run_meta[base]["fit_time"] or _earlier_fit_time(csv.with_suffix(".json")),
                "multi_pose": est_mod.spec(base).multi_pose, "protocol": jobs[base].get("protocol", "deleted"),
                "scenes": {i: {"status": found[i]["status"], "time": found[i][tkey],
                               **({"error": found[i]["error"]} if "error" in found[i] else {}),
                               **({"misses": found[i]["misses"]} if found[i].get("misses") else {})}
                           for i in indices}})
            # A scene answered without a single pose is not "ok": a single-pose estimator that never
            # finds its part would otherwise look healthy.
            statuses = ["no pose" if found[i]["status"] == "ok" and not found[i][key] else found[i]["status"]
                        for i in indices]
            figures[v] = {"seconds_per_scene": float(np.mean([found[i][tkey] for i in indices])),
                          "scenes": {s: statuses.count(s) for s in SCENE_STATUSES}}
            if not est_mod.spec(base).multi_pose:
                figures[v]["misses"] = {o: sum(found[i].get("misses", {}).get(o, 0) for i in indices)
                                        for o in objects}

        summary = score_results(data_path, csvs, op, indices, workers, executor)
    for v in variants:
        summary["variants"][v].update(figures[v])
    summary.update(dataset=str(data_path), dataset_sha256=sha, scenes=indices, versions=vers, protocol=protocol)
    write_summary(out_dir, summary)
    return summary


def _earlier_fit_time(sidecar):
    """The fit times an earlier session of a resumed run recorded: a resume with nothing left to do fits nothing."""
    try:
        return json.loads(Path(sidecar).read_text()).get("fit_time", {})
    except (OSError, ValueError, AttributeError):
        return {}


def score_results(data_path, csvs, op=OperatingPoint(), scenes=None, workers=1, executor="local", progress=None):
    """Score BOP results CSVs against a dataset: how ``bench run`` and ``bench score`` both score.

    Parameters
    ----------
    data_path : path
        The dataset the rows' ``scene_id``/``im_id``/``obj_id`` refer to.
    csvs : dict
        ``{variant: path of its BOP CSV}``.
    op : OperatingPoint
    scenes : list of int or None
        Scene indices scored (default all); a scene without rows has no estimates.
    workers, executor, progress
        See :func:`score_variants`.

    Returns
    -------
    dict
        :func:`score_variants`' summary.
    """
    with ds_mod.open(data_path) as data:
        # BOP CSV rows name images and objects by the dataset's ids, whoever wrote them.
        ids, images = results.dataset_ids(data)
    index = {image: i for i, image in enumerate(images)}
    scenes = range(len(images)) if scenes is None else scenes
    per_variant = {}
    for v, path in csvs.items():
        hyps = results.read_hypotheses(path, ids, index)
        per_variant[v] = {i: hyps.get(i, []) for i in scenes}
    return score_variants(data_path, per_variant, op, workers, executor, progress)


def _score_chunk(job, task):
    """Records of the scenes of a task for every variant: ``{index: {variant: records}}`` (a worker task).

    ``task`` is ``(scene indices, {variant: {index: hypotheses}})``: a task carries its own scenes'
    hypotheses, so no worker holds a whole large results file.
    """
    data_path, op, delta = job
    chunk, per_variant = task
    with ds_mod.open(data_path) as data:
        tables = object_tables(data.objects, op)
        return {i: {v: scene_records(data[i], hyps[i], tables, op, delta) for v, hyps in per_variant.items()}
                for i in chunk}


# Scoring tasks per run (scenes permitting): each reports progress when done, and each opens the
# dataset and builds the object tables again (milliseconds for a .h5 file).
_SCORE_TASKS = 20
# Below this many hypotheses one process scores faster than starting local workers (seconds of imports each).
_PARALLEL_MIN_HYPOTHESES = 5000


def score_variants(data_path, per_variant, op=OperatingPoint(), workers=1, executor="local", progress=None):
    """Score estimates of several variants against a dataset, loading each scene once.

    Parameters
    ----------
    per_variant : dict
        ``{variant: {scene index: [(object, T_camera_object (4, 4) m, score)]}}``.
    op : OperatingPoint
    workers : int
        Parallel scoring tasks (chunks of scenes); local workers only from
        ``_PARALLEL_MIN_HYPOTHESES`` hypotheses on (fewer score faster in this process).
    executor : {"local", "ray"}
        See :func:`binsim.parallel.imap_unordered`.
    progress : callable or None
        ``progress(n, total)`` after each task, ``n`` the scenes it scored, ``total`` all scenes.

    Returns
    -------
    dict
        ``{"operating_point": ..., "vsd_delta_mm": ..., "variants": {variant: {"objects": summarize(...),
        "bop19": ...}}}``, ``bop19`` the BOP 2019 scores over all objects
        (:func:`evaluate.recall.bop19_scores`), as bop_toolkit pools them; ``vsd_delta_mm`` VSD's
        tolerance, bop_toolkit's for the dataset's name (:func:`binsim.bop_write.vsd_delta`).
    """
    indices = sorted(set().union(*[set(h) for h in per_variant.values()])) if per_variant else []
    if executor == "local" and sum(len(h) for hyps in per_variant.values() for h in hyps.values()) < \
            _PARALLEL_MIN_HYPOTHESES:
        workers = 1
    # At least a few chunks per worker balance uneven scenes.
    n_chunks = max(4 * workers, _SCORE_TASKS)
    chunks = [list(c) for c in np.array_split(indices, max(1, min(len(indices), n_chunks))) if len(c)]
    tasks = [(c, {v: {i: hyps.get(i, []) for i in c} for v, hyps in per_variant.items()}) for c in chunks]
    by_scene = {}
    delta = vsd_delta(dataset_name(data_path))  # bop_toolkit's for the dataset's name: 5 mm for ITODD
    for (chunk, _), part in parallel.imap_unordered(_score_chunk, (data_path, op, delta), tasks, workers, executor):
        by_scene.update(part)
        if progress:
            progress(len(chunk), len(indices))
    records = {v: [r for i in indices for r in by_scene[i][v]] for v in per_variant}
    return {"operating_point": op.as_dict(), "vsd_delta_mm": delta,
            "variants": {v: {"objects": summarize(recs, op), "bop19": bop19_scores(recs, op)}
                         for v, recs in records.items()}}


def summary_table(summary):
    """The summary as a Markdown table: one row per variant and object, both assignments and denominators."""
    op = summary["operating_point"]
    head = ("| estimator | part | top-1 recall | total recall, Hungarian | total recall, greedy "
            "| total Hungarian, all instances | total greedy, all instances | AR_MSSD | AR_MSPD | AR_VSD | AR "
            "| median te mm | median re ° | s/scene | misses | picks correct | invalid | scenes ok/no pose/err/timeout |\n"
            + "|---" * 18 + "|")
    rows, nan = [], float("nan")  # summaries written before the all-instance figures lack them
    for v, s in summary["variants"].items():
        sc = s.get("scenes", {})
        for o, r in s["objects"].items():
            # Picks are what single-pose estimators make (they have misses); summaries before precision lack it.
            picks = f"{r['precision']:.3f}" if "misses" in s and "precision" in r else "-"
            rows.append(f"| {v} | {o} | {r['top1']:.3f} | {r['total']:.3f} | {r['total_greedy']:.3f} | "
                        f"{r.get('total_all', nan):.3f} | {r.get('total_greedy_all', nan):.3f} | "
                        f"{r['ar_mssd']:.3f} | {r.get('ar_mspd', nan):.3f} | {r.get('ar_vsd', nan):.3f} | "
                        f"{r.get('ar', nan):.3f} | {r['median_te']:.1f} | {r['median_re']:.1f} | "
                        f"{s.get('seconds_per_scene', nan):.2f} | {s.get('misses', {}).get(o, '-')} | {picks} | "
                        f"{r.get('invalid', '-')} | "
                        f"{'/'.join(str(sc.get(k, '-')) for k in SCENE_STATUSES)} |")
    counted = "; ".join(f"{o} {r['instances']} of {r.get('instances_all', '?')}"
                        for o, r in next(iter(summary["variants"].values()), {"objects": {}})["objects"].items())
    note = (f"\nCorrect: te < {op['tau_trans_mm']:g} mm and re < {op['tau_rot_deg']:g}° (symmetry-aware). "
            f"Total recall over the instances with visib_fract ≥ {op['min_visib']:g} ({counted}), and over "
            "all instances (the thesis' denominator). Hungarian: the thesis' assignment of poses to "
            "instances (minimum total cost); greedy: BOP's, by decreasing score. Misses: pick-and-remove "
            "calls that returned no pose (single-pose estimators); picks correct: the share of their poses "
            "that are correct for the instance assigned. Invalid: hypotheses set aside, not scored "
            "(NaN, not a rotation, or an unreadable results row). AR_*: BOP 2019's average recalls "
            "(bop_toolkit's eval_bop19_pose: MSSD and MSPD on the mesh vertices, VSD with delta "
            f"{summary.get('vsd_delta_mm', VSD_DELTA):g} mm), "
            "AR their mean.\n")
    pooled = [f"{v} AR {s['bop19']['ar']:.3f} (VSD {s['bop19']['ar_vsd']:.3f}, MSSD {s['bop19']['ar_mssd']:.3f}, "
              f"MSPD {s['bop19']['ar_mspd']:.3f})" for v, s in summary["variants"].items() if "bop19" in s]
    if pooled and len(next(iter(summary["variants"].values()))["objects"]) > 1:
        note += "BOP 2019 over all parts, as bop_toolkit pools them: " + "; ".join(pooled) + ".\n"
    return "\n".join([head, *rows]) + "\n" + note


def invalid_note(summary):
    """One line counting the invalid hypotheses of a summary per variant, or None when there are none."""
    counts = {v: sum(r.get("invalid", 0) for r in s["objects"].values()) for v, s in summary["variants"].items()}
    bad = ", ".join(f"{v} {n}" for v, n in counts.items() if n)
    return f"invalid hypotheses set aside, not scored (NaN, not a rotation, unreadable row): {bad}" if bad else None


def write_summary(out_dir, summary):
    """``summary.json`` (curves included) and ``summary.md`` (the table)."""
    results.write_json(Path(out_dir) / "summary.json", summary)
    results.atomic_write_text(Path(out_dir) / "summary.md", summary_table(summary))
