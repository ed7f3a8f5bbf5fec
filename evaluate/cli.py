"""The ``bench`` command: run pose estimators on binsim datasets and score them."""

import sys
from pathlib import Path

from binsim.errors import Parser, UsageError, dispatch
from binsim import parallel
from .operating_point import OperatingPoint

# Where bench writes by default: never results/, which holds the committed study (git-ignored).
RUNS = Path("runs")


def _parser():
    p = Parser(prog="bench", description="Benchmark 6D pose estimators on binsim datasets.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="run estimators on a dataset, write BOP results and a recall summary",
                       description="Run each estimator on every scene (isolated worker processes, resumable), "
                                   "write BOP CSV results, score them and print top-1/total recall. "
                                   "Without --data, runs the default benchmark of configs/bench/default.yaml, "
                                   "generating its dataset first if it is missing.")
    r.add_argument("estimators", nargs="*", metavar="ESTIMATOR", help="e.g. ppf fgr ransac (see 'bench list')")
    r.add_argument("--data", type=Path, help="binsim dataset (.h5) or BOP dataset directory (root or split folder)")
    r.add_argument("--scenes", metavar="RANGE", help="START:STOP, A-B or 3,5,8 (default all)")
    parallel.add_arguments(r, "processes (or Ray actors) per estimator, one CPU each (default: all CPUs)")
    r.add_argument("--timeout", type=float, help="seconds one scene may take (default 900)")
    r.add_argument("--out", type=Path, help="run folder (default runs/<dataset name>; results/ holds the committed "
                                            "study, which no default writes)")
    r.add_argument("--tuning-scenes", metavar="RANGE",
                   help="scenes the --params were tuned on (bench tune --scenes): reported apart from the held-out ones")
    r.add_argument("--resume", action="store_true", help="finish an interrupted run in --out")
    r.add_argument("--overwrite", action="store_true", help="discard an earlier run in --out")
    r.add_argument("--no-icp", action="store_true", help="do not also report <estimator>+icp")
    r.add_argument("--protocol", choices=["deleted", "resettled"],
                   help="single-pose estimators: deleted = the thesis' pick-and-remove, each pick's points "
                        "deleted from the frame; resettled = one pick per frame of a pick sequence (binsim "
                        "generate --steps N), the pile settled again by physics (default from the config: deleted)")
    r.add_argument("--config", type=Path, help="bench config YAML (fields of configs/bench/default.yaml)")
    r.add_argument("--params", action="append", metavar="[ESTIMATOR=]FILE.yaml",
                   help="parameter file instead of configs/estimators/<estimator>.yaml, e.g. bench tune's "
                        "best.yaml; repeat as ESTIMATOR=FILE for several estimators")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    t = sub.add_parser("tune", help="grid-search an estimator's parameters for one part on a few scenes",
                       description="Grid search in the stages of a grid file (configs/tune/<estimator>.yaml): "
                                   "every grid point x scene is a task on the worker pool of 'bench run' "
                                   "(resumable, a crash or timeout costs one task). Writes best.yaml (use it "
                                   "with 'bench run --params'), grid.csv and tune.png.")
    t.add_argument("estimator", metavar="ESTIMATOR", help="base estimator, e.g. ppf or fgr")
    t.add_argument("--data", type=Path, required=True,
                   help="binsim dataset (.h5) or BOP dataset directory (root or split folder)")
    t.add_argument("--part", help="part to tune (default: the dataset's only part)")
    t.add_argument("--scenes", metavar="RANGE", help="START:STOP, A-B or 3,5,8 (default 0:15, as the thesis)")
    t.add_argument("--grid", type=Path, help="grid file (default configs/tune/<estimator>.yaml)")
    t.add_argument("--objective", help="top1, total, greedy or ar_mssd (default: the grid file's, else total)")
    parallel.add_arguments(t, "processes (or Ray actors), one CPU each (default: all CPUs)")
    t.add_argument("--timeout", type=float, help="seconds one scene may take (default 900)")
    t.add_argument("--out", type=Path, help="output folder (default runs/<dataset name>/tune-<estimator>)")
    t.add_argument("--resume", action="store_true", help="finish an interrupted tuning in --out")
    t.add_argument("--overwrite", action="store_true", help="discard an earlier tuning in --out")
    t.add_argument("--config", type=Path, help="bench config YAML for the operating point")
    t.add_argument("--quiet", action="store_true", help="no progress bar")

    s = sub.add_parser("score", help="score a BOP results CSV (made by bench or elsewhere) against a dataset")
    s.add_argument("results", type=Path, nargs="+", metavar="RESULTS.csv",
                   help="BOP 2019 results files (scene_id,im_id,obj_id,score,R,t,time), each named "
                        "METHOD_DATASET-SPLIT.csv or METHOD.csv, one per method")
    s.add_argument("--data", type=Path, required=True,
                   help="binsim dataset (.h5) or BOP dataset directory (root or split folder)")
    s.add_argument("--scenes", metavar="RANGE",
                   help="scenes to score, START:STOP, A-B or 3,5,8 (default: the scenes each CSV's sidecar holds; "
                        "every scene of the dataset for a CSV without one)")
    s.add_argument("--tuning-scenes", metavar="RANGE",
                   help="scenes the parameters were tuned on, reported apart (default: the sidecars' record)")
    s.add_argument("--out", type=Path, help="also write summary.json (full precision) and summary.md here")
    s.add_argument("--config", type=Path, help="bench config YAML for the operating point")
    s.add_argument("--workers", type=int, help="scoring processes, one CPU each (default: the bench config's, "
                                               "else all CPUs; one for fewer than 5000 hypotheses)")
    s.add_argument("--quiet", action="store_true", help="no progress bar (there is none when stderr is not a terminal)")

    sub.add_parser("list", help="list the available estimators and change-inference methods")

    c = sub.add_parser("changes", help="change inference between frame pairs of a sequence dataset, scored",
                       description="Run change-inference methods (the IAOD report's model_1 and model_4, a "
                                   "geometric baseline) on every (before, after) pair of consecutive frames of a "
                                   "sequence dataset (binsim generate --steps N, best with --captures 2; isolated "
                                   "worker processes, resumable), score them against the change records and "
                                   "write summary.json / summary.md. See docs/changes.md.")
    c.add_argument("methods", nargs="+", metavar="METHOD", help="e.g. iaod-model1 iaod-model4 geometric")
    c.add_argument("--data", type=Path, required=True, help="sequence dataset (.h5)")
    c.add_argument("--out", type=Path, help="run folder (default runs/changes/<dataset name>)")
    c.add_argument("--captures", type=int, help="captures per state given to each method (default: what it uses)")
    parallel.add_arguments(c, "processes (or Ray actors) per method, one CPU each (default: all CPUs)")
    c.add_argument("--timeout", type=float, help="seconds one pair may take (default 900)")
    c.add_argument("--resume", action="store_true", help="finish an interrupted run in --out")
    c.add_argument("--overwrite", action="store_true", help="discard an earlier run in --out")
    c.add_argument("--quiet", action="store_true", help="no progress bar")

    rp = sub.add_parser("report", help="figures, tables and a report (Markdown + self-contained HTML) of runs",
                        description="Recall curves, error histograms, pose overlays and tables of one or more "
                                    "run folders made by 'bench run', with report.md and report.html; of "
                                    "'bench changes' folders: accuracies, accuracy against the gap and the sensor, "
                                    "match costs and an example pair's divergence matrix.")
    rp.add_argument("runs", type=Path, nargs="+", metavar="RUN", help="run folder, e.g. results/conrod")
    rp.add_argument("--out", type=Path, help="output folder (default <first RUN>/report)")
    rp.add_argument("--scenes", metavar="LIST", help="scenes to overlay, e.g. 0,5,9 (default 3 evenly spaced)")
    rp.add_argument("--formats", default="png", metavar="LIST",
                    help="figure formats from png,pdf,svg (default png; PNG is always written)")
    return p


def _default_data(cfg, quiet):
    """The default benchmark's dataset, generated like the README quickstart when missing."""
    data = Path(cfg["data"])
    if data.exists():
        return data
    from tqdm import tqdm

    from binsim.generate import generate, prepare

    g = cfg["generate"]
    print(f"{data} is missing; generating it first (binsim generate --object {g['object']} "
          f"--scenes {g['scenes']} --seed {g['seed']})", file=sys.stderr)
    resume = data.with_name(data.name + ".parts").exists()
    with tqdm(total=g["scenes"], unit="scene", disable=quiet, desc=f"generate {data.name}") as bar:
        generate(prepare([g["object"]], seed=g["seed"]), data, g["scenes"], resume=resume,
                 progress=lambda info, t: bar.update(), workers=parallel.available_cpus())
    return data


def cmd_run(args):
    from .bench import RunOptions, compact_table, dataset_name, invalid_note, load_bench_config, run_benchmark, \
        variant_names

    cfg = load_bench_config(args.config)
    parallel.check_executor(args.executor, args.workers, args.address)
    opts = RunOptions(workers=args.workers or cfg["workers"] or parallel.available_cpus(),
                      timeout=_timeout(args, cfg), executor=args.executor, address=args.address,
                      with_icp=cfg["icp"] and not args.no_icp, protocol=args.protocol or cfg["protocol"],
                      op=OperatingPoint.from_config(cfg), resume=args.resume, overwrite=args.overwrite)
    names = args.estimators or cfg["estimators"]
    variant_names(names, opts.with_icp)  # unknown names fail before any dataset is generated
    data = args.data or _default_data(cfg, args.quiet)
    out = args.out or (Path(cfg["out"]) if args.data is None else RUNS / dataset_name(data))
    progress, bars = _bars(args.quiet, "scene")
    try:
        summary = run_benchmark(names, data, out, args.scenes, args.params, progress, args.tuning_scenes, opts)
    finally:
        for bar in bars.values():
            bar.close()
    print(f"\n{data}: {len(summary['scenes'])} scenes -> {out}/\n")
    print(compact_table(summary, out / "summary.md"), end="")
    _note(invalid_note(summary))


def _note(line):
    if line:
        print(f"bench: {line}", file=sys.stderr)


def _timeout(args, cfg):
    """``--timeout``, checked like the bench config's field, else the config's."""
    from .bench import BENCH_RULES

    if args.timeout is None:
        return cfg["timeout"]
    return BENCH_RULES["timeout"].check(args.timeout, "--timeout", what="flag")


def _bars(quiet, unit):
    """A ``progress(name, result, total=None)`` callback drawing one tqdm bar per name, and the bars."""
    from tqdm import tqdm

    bars = {}

    def progress(name, result, total=None):
        if result is None:
            for bar in bars.values():
                bar.close()
            bars[name] = tqdm(desc=name, total=total, unit=unit, disable=quiet)
            return
        bars[name].update()
        bars[name].set_postfix(status=result["status"], s=f"{result['time']:.1f}")

    return progress, bars


def cmd_tune(args):
    import time

    from .bench import dataset_name, load_bench_config
    from .tune import run_tune, tune_table

    cfg = load_bench_config(args.config)
    if args.resume and args.overwrite:
        raise UsageError("--resume and --overwrite exclude each other")
    parallel.check_executor(args.executor, args.workers, args.address)
    out = args.out or RUNS / dataset_name(args.data) / f"tune-{args.estimator}"
    workers = args.workers or cfg["workers"] or parallel.available_cpus()
    progress, bars = _bars(args.quiet, "task")
    t0 = time.monotonic()
    try:
        summary = run_tune(args.estimator, args.data, out, args.part, args.scenes, args.grid, args.objective,
                           workers, _timeout(args, cfg), resume=args.resume, overwrite=args.overwrite,
                           progress=progress, executor=args.executor, address=args.address,
                           op=OperatingPoint.from_config(cfg))
    finally:
        for bar in bars.values():
            bar.close()
    n_points = sum(len(s["rows"]) for s in summary["stages"])
    print(f"\n{args.data}: {summary['part']}, {len(summary['scenes'])} scenes, {n_points} grid points, "
          f"{summary['objective']} recall, {time.monotonic() - t0:.0f} s -> {out}/\n")
    print(tune_table(summary))
    print(f"bench run {summary['estimator']} --data {args.data} --params {out / 'best.yaml'}")


def cmd_score(args):
    from tqdm import tqdm

    from .bench import compact_table, invalid_note, load_bench_config, score_results, write_summary

    cfg = load_bench_config(args.config)
    parallel.check_executor("local", args.workers)
    csvs = {}
    for path in args.results:
        method = path.stem.split("_")[0]  # BOP: METHOD_DATASET-SPLIT.csv
        if method in csvs:
            raise UsageError(f"results: {csvs[method]} and {path} both name method {method!r} "
                             "(the part before the first '_'); score them in separate calls")
        csvs[method] = path
    bars = []  # made when scoring starts, so that a refused file prints no bar

    def progress(n, total):
        if not bars:
            bars.append(tqdm(total=total, unit="scene", desc="score", disable=True if args.quiet else None))
        bars[0].update(n)

    try:
        summary = score_results(args.data, csvs, OperatingPoint.from_config(cfg), args.scenes,
                                args.workers or cfg["workers"] or parallel.available_cpus(), progress=progress,
                                tuning_scenes=args.tuning_scenes)
    finally:
        for bar in bars:
            bar.close()
    for method, what in summary["scored"].items():
        print(f"{method}: scored scenes {what['scenes']} of {args.data} ({what['why']}); rows for scenes "
              f"{what['with_rows']}; ground truth {summary['ground_truth'][:12]}")
    print()
    if args.out:
        write_summary(args.out, summary)
    print(compact_table(summary, args.out / "summary.md" if args.out else None), end="")
    _note(invalid_note(summary))


def cmd_list(args):
    from . import estimators

    from . import changes

    print("pose estimators (bench run):")
    for name in estimators.available(plugins=True):
        s = estimators.spec(name)
        print(f"  {name:<16} {'multi-pose' if s.multi_pose else 'single-pose'}  {s.entry_point}")
    print("change-inference methods (bench changes):")
    for name in changes.available():
        s = changes.spec(name)
        print(f"  {name:<16} {s.captures} capture(s) per state  {s.entry_point}")


def cmd_report(args):
    from .change_report import is_change_run, make_change_report
    from .report import make_report

    kinds = {is_change_run(r) for r in args.runs}
    if kinds == {True}:  # bench changes folders
        written = make_change_report(args.runs, args.out)
    elif len(kinds) > 1:
        raise UsageError("bench report: give either bench run folders or bench changes folders, not both")
    else:
        written = make_report(args.runs, args.out, args.scenes, args.formats)
    for path in written.values():
        print(path)


def cmd_changes(args):
    from .bench import dataset_name, load_bench_config
    from .change_bench import run_changes, summary_table

    cfg = load_bench_config(None)
    if args.resume and args.overwrite:
        raise UsageError("--resume and --overwrite exclude each other")
    if args.captures is not None and args.captures < 1:
        raise UsageError(f"--captures {args.captures}: must be >= 1")
    parallel.check_executor(args.executor, args.workers, args.address)
    out = args.out or RUNS / "changes" / dataset_name(args.data)
    workers = args.workers or cfg["workers"] or parallel.available_cpus()
    progress, bars = _bars(args.quiet, "pair")
    try:
        summary = run_changes(args.methods, args.data, out, workers, _timeout(args, cfg), resume=args.resume,
                              overwrite=args.overwrite, captures=args.captures, progress=progress,
                              executor=args.executor, address=args.address)
    finally:
        for bar in bars.values():
            bar.close()
    print(summary_table(summary))
    print(f"wrote {out}/summary.json, summary.md and <method>.results.jsonl")


COMMANDS = {"run": cmd_run, "tune": cmd_tune, "score": cmd_score, "list": cmd_list, "report": cmd_report,
            "changes": cmd_changes}


def main(argv=None):
    return dispatch("bench", _parser(), COMMANDS, argv)

if __name__ == "__main__":
    sys.exit(main())
