"""The wheel works on its own: built, installed into a fresh virtual environment, run outside the repository."""

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import h5py
import pytest

from conftest import TINY_CAMERA

REPO = Path(__file__).resolve().parents[1]
# The estimator reads its parameters per part from the packaged configs/estimators/.
ESTIMATOR = "ppf"
# What the build reads; copied so that the build's own files (build/, *.egg-info) stay out of the checkout.
SOURCES = ["pyproject.toml", "README.md", "LICENSE", "binsim", "evaluate", "cad", "configs"]


def _run(args, cwd, env):
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{args} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.mark.install
def test_wheel_installed_outside_the_repository_finds_its_parts_and_configs(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy(REPO / name, src / name)
    pip = [sys.executable, "-m", "pip", "--no-input", "--disable-pip-version-check"]
    _run([*pip, "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index", str(src), "-w",
          str(tmp_path / "dist")], tmp_path, os.environ)
    (wheel,) = (tmp_path / "dist").glob("binsim-*.whl")

    # A fresh environment holding only the wheel; the dependencies (open3d, pybullet, ...) come from
    # this interpreter's site-packages through a .pth line, which adds the folder but runs none of its
    # .pth files, so the checkout's editable install stays invisible there.
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, os.environ)
    python = venv / "bin" / "python"
    _run([*pip, "--python", str(python), "install", "-q", "--no-deps", "--no-index", str(wheel)],
         tmp_path, os.environ)
    site = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path,
                os.environ).strip()
    Path(site, "binsim-test-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(PATH=f"{venv / 'bin'}{os.pathsep}{env['PATH']}", XDG_CACHE_HOME=str(tmp_path / "cache"))
    where = _run([python, "-c", "import binsim, evaluate, binsim.paths as p; "
                  "print(binsim.__file__, evaluate.__file__, p.CAD_DIR, p.CONFIG_DIR, sep='\\n')"], work, env)
    for line in where.split():
        assert Path(line).is_relative_to(venv) and not Path(line).is_relative_to(REPO), line

    listed = _run(["binsim", "objects"], work, env)
    assert all(name in listed for name in ("brake_disc", "conrod", "crankshaft", "pipe"))
    sets = [x for s in [*TINY_CAMERA, "count=[3, 3]"] for x in ("--set", s)]
    _run(["binsim", "generate", "--object", "conrod", "--scenes", "1", *sets, "--workers", "1", "--quiet"],
         work, env)
    with h5py.File(work / "datasets" / "conrod.h5", "r") as f:
        assert len(f["scenes"]) == 1
    assert not (tmp_path / "cache").exists()  # the shipped convex decomposition was found in the wheel
    out = _run(["bench", "run", ESTIMATOR, "--data", "datasets/conrod.h5", "--no-icp", "--workers", "1",
                "--quiet"], work, env)
    assert f"| {ESTIMATOR} |" in out and (work / "runs" / "conrod" / "summary.json").exists()


def test_constraints_pin_every_dependency_within_its_range():
    # ./dev.sh and CI install constraints.txt's versions; a range changed in pyproject.toml
    # without a new pin would leave CI on a version the range forbids, or unpinned.
    import tomllib

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    wanted = [Requirement(r) for r in project["dependencies"]]
    wanted += [Requirement(r) for extra in project["optional-dependencies"].values() for r in extra]
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version.strip()
    for req in wanted:
        pin = pins.get(canonicalize_name(req.name))
        assert pin is not None, f"constraints.txt does not pin {req.name}"
        assert req.specifier.contains(pin, prereleases=True), f"constraints.txt: {req.name}=={pin} is outside {req}"
