import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from binsim import dataset
from binsim.cli import main
from binsim.generate import generate, make_setup
from binsim.objects import load_object
from conftest import TINY_CAMERA, tiny_config
from evaluate import bench

PLUGINS = Path(__file__).parent / "plugins"
N = 4


def assert_same_scenes(a_path, b_path):
    """Every scene array and attribute of two datasets is identical (bit for bit)."""
    with dataset.open(a_path) as a, dataset.open(b_path) as b:
        assert len(a) == len(b)
        for sa, sb in zip(a, b):
            for name, value in vars(sa).items():
                if isinstance(value, np.ndarray):
                    assert value.dtype == getattr(sb, name).dtype and value.tobytes() == getattr(sb, name).tobytes(), name
            assert sa.gt_object == sb.gt_object and sa.attrs == sb.attrs


@pytest.fixture(scope="module")
def setup():
    return make_setup(tiny_config(count=(3, 3)), [load_object("conrod", n_points=256)])


@pytest.fixture(scope="module")
def serial(setup, tmp_path_factory):
    path = tmp_path_factory.mktemp("serial") / "serial.h5"
    generate(setup, path, N)
    return path


def test_two_workers_write_the_same_dataset_as_one(setup, serial, tmp_path):
    stats = generate(setup, tmp_path / "two.h5", N, workers=2)
    assert stats["scenes"] == N and stats["wall"] > 0
    assert_same_scenes(serial, tmp_path / "two.h5")


def _cli(out, *extra):
    return [sys.executable, "-m", "binsim.cli", "generate", "--object", "conrod", "--quiet", "--out", str(out),
            "--set", "count=[2, 2]", *[a for s in TINY_CAMERA for a in ("--set", s)], *extra]


def _children(pid):
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


KILL_SCENES = 8


@pytest.fixture(scope="module")
def serial_cli(tmp_path_factory):
    """The CLI's dataset of KILL_SCENES scenes, made by one process in one go."""
    path = tmp_path_factory.mktemp("serial_cli") / "serial.h5"
    subprocess.run(_cli(path, "--scenes", str(KILL_SCENES)), check=True, capture_output=True)
    return path


def _wait_for_shards(parts, n):
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("scene_*.h5"))) < n:
        time.sleep(0.05)


def test_killed_parallel_run_resumes_to_the_serial_dataset(serial_cli, tmp_path):
    n = KILL_SCENES
    out = tmp_path / "run.h5"
    proc = subprocess.Popen(_cli(out, "--scenes", str(n), "--workers", "2"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    parts = tmp_path / "run.h5.parts"
    _wait_for_shards(parts, 3)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(workers) >= 2
    # The pool's workers notice that their parent is gone and exit, instead of idling forever.
    deadline = time.time() + 30
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.1)
    assert not any(Path(f"/proc/{w}").exists() and "zombie" not in Path(f"/proc/{w}/status").read_text()
                   for w in workers)
    assert not out.exists()
    written = sorted(int(p.stem.split("_")[1]) for p in parts.glob("scene_*.h5"))
    assert 3 <= len(written) < n
    for i in written:  # every shard left behind is complete, whatever order the workers finished in
        with h5py.File(parts / f"scene_{i:06d}.h5", "r") as f:
            assert "depth" in f["scenes"][f"{i:06d}"]["frames/000/captures/00"]
    done = subprocess.run(_cli(out, "--scenes", str(n), "--workers", "2", "--resume"), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"({len(written)} from the interrupted run)" in done.stdout
    assert_same_scenes(out, serial_cli)


def test_bench_workers_give_the_same_estimates(serial, tmp_path):
    one = bench.run_benchmark(["ransac"], serial, tmp_path / "one", with_icp=False)
    two = bench.run_benchmark(["ransac"], serial, tmp_path / "two", workers=2, with_icp=False)
    assert _estimates(tmp_path / "one") == _estimates(tmp_path / "two")
    a, b = one["variants"]["ransac"]["objects"]["conrod"], two["variants"]["ransac"]["objects"]["conrod"]
    assert [a[k] for k in ("top1", "total", "median_te")] == [b[k] for k in ("top1", "total", "median_te")]


def _estimates(run):
    """scene -> hypotheses (object, pose, score) of a run folder's progress file."""
    lines = (run / "ransac.progress.jsonl").read_text().splitlines()
    return {r["index"]: r["hyps"] for r in map(json.loads, lines)}


@pytest.mark.parametrize("argv, words", [
    (["--workers", "0"], "--workers 0"),
    (["--address", "ray://x:1"], "only used with --executor ray"),
])
def test_bad_executor_options_are_one_line_and_exit_2(argv, words, capsys):
    assert main(["generate", "--object", "conrod", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("binsim: error:") and words in err and "\n" not in err


def test_missing_ray_is_a_clear_message(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # what an environment without the extra sees
    assert main(["generate", "--object", "conrod", "--executor", "ray", "--out", str(tmp_path / "x.h5"),
                 "--scenes", "1", "--quiet"]) == 2
    assert "pip install 'binsim[ray]'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance with 2 CPUs, shared by the Ray tests (it takes seconds to start)."""
    ray = pytest.importorskip("ray")
    # Ray's workers are fresh interpreters: the test plugins reach them through PYTHONPATH.
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PLUGINS), old]))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
    if old is None:
        del os.environ["PYTHONPATH"]
    else:
        os.environ["PYTHONPATH"] = old


def test_ray_generates_the_same_dataset(local_ray, setup, serial, tmp_path):
    stats = generate(setup, tmp_path / "ray.h5", N, workers=2, executor="ray")
    assert stats["scenes"] == N
    assert local_ray.is_initialized()  # an existing connection is left as it was
    assert_same_scenes(serial, tmp_path / "ray.h5")


def test_ray_bench_matches_local_and_isolates_a_crash(local_ray, serial, tmp_path, monkeypatch):
    import evaluate.estimators as est_mod

    bench.run_benchmark(["ransac"], serial, tmp_path / "local", with_icp=False)
    bench.run_benchmark(["ransac"], serial, tmp_path / "ray", workers=2, with_icp=False, executor="ray")
    assert _estimates(tmp_path / "local") == _estimates(tmp_path / "ray")
    monkeypatch.syspath_prepend(str(PLUGINS))
    monkeypatch.setattr(est_mod, "_REGISTRY", dict(est_mod._REGISTRY))
    summary = bench.run_benchmark(["crashing"], serial, tmp_path / "crash", timeout=30, with_icp=False,
                                  executor="ray")
    assert summary["variants"]["crashing"]["scenes"] == {"ok": N - 1, "no pose": 0, "error": 1, "timeout": 0}


def test_killed_ray_run_resumes_to_the_serial_dataset(serial_cli, tmp_path):
    out = tmp_path / "ray.h5"
    ray_run = _cli(out, "--scenes", str(KILL_SCENES), "--executor", "ray", "--workers", "2")
    # A job killed by a scheduler or Ctrl-C: the whole process group, the local Ray instance too.
    proc = subprocess.Popen(ray_run, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    _wait_for_shards(tmp_path / "ray.h5.parts", 3)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    done = subprocess.run(ray_run + ["--resume"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "from the interrupted run" in done.stdout
    assert_same_scenes(out, serial_cli)
