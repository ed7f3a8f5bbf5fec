"""The README quickstart's commands, small, in a clean clone: no default output writes a tracked file."""

import shutil
import subprocess
from pathlib import Path

import pytest

from binsim.cli import main as binsim_main
from conftest import TINY_CAMERA
from evaluate.cli import main as bench_main

ROOT = Path(__file__).resolve().parents[1]


def _git(*args, cwd):
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs a git checkout")
def test_quickstart_leaves_git_status_clean(tmp_path, monkeypatch):
    clone = tmp_path / "clone"
    _git("clone", "--quiet", "--no-hardlinks", str(ROOT), str(clone), cwd=tmp_path)
    assert _git("status", "--porcelain", cwd=clone) == ""
    monkeypatch.chdir(clone)
    sets = [a for s in [*TINY_CAMERA, "count=[2, 2]"] for a in ("--set", s)]
    # ./dev.sh demo, then ./dev.sh bench run ppf fgr (its default dataset and run folder), small.
    assert binsim_main(["generate", "--object", "conrod", "--scenes", "2", *sets, "--workers", "1"]) == 0
    assert bench_main(["run", "ppf", "--scenes", "0:1", "--no-icp", "--workers", "1", "--quiet"]) == 0
    assert bench_main(["run", "ppf", "--data", "datasets/conrod.h5", "--scenes", "0:1", "--no-icp",
                       "--workers", "1", "--quiet", "--overwrite"]) == 0
    assert (clone / "runs" / "conrod" / "summary.json").is_file()
    assert _git("status", "--porcelain", "--untracked-files=all", cwd=clone) == ""
