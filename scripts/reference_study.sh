#!/usr/bin/env bash
# The thesis study reproduced (Lef 2019, chapter 4): four parts, 50 scenes each at the thesis' maximum
# counts; binsim's PPF and FGR tuned by grid search on scenes 0-14 (bench tune, the default grids of
# configs/tune/), then binsim's PPF, OpenCV's PPF (the baseline, untuned) and FGR, each with and without
# ICP, evaluated on all 50 scenes with the tuned parameters; then one report.
# Resumable: rerun after an interruption and it carries on (finished datasets, grid points and scenes
# are kept). Durations on 2 cores, measured: results/README.md ("How long it takes").
# Usage: ./dev.sh study (STUDY_PARTS="conrod pipe" ./dev.sh study for some parts); ./dev.sh study --check
# regenerates the scenes and re-scores the committed CSVs against them (scripts/study_check.py).
set -euo pipefail
cd "$(dirname "$0")/.."
PARTS="${STUDY_PARTS:-conrod brake_disc pipe crankshaft}"
for part in $PARTS; do
    data="datasets/$part.h5"
    if [ ! -f "$data" ]; then
        resume=""; [ -d "$data.parts" ] && resume="--resume"
        binsim generate --object "$part" --scenes 50 --seed 0 --out "$data" $resume
    fi
    for est in ppf fgr; do
        bench tune "$est" --data "$data" --scenes 0:15 --workers 2 --out "results/$part/tune-$est" --resume
    done
    bench run ppf ppf-opencv fgr --data "$data" --out "results/$part" --workers 2 --resume --tuning-scenes 0:15 \
        --params "ppf=results/$part/tune-ppf/best.yaml" --params "fgr=results/$part/tune-fgr/best.yaml"
    # The code the figures were made with (dirty: uncommitted changes were in the tree).
    printf '{"commit": "%s", "dirty": %s, "finished": "%s"}\n' "$(git rev-parse HEAD)" \
        "$([ -z "$(git status --porcelain -- binsim evaluate configs cad)" ] && echo false || echo true)" \
        "$(date -u +%Y-%m-%dT%H:%M:%SZ)" > "results/$part/study.json"
done
# One overlay scene per part keeps the committed report small. The report covers the parts this study
# made (a study.json beside their results), so re-running some parts keeps the others in it.
bench report $(for part in conrod brake_disc pipe crankshaft; do
    [ -f "results/$part/study.json" ] && echo "results/$part"; done) --out results/report --scenes 24
