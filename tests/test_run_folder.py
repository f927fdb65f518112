"""mbptt_mjx.run_folder: the run-folder lock (tested with real processes), the
claim that leaves no half-made folder, and the resume comparison (issue 16)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import mbptt_mjx
from mbptt_mjx import run_folder as rf

ROOT = str(Path(mbptt_mjx.__file__).resolve().parent.parent)
HOLD = """
import sys, time
from mbptt_mjx.run_folder import RunLock, RunFolderError
try:
    lock = RunLock(sys.argv[1], command="holder " + sys.argv[2]).acquire()
except RunFolderError as e:
    print("refused", e, flush=True)
    sys.exit(2)
print("locked", flush=True)
time.sleep(float(sys.argv[3]))
print("done", flush=True)
"""


def _holder(d, tag="A", hold=60.0):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-c", HOLD, str(d), tag, str(hold)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _wait_locked(proc):
    line = proc.stdout.readline()
    assert line.strip() == "locked", (line, proc.stderr.read() if proc.poll() is not None else "")


def test_a_second_writer_is_refused_naming_the_holder_until_it_is_killed(tmp_path):
    proc = _holder(tmp_path)
    try:
        _wait_locked(proc)
        with pytest.raises(rf.RunFolderError) as e:
            rf.RunLock(tmp_path, command="second").acquire()
        msg = str(e.value)
        assert "\n" not in msg and f"pid {proc.pid}" in msg and "holder A" in msg and "in use" in msg
        assert rf.holder(tmp_path)["pid"] == proc.pid
        proc.send_signal(signal.SIGKILL)  # kill -9: no clean-up code runs
        proc.wait(timeout=10)
        # the kernel dropped the lock with the process: it is not in the way
        assert rf.holder(tmp_path) is None
        with rf.RunLock(tmp_path, command="second") as lock:
            assert lock.previous["pid"] == proc.pid  # the stale record is recognised as such
            assert rf.holder(tmp_path)["command"] == "second"
        assert rf.holder(tmp_path) is None and (tmp_path / rf.LOCK_NAME).read_text() == ""
    finally:
        proc.kill()
        proc.wait()


def test_two_processes_starting_together_get_one_owner(tmp_path):
    procs = [_holder(tmp_path, tag, hold=4.0) for tag in "AB"]
    outs = [p.communicate(timeout=60)[0] for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], outs
    refused = next(o for o in outs if o.startswith("refused"))
    winner = procs[[p.returncode for p in procs].index(0)]
    assert f"pid {winner.pid}" in refused


def test_a_refusal_in_the_holders_first_moment_waits_for_its_record(tmp_path):
    """A holder writes its record just after it takes the lock; a second process refused in between
    (the race the two-process test above can hit) waits for the record and names the holder."""
    import fcntl
    import os
    import threading

    fd = os.open(tmp_path / rf.LOCK_NAME, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # locked, no record yet
    late = threading.Timer(0.2, lambda: os.pwrite(fd, b'{"pid": 4242, "command": "late holder"}\n', 0))
    late.start()
    try:
        with pytest.raises(rf.RunFolderError) as e:
            rf.RunLock(tmp_path, command="second").acquire()
    finally:
        late.join()
        os.close(fd)
    assert "pid 4242" in str(e.value) and "late holder" in str(e.value)


def test_lock_is_released_on_exception_and_when_its_process_ends(tmp_path):
    with pytest.raises(RuntimeError):
        with rf.RunLock(tmp_path):
            assert rf.holder(tmp_path) is not None
            raise RuntimeError("boom")
    assert rf.holder(tmp_path) is None
    proc = _holder(tmp_path, hold=0.0)  # acquires and exits without releasing explicitly
    assert proc.communicate(timeout=60)[0].split() == ["locked", "done"]
    assert rf.RunLock(tmp_path).acquire().held


def test_a_claim_that_fails_leaves_no_half_made_folder(tmp_path):
    new = tmp_path / "a" / "b" / "run"
    with pytest.raises(ValueError):
        with rf.RunFolder(new) as d:
            (d / "checkpoints").mkdir()
            raise ValueError("bad setting")
    assert not (tmp_path / "a").exists()
    # a folder that was there before is kept, and so is anything written into a new one
    old = tmp_path / "old"
    old.mkdir()
    with pytest.raises(ValueError):
        with rf.RunFolder(old):
            raise ValueError("bad setting")
    assert old.is_dir()
    with pytest.raises(KeyboardInterrupt):
        with rf.RunFolder(tmp_path / "c") as d:
            (d / "metrics.json").write_text("{}")
            raise KeyboardInterrupt
    assert (tmp_path / "c" / "metrics.json").exists()
    # success keeps the folder, released
    with rf.RunFolder(tmp_path / "ok") as d:
        assert rf.holder(d) is not None
    assert (tmp_path / "ok").is_dir() and rf.holder(tmp_path / "ok") is None


def test_a_claim_on_a_locked_folder_changes_nothing(tmp_path):
    (tmp_path / "run").mkdir()
    proc = _holder(tmp_path / "run")
    try:
        _wait_locked(proc)
        with pytest.raises(rf.RunFolderError, match="in use by pid"):
            rf.RunFolder(tmp_path / "run").open()
        assert (tmp_path / "run").is_dir() and rf.holder(tmp_path / "run")["pid"] == proc.pid
    finally:
        proc.kill()
        proc.wait()


RECORDED = {
    "experiment": "organism",
    "config": {"body": "analytic", "task": {"task": "poe", "sensor_gain": 10.0}, "actor": {"hidden": [20]}},
    "seeds": [0, 1],
    "train": {"iterations": 100, "batch_size": 20, "lr": 0.001, "val_episodes": 200},
    "iteration": 50, "history": {"iteration": [50]}, "guard_best": [1.0], "resumed": [],
}


def _with(**changes):
    import copy

    m = copy.deepcopy({k: v for k, v in RECORDED.items() if k not in rf.RUN_STATE})
    for path, value in changes.items():
        node = m
        *head, last = path.split("__")
        for h in head:
            node = node[h]
        node[last] = value
    return m


def test_resume_refuses_a_setting_that_changes_the_experiment_naming_both_values():
    for path, value, needle in [("train__batch_size", 8, "train.batch_size (--batch-size) was 20, now 8"),
                                ("train__val_episodes", 64, "train.val_episodes (--val-episodes) was 200, now 64"),
                                ("train__lr", 0.01, "train.lr (--lr) was 0.001, now 0.01"),
                                ("config__task__sensor_gain", 1.0, "config.task.sensor_gain (--sensor-gain) was 10.0, now 1.0"),
                                ("seeds", [2, 3], "seeds was [0, 1], now [2, 3]")]:
        with pytest.raises(rf.RunFolderError) as e:
            rf.resume_changes(RECORDED, _with(**{path: value}), source="'runs/c'",
                              flags={"train.batch_size": "--batch-size", "train.val_episodes": "--val-episodes",
                                     "train.lr": "--lr", "config.task.sensor_gain": "--sensor-gain"})
        assert needle in str(e.value) and "'runs/c'" in str(e.value) and "\n" not in str(e.value)
    # several at once: all named in the one line
    with pytest.raises(rf.RunFolderError, match="batch_size.*; train.lr"):
        rf.resume_changes(RECORDED, _with(train__batch_size=8, train__lr=0.1))
    # a setting the record lacks, or the command no longer has, is a change too
    new = _with()
    new["config"]["task"]["horizon"] = 30
    with pytest.raises(rf.RunFolderError, match=r"config.task.horizon was \(not recorded\), now 30"):
        rf.resume_changes(RECORDED, new)


def test_resume_allows_and_reports_the_safe_settings_only():
    assert rf.resume_changes(RECORDED, _with()) == []  # progress (history, iteration, ...) is not a setting
    tuples = _with()
    tuples["config"]["actor"]["hidden"] = (20,)  # a tuple in the config, a list once recorded as JSON
    assert rf.resume_changes(RECORDED, tuples) == []
    assert rf.resume_changes(RECORDED, _with(train__iterations=400)) == [
        {"setting": "train.iterations", "recorded": 100, "now": 400}]
    entry = rf.resume_entry(50, "ckpt_00000050.npz", [{"setting": "train.iterations", "recorded": 100, "now": 400}],
                            skipped=["ckpt_00000060.npz"])
    assert entry["at_iteration"] == 50 and entry["skipped_corrupt"] == ["ckpt_00000060.npz"]
