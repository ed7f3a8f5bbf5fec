"""Check the committed study against the repository: regenerate its scenes, re-score its CSVs, compare.

For each part, the study's dataset is generated again (``binsim generate --object PART --seed 0``,
as scripts/reference_study.sh makes it; scene i depends only on the seed and i, so the first
scenes need not wait for all 50), and every committed results CSV of ``results/PART/`` is
scored against it by ``bench score``'s path, which refuses other piles. The per-scene counts
(instances, correct ones, top-1, BOP matches) must equal those the committed ``summary.json``
holds; over all of a run's scenes the pooled figures must equal too. Exit 0 when everything
checked is equal, 1 otherwise.

Usage: ``./dev.sh study --check [--parts conrod] [--scenes 0:2]`` (default: every part, every scene).
"""

import argparse
import json
import sys
import tempfile
from pathlib import Path

from binsim.errors import UsageError
from binsim.generate import generate, prepare
from evaluate.bench import load_bench_config, parse_scenes, score_results
from evaluate.operating_point import OperatingPoint
from evaluate.runs import load_run

PARTS = ("conrod", "brake_disc", "pipe", "crankshaft")
POOLED = ("top1", "total", "total_greedy", "ar_vsd", "ar_mssd", "ar_mspd", "ar")


def check_part(part, results_dir, scenes, workdir):
    """Lines describing each variant's check, and whether all were equal."""
    run = load_run(results_dir / part)
    wanted = parse_scenes(scenes, len(run.summary["scenes"]))
    data = Path(workdir) / f"{part}.h5"
    if not data.exists():
        generate(prepare([part], seed=0), data, max(wanted) + 1)
    op = OperatingPoint.from_config(load_bench_config(None))
    lines, ok = [], True
    for variant, csv in run.csvs.items():
        try:
            mine = score_results(data, {variant: csv}, op, scenes=wanted)["variants"][variant]
        except UsageError as e:
            lines.append(f"{part} {variant}: REFUSED: {e}")
            ok = False
            continue
        theirs = run.summary["variants"][variant]
        if "per_scene" not in theirs:
            lines.append(f"{part} {variant}: the committed summary predates per-scene counts: cannot compare")
            ok = False
            continue
        bad = [i for i in wanted if mine["per_scene"][str(i)] != theirs["per_scene"].get(str(i))]
        if len(wanted) == len(run.summary["scenes"]):
            bad += [k for k in POOLED for o in theirs["objects"] if mine["objects"][o][k] != theirs["objects"][o][k]]
        ok &= not bad
        lines.append(f"{part} {variant}: {len(wanted)} scenes " + ("equal" if not bad else f"DIFFER: {bad[:5]}"))
    return lines, ok


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", nargs="+", default=list(PARTS), choices=PARTS)
    ap.add_argument("--scenes", help="START:STOP, A-B or 3,5,8 (default: every scene of each run)")
    ap.add_argument("--results", type=Path, default=Path("results"))
    args = ap.parse_args(argv)
    ok = True
    with tempfile.TemporaryDirectory(prefix="binsim-study-check-") as work:
        for part in args.parts:
            lines, good = check_part(part, args.results, args.scenes, work)
            print("\n".join(lines), flush=True)
            ok &= good
    print("study check: " + ("equal" if ok else "NOT equal"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
