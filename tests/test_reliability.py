"""Fault tests of what binsim promises (docs/reliability.md): real processes, real files, real kills."""

import hashlib
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from binsim import dataset
from binsim.cli import main as binsim_main
from binsim.generate import generate, prepare
from conftest import TINY_CAMERA
from evaluate.cli import main as bench_main

PLUGINS = Path(__file__).parent / "plugins"
SETS = TINY_CAMERA + ["count=[1, 1]"]


def _argv(out, *extra, part="conrod", scenes=2):
    return ["generate", "--object", part, "--scenes", str(scenes), "--out", str(out), "--quiet", "--workers", "1",
            *[a for s in SETS for a in ("--set", s)], *extra]


def _digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _error_line(capsys, prog="binsim"):
    """The one line on stderr, checked to be the only one and no traceback."""
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{prog}: error:") and "\n" not in err and "Traceback" not in err, err
    return err


def _leftovers(out):
    """What a run may leave beside ``out``: shards, lock, temporaries."""
    return sorted(p.name for p in out.parent.iterdir() if p.name != out.name and p.name.startswith(out.name))


def _interrupted(out, after, scenes=6):
    """An interrupted run: Ctrl-C (KeyboardInterrupt) once ``after`` scenes are written, as the CLI would make it."""
    def stop(info, t):
        stop.n += 1
        if stop.n == after:
            raise KeyboardInterrupt
    stop.n = 0
    with pytest.raises(KeyboardInterrupt):
        generate(prepare(["conrod"], sets=SETS), out, scenes, progress=stop)
    assert not out.exists() and len(list(Path(f"{out}.parts").glob("scene_*.h5"))) == after


@pytest.fixture(scope="module")
def victim(tmp_path_factory):
    """A complete two-scene conrod dataset made by the CLI."""
    out = tmp_path_factory.mktemp("victim") / "victim.h5"
    assert binsim_main(_argv(out)) == 0
    return out


# 1. --resume only ever finishes the same run.

def test_resume_onto_a_complete_dataset_of_another_run_is_refused_and_the_file_unchanged(victim, capsys):
    before = _digest(victim)
    assert binsim_main(_argv(victim, "--seed", "1", "--resume", part="pipe")) == 2
    err = _error_line(capsys)
    assert "is another run" in err and "objects = ['conrod'] there, ['pipe'] here" in err
    assert "seed = 0 there, 1 here" in err
    assert _digest(victim) == before and _leftovers(victim) == []


def test_resume_onto_the_complete_dataset_of_the_same_run_writes_nothing(victim, capsys):
    before = _digest(victim)
    assert binsim_main(_argv(victim, "--resume")) == 0
    assert "nothing written" in capsys.readouterr().out
    assert _digest(victim) == before and _leftovers(victim) == []


def test_resume_with_fewer_scenes_is_refused_and_no_finished_scene_is_lost(tmp_path, capsys):
    out = tmp_path / "run.h5"
    _interrupted(out, after=3)
    shards = {p.name: _digest(p) for p in Path(f"{out}.parts").iterdir()}
    assert binsim_main(_argv(out, "--resume", scenes=2)) == 2
    assert "scenes = 6 there, 2 here" in _error_line(capsys)
    assert {p.name: _digest(p) for p in Path(f"{out}.parts").iterdir()} == shards and not out.exists()
    assert binsim_main(_argv(out, "--resume", "--set", "camera.fx=400", scenes=6)) == 2
    assert "camera.fx = 412.5 there, 400.0 here" in _error_line(capsys)
    assert binsim_main(_argv(out, "--resume", scenes=6)) == 0
    assert "(3 from the interrupted run)" in capsys.readouterr().out
    with dataset.open(out) as ds:
        assert len(ds) == 6 and ds.attrs["n_scenes"] == 6
    assert _leftovers(out) == []


# 2. One writer at a time: <out>.lock.

def test_a_second_writer_is_refused_and_the_lock_is_released(tmp_path):
    out = tmp_path / "d.h5"
    setup = prepare(["conrod"], sets=SETS)
    with dataset.DatasetWriter(out, setup.config, setup.models, 2):
        assert out.with_name("d.h5.lock").read_text().split()[0] == str(os.getpid())
        second = subprocess.run([sys.executable, "-m", "binsim.cli", *_argv(out, "--resume")],
                                capture_output=True, text=True)
    assert second.returncode == 2 and second.stderr.count("\n") == 1, second.stderr
    assert f"is being written by pid {os.getpid()} on " in second.stderr and "wait for that run" in second.stderr
    assert not out.with_name("d.h5.lock").exists()  # released when the block ended
    assert binsim_main(_argv(out, "--resume")) == 0  # and the parts it made are this run's


def test_the_lock_is_released_on_error(tmp_path, capsys):
    out = tmp_path / "d.h5"
    out.write_bytes(b"precious")
    assert binsim_main(_argv(out)) == 2
    assert "--overwrite" in _error_line(capsys)
    assert out.read_bytes() == b"precious" and _leftovers(out) == []


@pytest.fixture
def heard_ctrl_c():
    """Children that hear Ctrl-C: a test run started in the background of a non-interactive shell
    inherits SIGINT ignored, which its children inherit in turn (exec keeps it), and Python then
    never installs its handler. A handler here is reset to the default in each child."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_releases_the_lock_and_keeps_the_finished_scenes(tmp_path, heard_ctrl_c):
    out = tmp_path / "d.h5"
    proc = subprocess.Popen([sys.executable, "-m", "binsim.cli", *_argv(out, scenes=200)], stderr=subprocess.PIPE,
                            text=True)
    parts = Path(f"{out}.parts")
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("scene_*.h5"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "rerun with --resume" in err
    assert len(list(parts.glob("scene_*.h5"))) >= 2 and not out.with_name("d.h5.lock").exists()


def _group_ctrl_c(argv, started, cwd):
    """Run ``argv`` in its own process group, press Ctrl-C (SIGINT to the whole group, as a terminal
    does) once ``started()``, and return (exit code, stderr, processes left in the group)."""
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, cwd=cwd,
                            start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not started():
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    deadline = time.time() + 10  # the workers see their parent's end within their watcher's wait
    while True:
        left = subprocess.run(["ps", "-o", "pid=,args=", "-g", str(proc.pid)], capture_output=True,
                              text=True).stdout.strip()
        if not left or time.time() >= deadline:
            return proc.returncode, err, left
        time.sleep(0.2)


def test_ctrl_c_to_the_process_group_stops_the_workers_with_one_line(tmp_path, tiny_data, heard_ctrl_c):
    # Workers ignore Ctrl-C and their parent kills them: a worker interrupted mid-task printed
    # "Process SpawnProcess-N:" and a traceback after the parent's line.
    out = tmp_path / "d.h5"
    argv = [sys.executable, "-m", "binsim.cli", *_argv(out, scenes=200)]
    argv[argv.index("--workers") + 1] = "2"
    code, err, left = _group_ctrl_c(argv, lambda: len(list(Path(f"{out}.parts").glob("scene_*.h5"))) >= 2, tmp_path)
    assert (code, err.strip().splitlines(), left) == (
        130, ["binsim: interrupted; finished scenes are kept, rerun with --resume"], ""), err
    run = tmp_path / "run"
    argv = [sys.executable, "-m", "evaluate.cli", "run", "ppf", "--data", str(tiny_data), "--out", str(run),
            "--workers", "2", "--quiet"]
    progress = run / "ppf.progress.jsonl"
    code, err, left = _group_ctrl_c(argv, lambda: progress.exists() and progress.read_text().count("\n") >= 1,
                                    tmp_path)
    assert (code, err.strip().splitlines(), left) == (
        130, ["bench: interrupted; finished scenes are kept, rerun with --resume"], ""), err


# 5. Temporaries and failed starts.

_TORN = """
import h5py, os, signal, sys
f = h5py.File(sys.argv[1], "w")           # a writer killed half-way: the file is never closed
f.create_dataset("x", data=list(range(1000)))
f.flush()
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_kill_during_assembly_leaves_temporaries_that_the_resume_removes(tmp_path, capsys):
    out = tmp_path / "d.h5"
    _interrupted(out, after=2, scenes=3)
    parts = Path(f"{out}.parts")
    # What SIGKILLs during assembly and during a shard's write leave: torn files under temporary names.
    torn = [tmp_path / "d.h5.tmp4242", parts / "scene_000002.h5.tmp4243"]
    for path in torn:
        killed = subprocess.run([sys.executable, "-c", _TORN, str(path)])
        assert killed.returncode == -signal.SIGKILL and path.exists()
    # The killer's lock file is left behind too: its pid is gone, so the lock is stale and taken over.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    out.with_name("d.h5.lock").write_text(f"{dead.stdout.strip()} {os.uname().nodename}\n")
    assert binsim_main(_argv(out, "--resume", scenes=3)) == 0
    assert "(2 from the interrupted run)" in capsys.readouterr().out
    assert _leftovers(out) == [] and not any(p.exists() for p in torn)
    with dataset.open(out) as ds:
        assert len(ds) == 3


def _limited(max_bytes):
    """A child's pre-exec: files it writes cannot grow past ``max_bytes`` (EFBIG, as a full disk's ENOSPC)."""
    def limit():
        import resource

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with an error instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))
    return limit


def _error_of(run):
    err = run.stderr.strip()
    assert run.returncode == 2 and err.startswith("binsim: error:") and "\n" not in err, err
    return err


def test_a_full_disk_names_the_file_keeps_the_scenes_and_the_resume_finishes(tmp_path):
    out = tmp_path / "d.h5"
    cli = [sys.executable, "-m", "binsim.cli"]
    # Before any scene: nothing is left that blocks the next run.
    first = subprocess.run([*cli, *_argv(out)], preexec_fn=_limited(1), capture_output=True, text=True)
    assert f"cannot write {out}.parts/meta.h5: File too large; nothing was written" in _error_of(first)
    assert list(tmp_path.iterdir()) == []
    # During assembly: every shard fits, the dataset does not.
    _interrupted(out, after=2, scenes=2)
    parts = Path(f"{out}.parts")
    biggest = max(p.stat().st_size for p in parts.iterdir())
    full = subprocess.run([*cli, *_argv(out, "--resume")], preexec_fn=_limited(biggest + 1), capture_output=True,
                          text=True)
    assert f"cannot write {out}: " in _error_of(full) and f"kept in {parts}: make room, then rerun" in full.stderr
    assert _leftovers(out) == ["d.h5.parts"]
    assert sorted(p.name for p in parts.iterdir()) == ["meta.h5", "scene_000000.h5", "scene_000001.h5"]
    assert binsim_main(_argv(out, "--resume")) == 0 and _leftovers(out) == []
    with dataset.open(out) as ds:
        assert len(ds) == 2


def test_a_sigkilled_writer_leaves_a_stale_lock_that_the_next_run_takes_over(tmp_path):
    out = tmp_path / "d.h5"
    proc = subprocess.Popen([sys.executable, "-m", "binsim.cli", *_argv(out, scenes=200)], stderr=subprocess.PIPE)
    parts = Path(f"{out}.parts")
    deadline = time.time() + 120
    while time.time() < deadline and not list(parts.glob("scene_*.h5")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    lock = out.with_name("d.h5.lock")
    assert lock.read_text().split()[0] == str(proc.pid)  # left behind, naming a pid that is gone
    setup = prepare(["conrod"], sets=SETS)
    with dataset.DatasetWriter(out, setup.config, setup.models, 200, resume=True) as writer:
        assert lock.read_text().split()[0] == str(os.getpid()) and writer.done()
    assert not lock.exists() and writer.done()  # released; the killed run's scenes are kept


def test_a_failed_start_leaves_nothing_that_blocks_the_corrected_run(tmp_path, capsys):
    out = tmp_path / "d.h5"
    not_a_dir = tmp_path / "clouds"
    not_a_dir.write_text("a file where the --ply folder should go")
    assert binsim_main(_argv(out, "--ply", str(not_a_dir))) == 2
    assert str(not_a_dir) in _error_line(capsys)
    assert not out.exists() and _leftovers(out) == []
    assert binsim_main(_argv(out, "--ply", str(tmp_path / "ply"))) == 0  # no "interrupted run" refusal
    assert len(list((tmp_path / "ply").glob("*.ply"))) == 2


# 3. The camera is checked geometrically; the principal point follows the image size.

@pytest.mark.parametrize("sets, words", [
    (["camera.look_at=[0, 0, 1.5]"], "look_at must differ from position"),
    (["camera.up=[0, 0, 1]"], "up must not be zero or parallel"),
    (["camera.look_at=[5, 0, 0]"], "must see the bin floor centre"),
    (["camera.position=[0, 0, -1]", "camera.look_at=[0, 0, -2]"], "behind the camera"),
    (["camera.cx=400"], "'camera.cx' = 400.0: must be a coordinate inside the 320x256 image, in [0, 319]"),
])
def test_a_camera_that_cannot_see_the_bin_is_refused_before_any_file(tmp_path, capsys, sets, words):
    out = tmp_path / "d.h5"
    assert binsim_main(_argv(out, *[a for s in sets for a in ("--set", s)])) == 2
    assert words in _error_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_the_principal_point_is_the_image_centre_unless_given(tmp_path):
    from binsim import config

    assert (config.resolve()["camera"]["cx"], config.resolve()["camera"]["cy"]) == (639.5, 511.5)
    cam = config.resolve(None, ["camera.width=640"])["camera"]  # the README's example
    assert (cam["cx"], cam["cy"]) == (319.5, 511.5)
    out = tmp_path / "d.h5"
    assert binsim_main(["generate", "--object", "conrod", "--scenes", "1", "--out", str(out), "--quiet",
                        "--workers", "1", "--set", "count=[1, 1]", "--set", "camera.width=320",
                        "--set", "camera.height=256", "--set", "camera.fx=412.5", "--set", "camera.fy=412.5"]) == 0
    with dataset.open(out) as ds:
        assert (ds.config["camera"]["cx"], ds.config["camera"]["cy"]) == (159.5, 127.5)  # stored explicit
        assert ds[0].visib_fract[0] > 0.5


# 6. Inputs that would never end: bounded or capped, with a message.

def test_an_absurd_scene_count_is_refused_at_once(tmp_path, capsys):
    t0 = time.time()
    assert binsim_main(["generate", "--object", "conrod", "--scenes", "10000000000000", "--out",
                        str(tmp_path / "d.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--scenes 10000000000000: must be in 1..1,000,000" in err and len(err.splitlines()) == 1
    assert time.time() - t0 < 30 and not list(tmp_path.iterdir())  # no to-do list, no file


def test_a_part_count_beyond_what_fits_in_the_bin_is_capped(caplog):
    with caplog.at_level("WARNING", logger="binsim"):
        setup = prepare(["conrod"], sets=["count=[1, 100000]"])
    (line,) = [r.getMessage() for r in caplog.records if "capped" in r.getMessage()]
    fits = setup.config["count"][1]
    assert f"at most {fits} of these parts fit" in line and 100 < fits < 1000  # 0.8x0.6x0.3 m of conrods
    assert prepare(["conrod"], sets=["count=[1, 5]"]).config["count"] == [1, 5]


# 13. A reader that goes away (``| head``) ends the command quietly.

_CHATTY = """
import sys
from binsim.errors import Parser, dispatch
p = Parser(prog="binsim")
p.add_subparsers(dest="command").add_parser("talk")
def talk(args):
    for i in range(10 ** 6):
        print("line", i)
sys.exit(dispatch("binsim", p, {"talk": talk}, ["talk"]))
"""


def test_a_closed_pipe_ends_the_command_without_an_error():
    proc = subprocess.Popen([sys.executable, "-c", _CHATTY], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.readline()
    proc.stdout.close()  # as head does after its lines, with most of the output still to come
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and err == ""


# 4. and 11. Missing or unreadable content is an error naming it, never renumbered.

def _damaged(victim, tmp_path, edit):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(victim.read_bytes())
    with h5py.File(bad, "a") as f:
        edit(f)
    return bad, _digest(bad)


def _readers(bad, tmp_path):
    """Every command that opens a dataset, with the exit code and the one error line of each."""
    csv = tmp_path / "x_bad-test.csv"
    csv.write_text("scene_id,im_id,obj_id,score,R,t,time\n")
    return [(binsim_main, "binsim", ["info", str(bad)]),
            (binsim_main, "binsim", ["export-bop", str(bad), str(tmp_path / "bop"), "--quiet"]),
            (bench_main, "bench", ["run", "ppf", "--data", str(bad), "--out", str(tmp_path / "run"), "--quiet"]),
            (bench_main, "bench", ["score", str(csv), "--data", str(bad)])]


@pytest.mark.parametrize("edit, words", [
    (lambda f: f.__delitem__("scenes/000000"), "scene group(s) 000000 missing (/scenes must hold 000000..000001"),
    (lambda f: f.attrs.__setitem__("n_scenes", 3), "scene group(s) 000002 missing"),
    (lambda f: f.move("scenes/000001", "scenes/000007"), "scene group(s) 000001 missing"),
    (lambda f: f.__delitem__("objects"), "group /objects is missing"),
    (lambda f: f.attrs.__setitem__("format_version", 999), "format_version 999 is not supported"),
])
def test_a_damaged_dataset_is_refused_by_every_reader_and_left_unchanged(victim, tmp_path, capsys, edit, words):
    bad, before = _damaged(victim, tmp_path, edit)
    for main, prog, argv in _readers(bad, tmp_path):
        assert main(argv) == 2, argv
        assert words in _error_line(capsys, prog), argv
    assert _digest(bad) == before
    assert not (tmp_path / "bop").exists() and not list((tmp_path / "run").glob("*.csv"))


def test_an_old_file_without_n_scenes_is_checked_for_gaps(victim, tmp_path, capsys):
    def edit(f):
        del f.attrs["n_scenes"]
        del f["scenes/000000"]
    bad, _ = _damaged(victim, tmp_path, edit)
    assert binsim_main(["info", str(bad)]) == 2
    assert "scene group(s) 000000 missing" in _error_line(capsys)


# 7. Estimators' fit() is isolated and timed out like estimate(); workers end with their parent.

@pytest.fixture
def plugins(monkeypatch):
    import evaluate.estimators as est_mod

    monkeypatch.syspath_prepend(str(PLUGINS))
    monkeypatch.setattr(est_mod, "_REGISTRY", dict(est_mod._REGISTRY))


def _bench(name, data, out, *extra):
    return ["run", name, "--data", str(data), "--out", str(out), "--no-icp", "--quiet", "--workers", "1", *extra]


def test_an_exception_in_fit_is_reported_as_itself(tiny_data, tmp_path, capsys, plugins):
    assert bench_main(_bench("fit-failing", tiny_data, tmp_path)) == 2
    assert _error_line(capsys, "bench") == ("bench: error: estimator 'fit-failing' could not be fitted: "
                                            "RuntimeError: fit exploded")
    assert multiprocessing.active_children() == []


def test_a_hanging_fit_ends_at_the_timeout_with_its_worker_killed(tiny_data, tmp_path, capsys, plugins):
    t0 = time.monotonic()
    assert bench_main(_bench("fit-hanging", tiny_data, tmp_path, "--timeout", "3")) == 2
    assert time.monotonic() - t0 < 60
    assert "estimator 'fit-hanging' could not be fitted within the timeout, 3 s" in _error_line(capsys, "bench")
    assert multiprocessing.active_children() == []


def _children(pid):
    found = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        found |= {int(c) for c in (task / "children").read_text().split()}
    return found


def test_a_killed_bench_run_leaves_no_worker_behind(tiny_data, tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(PLUGINS), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "evaluate.cli",
                             *_bench("hanging", tiny_data, tmp_path, "--timeout", "600")], env=env,
                            stderr=subprocess.PIPE)
    progress = tmp_path / "hanging.progress.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and not (progress.exists() and progress.read_text()):
        time.sleep(0.1)  # scene 0 answered: the worker now hangs on scene 1
    assert json.loads(progress.read_text().splitlines()[0])["status"] == "ok"
    workers = _children(proc.pid)
    assert workers
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 30
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.1)
    alive = [w for w in workers if Path(f"/proc/{w}").exists()]
    for w in alive:  # clean up before failing: these are this test's own processes
        os.kill(w, signal.SIGKILL)
    assert alive == []


# 10. An invalid hypothesis costs only itself: counted per variant and object, never fatal.

def test_invalid_poses_from_an_estimator_are_counted_not_fatal_also_on_resume(tiny_data, tmp_path, capsys, plugins):
    for extra in ([], ["--resume"]):
        assert bench_main(_bench("bad-poses", tiny_data, tmp_path, *extra)) == 0
        err = capsys.readouterr().err.strip().splitlines()
        assert err == ["bench: invalid hypotheses set aside, not scored (NaN, not a rotation, unreadable row): "
                       "bad-poses 2"]
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["variants"]["bad-poses"]["objects"]["conrod"]["invalid"] == 2
        header, _, row = (tmp_path / "summary.md").read_text().splitlines()[:3]
        assert row.split("|")[header.split("|").index(" invalid ")].strip() == "2"


def test_bench_score_counts_bad_csv_rows_and_scores_the_rest(tiny_data, tmp_path, capsys):
    rows = ["scene_id,im_id,obj_id,score,R,t,time",
            "0,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500,0.1",     # valid
            "0,0,1,0.9,nan 0 0 0 1 0 0 0 1,0 0 500,0.1",   # NaN
            "1,0,1,0.9,2 0 0 0 1 0 0 0 1,0 0 500,0.1",     # not orthonormal
            "1,0,1,0.9,1 0 0 0 1 0 0 0 -1,0 0 500,0.1",    # a reflection
            "2,0,1,0.9",                                   # too few fields
            "2,0,1,high,1 0 0 0 1 0 0 0 1,0 0 500,0.1"]    # score not a number
    csv = tmp_path / "mix_conrod-test.csv"
    csv.write_text("\n".join(rows) + "\n")
    assert bench_main(["score", str(csv), "--data", str(tiny_data)]) == 0
    out, err = capsys.readouterr()
    assert err.strip() == "bench: invalid hypotheses set aside, not scored (NaN, not a rotation, unreadable row): mix 5"
    assert "| mix | conrod |" in out and "Traceback" not in err
