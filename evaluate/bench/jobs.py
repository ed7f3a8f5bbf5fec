"""The benchmark job: estimators run on a dataset's scenes, their results written, scored and summarised."""

import dataclasses
from pathlib import Path

from binsim import dataset as ds_mod
from binsim import parallel

from .. import estimators as est_mod
from .. import runner
from .dataref import DatasetRef
from .options import RunOptions, parse_params_files, parse_scenes, variant_names
from .scoring import score_results
from .summary import write_summary
from .writing import write_variant

_VERSIONS = ("binsim", "numpy", "scipy", "open3d", "opencv-contrib-python-headless", "h5py")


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


def run_benchmark(names, data_path, out_dir, scenes=None, params_files=None, progress=None, tuning_scenes=None,
                  options=None, **option_fields):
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
        Scene selection (:func:`evaluate.bench.options.parse_scenes`).
    params_files : list of str or None
        ``ESTIMATOR=FILE`` (or ``FILE`` with one estimator): parameter files used instead of
        ``configs/estimators/<base>.yaml`` (:func:`evaluate.bench.options.parse_params_files`).
    progress : callable or None
        ``progress(base, result)`` per scene, and ``progress(base, None, n_todo)`` when a base starts.
    tuning_scenes : str or None
        The scenes the parameters were tuned on (``bench tune --scenes``): the summary reports
        them and the held-out scenes apart.
    options : RunOptions, optional
    **option_fields
        :class:`evaluate.bench.options.RunOptions` fields, instead of or over ``options``.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    opts = dataclasses.replace(options or RunOptions(), **option_fields)
    out_dir = Path(out_dir)
    bases, variants = variant_names(names, opts.with_icp)
    params_files = parse_params_files(params_files, bases)
    ref = DatasetRef.open(data_path)
    indices = parse_scenes(scenes, len(ref))
    tuned = parse_scenes(tuning_scenes, len(ref)) if tuning_scenes is not None else None
    # Parameter files are read and every variant made here, so bad parameters fail before the run folder exists.
    jobs = {base: make_job(base, data_path, ref.objects, opts.with_icp, params_files.get(base), opts.protocol)
            for base in bases}
    made = {v: {o: est_mod.make(v, **est_mod.estimator_params(v, o, params_files.get(est_mod.parse_name(v)[0])))
                .get_params() for o in ref.objects} for v in variants}
    runner.open_run_folder(out_dir, opts.resume, opts.overwrite)
    versions = ds_mod.package_versions(_VERSIONS)
    with parallel.session(opts.executor, opts.workers, opts.address):
        found = {base: _run_base(base, job, indices, out_dir, ref, opts, progress) for base, job in jobs.items()}
        csvs, figures = {}, {}
        for v in variants:
            base = est_mod.parse_name(v)[0]
            meta = {"params": made[v], "params_file": None if base not in params_files else str(params_files[base]),
                    "versions": versions, "fit_time": found[base][1], "multi_pose": est_mod.spec(base).multi_pose,
                    "protocol": jobs[base].get("protocol", "deleted"), "tuning_scenes": tuned}
            csvs[v], figures[v] = write_variant(out_dir, ref, v, found[base][0], indices, meta)
        summary = score_results(ref, csvs, opts.op, workers=opts.workers, executor=opts.executor)
    for v in variants:
        summary["variants"][v].update(figures[v])
    summary.update(protocol=opts.protocol, versions=versions)
    write_summary(out_dir, summary)
    return summary


def _run_base(base, job, indices, out_dir, ref, opts, progress):
    """One base estimator on the run's scenes through the worker pool: ``({index: result}, fit times)``."""
    runner.record_job(out_dir / f"{base}.job.json", job, ref.sha256, opts.resume)
    progress_file = out_dir / f"{base}.progress.jsonl"
    if progress:
        todo = set(indices) - {i for _, i in runner.read_progress(progress_file)}
        progress(base, None, len(todo))
    return runner.run(job, indices, progress_file, opts.workers, opts.timeout,
                      on_result=(lambda r: progress(base, r)) if progress else None, executor=opts.executor)

