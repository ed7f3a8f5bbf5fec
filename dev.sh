#!/usr/bin/env bash
# One entry point for users and CI: sets everything up (idempotent, quick when done), then runs.
#   ./dev.sh setup                      virtualenv + pip install + system library check
#   ./dev.sh demo                       setup, then: binsim generate --object conrod --scenes 50
#   ./dev.sh test [pytest args]         setup, then the test suite
#   ./dev.sh study                      setup, then the thesis study into results/ (long, resumable)
#   ./dev.sh study --check [ARGS]       setup, then regenerate the study's scenes and re-score its committed CSVs
#   ./dev.sh binsim|bench ARGS...       setup, then the named command
set -euo pipefail
cd "$(dirname "$0")"
VENV="${BINSIM_VENV:-.venv}"
PY="${PYTHON:-python3}"

need_libusb() {
    # open3d links against libusb-1.0 but does not ship it.
    # grep reads to the end: with -q it may exit first, ldconfig dies of SIGPIPE and pipefail
    # failed the check (2 runs in 50), so set-up ran apt-get for a library already there.
    if ldconfig -p 2>/dev/null | grep 'libusb-1\.0\.so\.0' >/dev/null; then return 0; fi
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "installing libusb-1.0-0 (needed by open3d) ..." >&2
        DEBIAN_FRONTEND=noninteractive apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
    else
        echo "open3d needs the system library libusb-1.0; run: sudo apt-get install -y libusb-1.0-0" >&2
        exit 1
    fi
}

setup() {
    need_libusb
    [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
    # Reinstall only when the dependency list or the pinned versions changed.
    stamp="$VENV/.binsim-installed"
    want="$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)"
    if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
        "$VENV/bin/python" -m pip install -q --upgrade pip
        # The tested versions: a new release of a dependency changed the shipped CAD and the golden piles.
        "$VENV/bin/python" -m pip install -q -c constraints.txt -e ".[test,plots,estimators,ray]"
        echo "$want" > "$stamp"
    fi
}

cmd="${1:-setup}"; [ $# -gt 0 ] && shift
case "$cmd" in
    setup) setup ;;
    demo)  setup; exec "$VENV/bin/binsim" generate --object conrod --scenes 50 "$@" ;;
    test)  setup; exec "$VENV/bin/python" -m pytest "$@" ;;
    study) setup
           # --check: regenerate the study's scenes and re-score its committed CSVs (scripts/study_check.py).
           if [ "${1:-}" = --check ]; then shift; exec "$VENV/bin/python" scripts/study_check.py "$@"; fi
           PATH="$PWD/$VENV/bin:$PATH" exec scripts/reference_study.sh ;;
    binsim|bench) setup; exec "$VENV/bin/$cmd" "$@" ;;
    *) echo "usage: ./dev.sh setup|demo|test|study|binsim|bench [ARGS...]" >&2; exit 2 ;;
esac
