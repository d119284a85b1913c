"""What docs/reliability.md promises, class by class: nothing outside --out;
one consistent set per folder; no run that blocks its own rerun; everything
a run needs checked where the file is read; dynmod run's numbers checked and
no safety function switched off; no silently wrong result; the Python API
checks what the loader checks; one-line messages; a file read once."""
import json
import os
import shutil
import re
import resource
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from dynmod_drake.app.cli import _resolve, main
from dynmod_drake.app.report import _counterpart
from dynmod_drake.harness.scenarios import (EXPERIMENTS_DIR, config_hash, default_runs, load_scenario,
                                            loads_scenario, scenario_runs, variants)
from dynmod_drake.validation import InputError

ROOT = Path(__file__).resolve().parent.parent
JOINT_DIRECT = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()
OBSERVER_TRACKING = (EXPERIMENTS_DIR / "observer_tracking.yaml").read_text()
JOINT_COMPOSITE = (EXPERIMENTS_DIR / "joint_composite.yaml").read_text()
JOINT_COMPOSITE_CF = (EXPERIMENTS_DIR / "joint_composite_cf.yaml").read_text()
SHORT = ["--jobs", "1", "--duration", "0.05"]


def _file(tmp_path, text, name="bad", file=None):
    """A scenario file: ``text`` with its name: line replaced by ``name``."""
    path = tmp_path / (file or "bad.yaml")
    path.write_text(re.sub(r"(?m)^name: .*$", f"name: {name}", text, count=1))
    return path


def _section(text, section, line):
    """A scenario text with ``line`` ("key: value") in its ``section``: block
    (replacing that key's line; the block added if the text has none)."""
    if f"\n{section}:" not in text:
        return text + f"{section}:\n  {line}\n"
    head, rest = text.split(f"\n{section}:", 1)
    first, sep, tail = rest.partition("\n")
    block, end = re.match(r"((?:  .*\n|\s*\n)*)(.*)", tail, re.S).groups()
    key = line.split(":")[0]
    if re.search(rf"(?m)^  {key}:", block):
        block = re.sub(rf"(?m)^  {key}:.*$", "  " + line, block, count=1)
    else:
        block = f"  {line}\n" + block
    return head + f"\n{section}:" + first + sep + block + end


def _gains(text, line):
    return _section(text, "gains", line)


def _schedule(text, line):
    return _section(text, "schedule", line)


def _refused(capsys, argv, *words):
    """``dynmod ARGV`` exits 2 with one line on stderr holding ``words``; returns it."""
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dynmod: error: "), err
    for w in words:
        assert str(w) in err, (w, err)
    return err


def _default_sigint():
    """Ctrl-C as on a terminal: a test run started in the background of a shell ignores SIGINT,
    and its children would inherit that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _reproduce(*argv, env=None, preexec_fn=None):
    """``dynmod reproduce ARGV`` in a process of its own."""
    def start():
        _default_sigint()
        if preexec_fn is not None:
            preexec_fn()
    return subprocess.Popen([sys.executable, "-m", "dynmod_drake.app.cli", "reproduce", *map(str, argv)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=start,
                            env=dict(os.environ, PYTHONUNBUFFERED="1", **(env or {})))


# --- 1. nothing outside --out: a name is one folder name -------------------------------------

@pytest.mark.parametrize("name", ['"../escaped"', '"/tmp/absolute"', '"sub/dir"', '".."', '"."', "_failed",
                                  '"a\\nb"', "a" * 101])
def test_a_name_that_is_not_one_folder_name_is_refused_when_read(tmp_path, capsys, name):
    base = tmp_path / "base"
    base.mkdir()
    path = _file(tmp_path, JOINT_DIRECT, name)
    _refused(capsys, ["reproduce", path, "--out", base / "out", *SHORT], path, "name must be one folder name")
    assert list(base.iterdir()) == []                    # nothing written, not even --out


@pytest.mark.parametrize("name", ["report.md", "metrics.json"])
def test_a_run_named_as_a_file_the_command_writes_is_refused_before_any_run(tmp_path, capsys, name):
    path = _file(tmp_path, JOINT_DIRECT, name)
    _refused(capsys, ["reproduce", path, "--out", tmp_path / "out", *SHORT],
             f"the run {name} would be a folder where this command writes its {name}")
    assert not (tmp_path / "out" / name).exists()


def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, ["reproduce", "joint_direct_kinematic", "--out", "", *SHORT], "--out: an empty path")
    assert list(tmp_path.iterdir()) == []                # nothing written in the working directory


@pytest.mark.parametrize("key", ['"x/../../esc"', '"../x"', "_hidden"])
def test_an_extra_run_or_alias_key_is_a_folder_name_too(key):
    text = JOINT_DIRECT.replace("\nextra_runs:\n", f"\nextra_runs:\n  {key}: {{description: e}}\n", 1)
    with pytest.raises(InputError, match="extra_runs: a key must be one folder name"):
        loads_scenario(text, source="f.yaml")
    with pytest.raises(InputError, match="aliases: a key must be one folder name"):
        loads_scenario(JOINT_DIRECT + f"aliases: {{{key}: joint_direct_fast}}\n", source="f.yaml")


def test_a_run_folder_is_never_written_through_a_symbolic_link(tmp_path, capsys):
    outside, out = tmp_path / "outside", tmp_path / "out"
    outside.mkdir()
    out.mkdir()
    (out / "joint_direct_fast").symlink_to(outside)
    _refused(capsys, ["reproduce", "joint_direct_fast", "--out", out, *SHORT], "symbolic link")
    assert list(outside.iterdir()) == []


# --- 2. one consistent set per folder ------------------------------------------------------

@pytest.mark.slow
def test_a_second_command_on_a_folder_is_refused_while_the_first_writes(tmp_path, capsys):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\n"
                               "from dynmod_drake.app.outputs import claim\n"
                               f"claim({str(out)!r}); print('held', flush=True); time.sleep(120)"],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert holder.stdout.readline().strip() == "held"
        holder.stdout.close()
        for argv in (["reproduce", "joint_direct_fast", *SHORT], ["map", "outer_rate", "--quick"],
                     ["faults", "--quick"], ["robustness"],
                     ["run", EXPERIMENTS_DIR / "joint_direct.yaml", "--robot", "sim"]):
            _refused(capsys, argv + ["--out", out], f"--out {out}: another dynmod command writes there",
                     f"pid {holder.pid}")
    finally:
        holder.kill()
        holder.wait()
    assert not (out / "joint_direct_fast").exists()
    # the lock goes with the process that held it, however it ended: the folder is free again
    assert main(["reproduce", "joint_direct_fast", "--out", str(out), *SHORT]) == 0


def test_a_folder_a_command_created_and_left_empty_is_removed_at_its_release(tmp_path):
    """A command that fails after claiming its --out (nothing to connect to,
    say) leaves no empty folder holding only its lock; a folder that was there
    before, or that got anything, stays."""
    from dynmod_drake.app.outputs import LOCK_FILE, claim, release
    new, there, used = tmp_path / "a" / "b" / "new", tmp_path / "there", tmp_path / "used"
    there.mkdir()
    for folder in (new, there, used):
        claim(folder)
    (used / "notes.txt").write_text("mine")
    release()
    assert not (tmp_path / "a").exists()
    assert [p.name for p in there.iterdir()] == [LOCK_FILE]
    assert sorted(p.name for p in used.iterdir()) == [LOCK_FILE, "notes.txt"]
    claim(new)                             # claimed again: the folder is made again
    assert new.is_dir()
    release()


@pytest.mark.slow
def test_the_hash_covers_the_content_of_every_file_a_run_reads(tmp_path, capsys):
    model = tmp_path / "arm.sdf"
    model.write_text((ROOT / "models" / "arm3.sdf").read_text())
    path = _file(tmp_path, JOINT_DIRECT.replace("models/arm3.sdf", str(model)), "mine")
    out = tmp_path / "out"
    assert main(["reproduce", str(path), "--out", str(out), *SHORT]) == 0
    capsys.readouterr()
    first = json.loads((out / "mine_fast" / "metrics.json").read_text())["config_hash"]
    model.write_text(model.read_text().replace("<mass>1.6</mass>", "<mass>1.7</mass>"))   # a link's mass
    assert config_hash(variants(load_scenario(path))["mine_fast"]) != first
    _refused(capsys, ["reproduce", path, "--out", out, *SHORT], "hold results of another configuration")
    # the controller's own model file too
    ctrl = tmp_path / "ctrl.sdf"
    ctrl.write_text(model.read_text())
    with_ctrl = _file(tmp_path, JOINT_DIRECT + f"faults: {{controller_model: {ctrl}}}\n", "mine", "ctrl.yaml")
    before = config_hash(variants(load_scenario(with_ctrl))["mine"])
    ctrl.write_text(ctrl.read_text().replace("<mass>1.7</mass>", "<mass>1.8</mass>"))
    assert config_hash(variants(load_scenario(with_ctrl))["mine"]) != before


@pytest.mark.parametrize("key", ["kinematic", "paper_gains", "fast", "robust"])
def test_an_extra_run_cannot_take_the_name_of_a_variant(key):
    text = JOINT_DIRECT.replace("\nextra_runs:\n", f"\nextra_runs:\n  {key}: {{gains: {{Lambda: [0.2]}}}}\n", 1)
    with pytest.raises(InputError, match=f"f.yaml: extra_runs.{key}: its run name joint_direct_{key} is taken"):
        loads_scenario(text, source="f.yaml")


def test_the_runs_of_a_command_do_not_depend_on_the_order_of_its_names():
    shipped = str(EXPERIMENTS_DIR / "joint_direct.yaml")
    for names in (["joint_direct_fast", shipped], ["joint_direct", "ur10_tracking_1800s", "joint_direct_fast"]):
        forward, backward = _resolve(names), _resolve(names[::-1])
        assert {p: set(r or ()) for p, r in forward} == {p: set(r or ()) for p, r in backward}
    [(_, runs)] = _resolve(["ur10_tracking_1800s", "ur10_tracking"])
    ur10 = load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml")
    from dynmod_drake.harness.scenarios import default_runs
    assert set(runs) == set(default_runs(ur10)) | {"ur10_tracking_1800s"}     # the one named too


def test_two_files_of_one_name_in_one_command_are_refused(tmp_path, capsys):
    a = _file(tmp_path, JOINT_DIRECT, "mine", "a.yaml")
    b = _file(tmp_path, JOINT_DIRECT.replace("duration: 20.0", "duration: 10.0"), "mine", "b.yaml")
    _refused(capsys, ["reproduce", a, b, "--out", tmp_path / "out", *SHORT], a, b)
    shipped_name = _file(tmp_path, JOINT_DIRECT.replace("duration: 20.0", "duration: 10.0"), "joint_direct")
    _refused(capsys, ["reproduce", "joint_direct_fast", shipped_name, "--out", tmp_path / "out", *SHORT],
             shipped_name, "joint_direct")
    assert not (tmp_path / "out" / "joint_direct_fast").exists()


def test_a_run_of_dynmod_run_and_one_of_reproduce_never_share_a_folder(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), *SHORT]) == 0
    before = (out / "joint_direct_kinematic" / "metrics.json").read_bytes()
    capsys.readouterr()
    _refused(capsys, ["run", EXPERIMENTS_DIR / "joint_direct.yaml", "--name", "joint_direct_kinematic", "--robot",
                      "sim", "--duration", "0.1", "--out", out], "holds a run of another configuration")
    assert (out / "joint_direct_kinematic" / "metrics.json").read_bytes() == before


def test_an_out_that_is_or_lies_in_a_run_folder_is_refused_and_the_run_kept(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert main(["reproduce", "joint_direct_fast", "--out", str(out), *SHORT]) == 0
    run = out / "joint_direct_fast"
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    capsys.readouterr()
    for inside, where in ((run, "is"), (run / "sub", "lies in")):
        for argv in (["reproduce", "joint_direct_kinematic", *SHORT], ["map", "outer_rate", "--quick"],
                     ["run", EXPERIMENTS_DIR / "joint_direct.yaml", "--robot", "sim"]):
            _refused(capsys, argv + ["--out", inside],
                     f"--out {inside}: {where} the folder of the run joint_direct_fast", f"{out}, or another --out")
    (tmp_path / "link").symlink_to(run)
    _refused(capsys, ["reproduce", "joint_direct_kinematic", *SHORT, "--out", tmp_path / "link"],
             f"--out {tmp_path / 'link'}: is the folder of the run joint_direct_fast")
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before
    assert not (run / "sub").exists() and not (run / ".dynmod.lock").exists()
    monkeypatch.chdir(run)                       # the result folder, named from inside a run's: fine
    assert main(["reproduce", "joint_direct_kinematic", "--out", "..", *SHORT]) == 0
    assert (out / "joint_direct_kinematic" / "metrics.json").is_file()


# --- 3. a run that was interrupted or could not be written does not block its rerun ----------

def test_a_run_folder_is_replaced_whole_or_not_at_all(tmp_path):
    from dynmod_drake.app.outputs import collect_runs, replace_run_folder, run_state
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "metrics.json").write_text('{"config_hash": "old"}')

    def interrupted(folder):
        (folder / "log.npz").write_text("half")
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        replace_run_folder(tmp_path, "r", interrupted)
    assert run_state(tmp_path / "r") == ("run", "old") and sorted(os.listdir(tmp_path)) == ["r"]
    (tmp_path / ".r.partial-123-abc").mkdir()        # what a command killed while writing leaves
    (tmp_path / ".r.partial-123-abc" / "metrics.json").write_text('{"config_hash": "new"}')
    assert collect_runs(tmp_path)[0] == {"r": {"config_hash": "old"}}
    replace_run_folder(tmp_path, "r", lambda folder: (folder / "metrics.json").write_text('{"config_hash": "new"}'))
    assert run_state(tmp_path / "r") == ("run", "new")


def test_a_users_own_files_in_a_run_folder_stay_with_the_run_when_it_is_made_again(tmp_path):
    """What the old run wrote (its figures, replay, log) goes with it; a user's notes and folders do not."""
    from dynmod_drake.app.outputs import replace_run_folder
    old = tmp_path / "r"
    (old / "mine").mkdir(parents=True)
    (old / "metrics.json").write_text('{"config_hash": "old", "figures": ["w_P_hat.png"], '
                                      '"replay": {"file": "replay.html"}}')
    for name in ("w_P_hat.png", "replay.html", "log.npz", "comparison_task.png", "notes.txt", "mine/plot.png"):
        (old / name).write_text("old")

    def fill(folder):
        (folder / "metrics.json").write_text('{"config_hash": "new", "figures": ["errors.png"]}')
        (folder / "errors.png").write_text("new")
    replace_run_folder(tmp_path, "r", fill)
    assert sorted(os.listdir(old)) == ["errors.png", "metrics.json", "mine", "notes.txt"]
    assert (old / "notes.txt").read_text() == "old" and (old / "mine" / "plot.png").read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["r"]


def test_force_keeps_a_users_own_files_in_the_run_folders_it_replaces(tmp_path, capsys):
    """--force removes the runs of another configuration before any run
    starts, but not the notes and folders of one's own in their folders:
    they move into the new run (before, the whole folder went); a folder
    left with only them (an interrupted command) is refused by name, not
    emptied."""
    from dynmod_drake.app.cli import check_reuse
    from dynmod_drake.app.outputs import remove_run
    out = tmp_path / "out"
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), *SHORT]) == 0
    run = out / "joint_direct_kinematic"
    mine = ("notes.txt", "my_sketch.png", "my_notes.json", "mydir/plot.png")   # a run's own kinds of file too
    (run / "mydir").mkdir()
    for name in mine:
        (run / name).write_text("mine")
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), "--jobs", "1", "--duration", "0.06",
                 "--force"]) == 0
    assert all((run / name).read_text() == "mine" for name in mine)
    assert json.loads((run / "metrics.json").read_text())["duration"] == pytest.approx(0.06)
    remove_run(run)                                # what --force does before the runs start
    assert sorted(os.listdir(run)) == ["my_notes.json", "my_sketch.png", "mydir", "notes.txt"]
    with pytest.raises(InputError, match="holds files that are not a dynmod run .*my_notes.json, my_sketch.png"):
        check_reuse(out, [type("T", (), {"key": "joint_direct_kinematic", "args": (0, 0, 0, 0, "x")})()], True)
    shutil.rmtree(run)
    main(["reproduce", "joint_direct_kinematic", "--out", str(out), *SHORT])
    remove_run(run)                                # nothing of one's own: the folder goes
    assert not run.exists()


def test_the_report_says_when_an_experiments_runs_are_of_different_durations(tmp_path):
    """One run made again with another --duration (and --force): the folder
    holds runs of two durations, and the report says which are which."""
    out = str(tmp_path / "out")
    assert main(["reproduce", "joint_direct_kinematic", "joint_direct_robust", "--out", out, *SHORT]) == 0
    assert "different durations" not in (tmp_path / "out" / "report.md").read_text()
    assert main(["reproduce", "joint_direct_kinematic", "--out", out, "--jobs", "1", "--duration", "0.06",
                 "--force"]) == 0
    assert ("The runs here are of different durations: 0.05 s: joint_direct_robust; 0.06 s: joint_direct_kinematic."
            in (tmp_path / "out" / "report.md").read_text())


@pytest.mark.parametrize("name, text, said", [
    ("report.md", "# My notes\n", "is a file of your own, not dynmod's"),
    ("metrics.json", '{"accuracy": 0.9}', "is a file of your own, not dynmod's"),
    ("metrics.json", "not json", "is not JSON that can be read (damaged, or not dynmod's)")])
def test_a_report_or_metrics_file_of_ones_own_in_out_is_refused_not_overwritten(tmp_path, capsys, name, text, said):
    """``--out .`` in a folder with a report.md or metrics.json of one's own:
    refused before any run, the file kept (before: replaced without a
    word); those a dynmod command wrote are taken (the rerun below)."""
    (tmp_path / name).write_text(text)
    _refused(capsys, ["reproduce", "joint_direct_kinematic", "--out", tmp_path, *SHORT],
             f"{tmp_path / name} {said}", "move it or give another --out")
    assert (tmp_path / name).read_text() == text and not (tmp_path / "joint_direct_kinematic").exists()
    (tmp_path / name).unlink()
    for _ in range(2):
        assert main(["reproduce", "joint_direct_kinematic", "--out", str(tmp_path), *SHORT]) == 0


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["no metrics", "cut short"])
def test_a_half_written_run_is_made_again_by_the_same_command(tmp_path, damage):
    out = tmp_path / "out"
    argv = ["reproduce", "joint_direct_fast", "--out", str(out), *SHORT]
    assert main(argv) == 0
    metrics = out / "joint_direct_fast" / "metrics.json"
    if damage == "no metrics":         # what an older version interrupted while writing the plots left
        metrics.unlink()
    else:
        metrics.write_text(metrics.read_text()[:100])
    assert main(argv) == 0
    assert "config_hash" in json.loads(metrics.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_command_stopped_while_a_run_writes_leaves_a_folder_its_rerun_takes(tmp_path, sig):
    out = tmp_path / "out"
    argv = ["joint_direct_fast", "joint_direct_kinematic", "--out", out, *SHORT]
    proc = _reproduce(*argv)
    deadline = time.time() + 240
    while not list(out.glob(".*.partial-*")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.005)
    assert proc.poll() is None, "the command ended before a run wrote its files"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == (-9 if sig == signal.SIGKILL else 128 + sig), err
    for name in ("joint_direct_fast", "joint_direct_kinematic"):
        assert (out / name / "metrics.json").is_file() or not (out / name).exists()   # whole, or not there
    again = _reproduce(*argv)
    _, err = again.communicate(timeout=240)
    assert again.returncode == 0, err
    assert not list(out.glob(".*"))[1:] and [p.name for p in out.glob(".*")] == [".dynmod.lock"]


@pytest.mark.slow
def test_sigterm_is_ctrl_c_one_line_the_runs_kept_and_the_report_exit_143(tmp_path):
    out = tmp_path / "res"
    proc = _reproduce("joint_direct", "--out", out, "--jobs", "1", "--duration", "0.3")
    deadline = time.time() + 240
    while not list(out.glob("*/metrics.json")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    kept = sorted(p.parent.name for p in out.glob("*/metrics.json"))
    assert [line for line in err.splitlines() if line.startswith("dynmod: ")] == [
        f"dynmod: interrupted; {len(kept)} of {len(default_runs(load_scenario(EXPERIMENTS_DIR / 'joint_direct.yaml')))} "
        f"runs finished and kept in {out} "
        f"({out / 'metrics.json'}, {out / 'report.md'})"]
    assert sorted(k for k in json.loads((out / "metrics.json").read_text()) if not k.startswith("_")) == kept
    assert all(f"| {name} |" in (out / "report.md").read_text() for name in kept)


def _ctrl_c_in_a_weakref_callback():
    """Ctrl-C at a moment Python cannot raise it: inside a weakref callback
    (where the garbage collector runs them), whose exception Python prints
    as "Exception ignored" and drops."""
    import weakref

    class Collected:
        pass
    thing = Collected()
    weakref.finalize(thing, signal.raise_signal, signal.SIGINT)
    del thing


@pytest.fixture
def ctrl_c_as_on_a_terminal():
    """Python's own Ctrl-C handler in this process: a test run started in the
    background of a shell (CI) ignores SIGINT, and dynmod then leaves it ignored."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.usefixtures("ctrl_c_as_on_a_terminal")
@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")
def test_a_ctrl_c_dropped_in_a_weakref_callback_still_stops_the_command(tmp_path, capsys, monkeypatch):
    from dynmod_drake.harness import runner
    real, calls = runner.compute_metrics, []

    def metrics_then_ctrl_c(*args, **kwargs):       # after the first run's simulation
        calls.append(1)
        if len(calls) == 1:
            _ctrl_c_in_a_weakref_callback()
        return real(*args, **kwargs)
    monkeypatch.setattr(runner, "compute_metrics", metrics_then_ctrl_c)
    out = tmp_path / "out"
    assert main(["reproduce", "joint_direct", "--out", str(out), *SHORT]) == 130
    kept = sorted(p.parent.name for p in out.glob("*/metrics.json"))
    assert len(calls) == len(kept) == 1          # the run it came in finished; no other started
    err = capsys.readouterr().err                # one line: no "Exception ignored" report either
    assert err.count("\n") == 1 and err.startswith(
        f"dynmod: interrupted; 1 of {len(default_runs(load_scenario(EXPERIMENTS_DIR / 'joint_direct.yaml')))}"), err


@pytest.mark.usefixtures("ctrl_c_as_on_a_terminal")
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_ctrl_c_dropped_during_a_simulation_stops_it_at_the_next_sample():
    from dynmod_drake.app.cli import _catch_signals, _restore_signals
    from dynmod_drake.harness.runner import build, make_simulator, simulate
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct_fast"]
    built = build(scn)
    seen = []

    def hook(t, _samples):
        seen.append(t)
        if len(seen) == 3:
            _ctrl_c_in_a_weakref_callback()
    sim = make_simulator(scn, built, on_sample=hook)
    previous = _catch_signals()       # dynmod's handlers, as main installs them
    try:
        with pytest.raises(KeyboardInterrupt):
            simulate(sim, built, 1.0)
    finally:
        _restore_signals(previous)
    assert len(seen) == 3 and sim.get_context().get_time() < seen[-1] + 2 * built.signals.period
    again = build(scn)
    simulate(make_simulator(scn, again), again, 0.05)      # the stop was for that command only


def test_a_full_disk_fails_the_run_naming_its_file_and_the_others_go_on(tmp_path, capsys, monkeypatch):
    import errno
    from dynmod_drake.app import cli
    real = np.savez_compressed

    def full(file, **arrays):             # the disk is full when joint_direct_fast writes its log
        if "joint_direct_fast" in str(file) or ".joint_direct_fast." in str(file):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(file, **arrays)
    monkeypatch.setattr(np, "savez_compressed", full)
    out = tmp_path / "out"
    real_json = cli._write_json

    def no_room_for_failures(path, data):
        if path.name == "failed.json":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real_json(path, data)
    monkeypatch.setattr(cli, "_write_json", no_room_for_failures)
    assert main(["reproduce", "joint_direct_fast", "joint_direct_kinematic", "--out", str(out), *SHORT]) == 1
    captured = capsys.readouterr()
    assert f"[Errno 28] No space left on device: '{out / 'joint_direct_fast' / 'log.npz'}'" in captured.out
    assert f"dynmod: could not record the failure of joint_direct_fast in {out / 'joint_direct_fast'}" in captured.err
    assert (out / "joint_direct_kinematic" / "metrics.json").is_file()       # the other run went on
    assert "Traceback" not in captured.err and "total wall time" in captured.out


@pytest.mark.slow
def test_a_file_size_limit_fails_each_run_naming_its_file_no_traceback(tmp_path):
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_500_000, 1_500_000))     # the replay is 2.3 MB
    out = tmp_path / "out"
    proc = _reproduce("joint_direct_fast", "joint_direct_kinematic", "--out", out, *SHORT, preexec_fn=limit)
    stdout, err = proc.communicate(timeout=300)
    assert proc.returncode == 1 and "Traceback" not in err
    failed = json.loads((out / "metrics.json").read_text())["_failed"]
    assert sorted(failed) == ["joint_direct_fast", "joint_direct_kinematic"]
    assert all(f"File too large: '{out / name / 'replay.html'}'" in failed[name] for name in failed)
    assert "total wall time" in stdout and not list(out.glob(".*.partial-*"))


@pytest.mark.parametrize("make", ["a file", "a folder of other files", "metrics.json a folder"])
def test_what_is_not_a_run_where_a_run_goes_is_refused_before_any_run(tmp_path, capsys, make):
    out = tmp_path / "out"
    out.mkdir()
    target = out / "joint_direct_kinematic"
    if make == "a file":
        target.write_text("mine")
    elif make == "a folder of other files":
        target.mkdir()
        (target / "notes.txt").write_text("mine")
    else:
        (target / "metrics.json").mkdir(parents=True)
    _refused(capsys, ["reproduce", "joint_direct_fast", "joint_direct_kinematic", "--out", out, *SHORT],
             "joint_direct_kinematic", "remove it or give another --out")
    assert not (out / "joint_direct_fast").exists()          # no run started
    assert target.is_file() or (target / ("notes.txt" if make != "metrics.json a folder" else "metrics.json")).exists()


@pytest.mark.parametrize("name", ["metrics.json", "report.md"])
def test_a_folder_where_the_command_writes_a_file_is_refused_before_any_run(tmp_path, capsys, name):
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    _refused(capsys, ["reproduce", "joint_direct_fast", "--out", out, *SHORT], out / name)
    assert not (out / "joint_direct_fast").exists()


# --- 4. everything a run needs is checked where the file is read ------------------------------

UR10_ALL_HELD = "hold: {shoulder_pan_joint: 0.0, shoulder_lift_joint: 0.0, elbow_joint: 0.0, " \
                "wrist_1_joint: 0.0, wrist_2_joint: 0.0, wrist_3_joint: 0.0}"


@pytest.mark.parametrize("text, message", [
    (JOINT_DIRECT + "faults: {drop_probability: 1.5}\n", "faults.drop_probability must be a finite number in [0, 1)"),
    (JOINT_DIRECT + "faults: {joint_position_noise: .nan}\n", "faults.joint_position_noise must be a finite number"),
    (JOINT_DIRECT + "faults: {task_noise: 0.001}\n", "faults.task_noise: the task-space sensor's faults need a "
                                                     "task-space controller"),
    (JOINT_DIRECT.replace("task_frame: tool_tip", "task_frame: nowhere"), "robot.task_frame: models/arm3.sdf has "
                                                                         "no frame 'nowhere'"),
    (JOINT_DIRECT + "faults: {seed: -1}\n", "faults.seed must be an integer in [0, 2^53)"),
    # a file that configures no controller: what the swing and the sizing read is checked first
    ("controller: joint_direct\nq0: [.nan, 0, 0]\n", "q0 must be 3 finite numbers, got [nan, 0.0, 0.0]"),
    ("desired: {bias: [0, 0, 0], amplitude: [1, 1, 1], omega: -1}\n", "desired.omega must be a finite number >= 0"),
    ("desired: {bias: [0, 0, 0], amplitude: [1, 1], omega: 1}\n", "desired.amplitude must be 3 finite numbers"),
    ("desired: {bias: [0, 0, 0], amplitude: [1e300, 1, 1], omega: 1}\n",
     "the outer loop's gains sized from the model and desired are not finite"),
    ("desired: {bias: [0, 0, 0], amplitude: [0.1, 0.1, 0.1], omega: 1.0e+200}\n",    # (no numpy warning first)
     "the outer loop's gains sized from the model and desired are not finite"),
    ("desired: {bias: [0, 0, 0], amplitude: [0.1, 0.1, 0.1], omega: 1.0e+100}\n",    # (a Lambda of 0, not a
     "the outer loop's gains sized from the model and desired are not finite"),         # retuned.gains line)
    (JOINT_DIRECT + "faults: {missed_tick_probability: 1.0}\n", "faults.missed_tick_probability"),
    (JOINT_DIRECT + "faults: {drop_probability: 0.1, drop_burst: 0}\n", "faults.drop_burst must be an integer >= 1"),
    (JOINT_DIRECT + "faults: {command_delay_max: 0.05}\n", "faults.command_delay_max (0.05 s) must be below"),
    (JOINT_DIRECT.replace("    period: 0.0005", "    period: 0.0005\n    command_delay_steps: 40000"),
     "robot.vendor.command_delay_steps (40000 vendor ticks = 20 s) must be below the run's duration (20 s)"),
    (_schedule(JOINT_DIRECT, "period: 1.0e300"),
     "schedule.period (1e+300 s) must be below the run's duration (20 s): the outer loop would tick only at t = 0"),
    (JOINT_DIRECT + "faults: {payload_mass: 1.0, payload_body: nobody}\n", "faults.payload_body"),
    (JOINT_DIRECT + "faults: {controller_model: missing.sdf}\n", "faults.controller_model: cannot load"),
    (JOINT_DIRECT + "faults: {controller_mass_scale: 0.0}\n", "faults.controller_mass_scale must be"),
    (JOINT_DIRECT + "faults: {controller_mass_scale: 1.0e308}\n",
     "faults.controller_mass_scale must be a finite number in [0.001, 1000], got 1e+308"),
    (OBSERVER_TRACKING + "faults: {task_delay: 0.0007}\n", "faults.task_delay must be a whole multiple"),
    (_gains(OBSERVER_TRACKING, "a_k0: [3.0, 5.0]"), "gains.a_k0 must be 3 finite"),
    (_gains(OBSERVER_TRACKING, "beta: 0.1"), "gains.beta: Theorem 2 needs beta > 4 gamma / 9"),
    (OBSERVER_TRACKING.replace("\ndesired:", "\ndesired:\n  degrees: true", 1), "desired.degrees"),
    (_schedule(_schedule(JOINT_DIRECT, "jitter: 0.1"), "grid: 0.01"),
     "schedule.grid (0.01 s) must be finer than the jitter"),
    (JOINT_DIRECT.replace("  task_frame: tool_tip", "  task_frame: tool_tip\n  ideal_inner_loop: true"),
     "robot.ideal_inner_loop follows the reference of a pid_position vendor"),
    (JOINT_DIRECT.replace("    type: pi_velocity", "    type: pid_position"), "robot.vendor.K_D: a pid_position "
                                                                         "vendor needs"),
    (_gains(JOINT_DIRECT, "a_d0: [1.0, 2.0]"), "gains.a_d0 must be 19 finite numbers"),
    (re.sub(r"(?ms)^desired:.*?^(?=gains:)", "", JOINT_DIRECT), "desired must give bias, amplitude or phase (3 entries"),
    # what a block's constructor refuses is refused when the file is read, naming the run
    (_schedule(JOINT_DIRECT, "adaptation_period: 0.002") + "diagnostics: {skip_late: true}\n",
     "diagnostics.skip_late is a diagnostic of the one-rate loop (this run has schedule.adaptation_period "
     "= 0.002 s) (in the run joint_direct)"),
    (JOINT_DIRECT + "diagnostics: {skip_late: true}\n", "diagnostics.skip_late acts only with the robust law "
     "(law.type: robust); this run has law.type: paper (in the run joint_direct)"),
    (JOINT_DIRECT + "law: {type: robust}\ndiagnostics: {skip_late: true}\n", "(in the run joint_direct_multirate)"),
    (JOINT_COMPOSITE.replace("type: pi_velocity", "type: pid_position").replace("    K_I: [15.0]",
                                                                                 "    K_I: [15.0]\n    K_D: [1.0]"),
     "controller: joint_composite (composite adaptation, Sec. IV-B) needs a pi_velocity vendor"),
    (_gains(JOINT_COMPOSITE_CF, "Lambda_bar: 0.1"),
     "gains.Lambda (up to 0.5) must not exceed its CF upper bound gains.Lambda_bar = 0.1 "
     "(in the run joint_composite_cf_paper_gains)"),
    (_gains(JOINT_COMPOSITE_CF, "Gamma_bar: 0.2"), "gains.Gamma_d (up to 0.5) must not exceed its CF upper bound"),
    (_gains(JOINT_DIRECT, "Gamma_d: [0.5, 0.5, 0.5]"),
     "gains.Gamma_d must be 1 or 19 finite numbers > 0 (one per base parameter of models/arm3.sdf), got 3"),
    (_gains(JOINT_DIRECT, f"Gamma_d: {[0.5] * 19}"),     # the rigid-body diagnostic has 15 base parameters
     "gains.Gamma_d must be 1 or 15 finite numbers > 0 (one per base parameter of models/arm3.sdf), got 19 "
     "(in the run joint_direct_paper_gains_rigid_body)"),
])
def test_what_would_fail_every_run_is_refused_when_read(text, message):
    with pytest.raises(InputError) as e:
        loads_scenario(text, source="f.yaml")
    assert str(e.value).startswith("f.yaml: ") and message in str(e.value)
    assert "\n" not in str(e.value)


def test_a_command_delay_as_long_as_the_shortened_run_is_refused_before_any_run(tmp_path, capsys):
    """A vendor command delay of 0.5 s runs in a 1 s run and is refused, naming --duration, in a 0.3 s one."""
    path = _file(tmp_path, JOINT_DIRECT.replace("    period: 0.0005", "    period: 0.0005\n    command_delay_steps: 1000"))
    loads_scenario(path.read_text(), source="f.yaml")
    _refused(capsys, ["reproduce", path, "--out", tmp_path / "out", "--jobs", "1", "--duration", "0.3"],
             "bad.yaml: robot.vendor.command_delay_steps (1000 vendor ticks = 0.5 s) must be below the run's "
             "--duration (0.3 s)", "(in the run bad)")
    assert not (tmp_path / "out" / "bad").exists()
    # and an outer period as long as the shortened run (joint_direct's is 20 ms)
    _refused(capsys, ["reproduce", "joint_direct", "--out", tmp_path / "out", "--jobs", "1", "--duration", "0.02"],
             "joint_direct.yaml: schedule.period (0.02 s) must be below the run's --duration (0.02 s)",
             "(in the run joint_direct)")


def test_gamma_d_is_one_gain_per_base_parameter():
    """Gamma_d, the a_d_hat law's gain, is 1 number or one per base parameter of the model
    (19 for the 3-DOF arm), not one per joint; each run's dynamic loop takes it as loaded."""
    from dynmod_drake.control.controller import OuterLoopController, controller_arguments
    diagonal = [0.1 * (k + 1) for k in range(19)]
    without_extra_runs = JOINT_DIRECT.split("\nextra_runs:")[0] + "\n"
    scn = loads_scenario(_gains(without_extra_runs, f"Gamma_d: {diagonal}"), source="f.yaml")
    run = variants(scn)["joint_direct"]
    dyn = OuterLoopController(**controller_arguments(run)).dynamic_loop
    assert np.array_equal(np.diag(dyn.gains(dyn.CreateDefaultContext())["Gamma_d"]), diagonal)


def test_a_model_no_run_can_use_is_refused_when_read(tmp_path):
    held = (EXPERIMENTS_DIR / "ur10_tracking.yaml").read_text()
    held = re.sub(r"hold: \{[^}]*\}", UR10_ALL_HELD, held)
    with pytest.raises(InputError, match="f.yaml: robot.model: .*ur10.urdf has no joint that moves"):
        loads_scenario(held, source="f.yaml")
    free = tmp_path / "free.sdf"    # a link with no joint to the world: welded to it, and then nothing moves
    free.write_text('<?xml version="1.0"?><sdf version="1.9"><model name="m"><link name="body">'
                    "<inertial><mass>1</mass><inertia><ixx>1</ixx><iyy>1</iyy><izz>1</izz></inertia></inertial>"
                    "</link></model></sdf>")
    with pytest.raises(InputError, match="free.sdf has no joint that moves"):
        loads_scenario(JOINT_DIRECT.replace("models/arm3.sdf", str(free)), source="f.yaml")


TWO_LINK = Path(__file__).parent / "data" / "two_link.urdf"
OWN = f"name: own\nduration: 0.2\nq0: [0.1, 0.2]\nrobot:\n  model: {TWO_LINK}\n  vendor: {{type: pi_velocity, bandwidth: 5.0}}\n"


def test_an_extra_runs_own_model_is_checked_where_the_file_is_read(tmp_path, capsys):
    missing = tmp_path / "a.yaml"
    missing.write_text(OWN + f"extra_runs:\n  other: {{robot: {{model: {tmp_path / 'nothere.urdf'}}}}}\n")
    _refused(capsys, ["reproduce", missing, "--out", tmp_path / "out", *SHORT],
             "extra_runs.other.robot.model: cannot load", "nothere.urdf", "(in the run own_other)")
    joints = tmp_path / "b.yaml"
    joints.write_text(OWN + "extra_runs:\n  other: {robot: {model: models/arm3.sdf}}\n")
    _refused(capsys, ["reproduce", joints, "--out", tmp_path / "out", *SHORT],
             "extra_runs.other.robot.model: the run's robot (models/arm3.sdf) drives 3 joints",
             "must drive as many joints")
    held = tmp_path / "c.yaml"                   # the same file, a joint held: named as what changed
    held.write_text(OWN + "extra_runs:\n  other: {robot: {hold: {elbow: 0.1}}}\n")
    _refused(capsys, ["reproduce", held, "--out", tmp_path / "out", *SHORT],
             "extra_runs.other.robot.joints/hold: the run's robot", "drives 1 joints")
    assert not (tmp_path / "out").exists()


def test_a_task_space_controller_on_another_model_takes_its_known_kinematics(tmp_path, capsys):
    """kinematics left out: the model's own (x and J of robot.task_frame); the
    paper arm's a_k = [l2, l3, lE] given for a robot of other joints: refused."""
    text = (f"name: own\nduration: 0.2\ncontroller: observer_tracking\nq0: [0.1, 0.2]\nrobot:\n  model: {TWO_LINK}\n"
            "  task_frame: lower\n  vendor: {type: pi_velocity, bandwidth: 5.0}\n"
            "desired: {bias: [0.3, 0.0, 0.8], amplitude: [0.05, 0.0, 0.05], omega: 1.0, phase: [0.0, 0.0, 1.57]}\n")
    assert loads_scenario(text).kinematics == "known"
    by_package = text.replace(f"  model: {TWO_LINK}\n", f"  model: package://mine/{TWO_LINK.name}\n"
                                                           f"  packages: {{mine: {TWO_LINK.parent}}}\n")
    assert loads_scenario(by_package).kinematics == "known"          # the same file, named through a package
    assert load_scenario(EXPERIMENTS_DIR / "observer_tracking.yaml").kinematics == "arm3"     # the paper arm's
    path = tmp_path / "own.yaml"
    path.write_text(text + "kinematics: arm3\n")
    _refused(capsys, ["reproduce", path, "--out", tmp_path / "out", *SHORT],
             "kinematics: 'arm3' is the paper's 3-DOF arm", "drives 2 joints", "give kinematics: known")


def test_an_extra_run_that_switches_to_a_task_space_controller_takes_its_models_kinematics(tmp_path, capsys):
    """The default is each run's: a joint-space file on another model whose extra runs are task space;
    their errors (m) get figures of their own and are compared with each other only."""
    task = ("    controller: observer_tracking\n    robot: {task_frame: lower}\n"
            "    desired: {bias: [0.3, 0.0, 0.8], amplitude: [0.05, 0.0, 0.05], omega: 1.0, phase: [0.0, 0.0, 1.57]}\n")
    text = OWN + "extra_runs:\n  task:\n" + task + "  task_kinematic:\n" + task + "    kinematic_baseline: true\n"
    runs = variants(loads_scenario(text))
    assert runs["own_task"].kinematics == runs["own_task_kinematic"].kinematics == "known"
    assert runs["own"].kinematics == "arm3"               # a joint-space run: not read
    with pytest.raises(InputError, match="kinematics: 'arm3' is the paper's 3-DOF arm.*in the run own_task"):
        loads_scenario(text.replace("robot: {task_frame: lower}", "robot: {task_frame: lower}\n    kinematics: arm3", 1))
    path = tmp_path / "own.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["reproduce", *(f"{path}::{run}" for run in ("own", "own_kinematic", "own_task", "own_task_kinematic")),
                 "--out", str(out), *SHORT]) == 0
    for run in ("own_task", "own_task_kinematic"):
        assert json.loads((out / run / "metrics.json").read_text())["units"] == "m"
    assert (out / "own" / "comparison.png").is_file() and (out / "own" / "comparison_task.png").is_file()
    report = (out / "report.md").read_text()
    assert "own/comparison_task.png" in report and "| own_task | ok; errors in m |" in report
    assert "\n## own\n" in report          # a file without figures: no empty "()" after its name
    # a kinematic baseline is compared with the proposed run of its own kind of error only
    assert _counterpart("own", "own_task_kinematic", runs) == "own_task"
    assert _counterpart("own", "own_kinematic", runs) == "own"
    alone = variants(loads_scenario(OWN + "extra_runs:\n  task_kinematic:\n" + task + "    kinematic_baseline: true\n"))
    assert _counterpart("own", "own_task_kinematic", alone) is None


def test_dynmod_run_of_a_run_without_a_robot_is_refused(tmp_path, capsys):
    _refused(capsys, ["run", EXPERIMENTS_DIR / "ur10_tracking.yaml", "--name", "ur10_tracking_kinematic_ideal",
                      "--robot", "sim", "--dry-run", "--duration", "0.2", "--out", tmp_path / "out"],
             "robot.ideal_inner_loop: the run ur10_tracking_kinematic_ideal replaces the robot")


def test_a_run_without_a_replay_says_so_on_its_line(tmp_path, capsys):
    """A visual mesh the replay cannot load: the run stands (its model's
    dynamics do not need it), and its console line says it has no replay."""
    model = tmp_path / "meshy.urdf"
    model.write_text(TWO_LINK.read_text().replace(
        '<link name="upper">', '<link name="upper"><visual><geometry><mesh filename="missing_box.obj"/></geometry>'
        '</visual>', 1))
    path = _file(tmp_path, OWN.replace(str(TWO_LINK), str(model)), "own")
    assert main(["reproduce", f"{path}::own", "--out", str(tmp_path / "out"), "--jobs", "1", "--duration", "0.05"]) == 0
    lines = capsys.readouterr().out.splitlines()
    run = next(i for i, line in enumerate(lines) if line.startswith("own "))
    assert lines[run + 1].strip().startswith("no replay: ")
    assert json.loads((tmp_path / "out" / "own" / "metrics.json").read_text())["replay"]["file"] is None


def test_a_dry_run_with_a_lockstep_comparison_is_refused(tmp_path, capsys):
    _refused(capsys, ["run", EXPERIMENTS_DIR / "joint_direct.yaml", "--robot", "sim", "--dry-run", "--lockstep",
                      "--out", tmp_path / "out"], "--lockstep compares the tracking", "a --dry-run moves nothing")
    assert not (tmp_path / "out").exists()


@pytest.mark.filterwarnings("ignore:.*have no actuator in the file")
def test_an_effort_limit_of_zero_is_refused_by_a_drive_that_applies_the_limits_and_taken_as_none_otherwise(
        tmp_path, capsys):
    """<limit effort="0"> (example-robot-data's double pendulum: a
    placeholder; Drake adds no actuator for it): the actuator dynmod adds
    has no effort limit, a drive that applies the model's limits refuses it
    naming the joint (it would hold the joint still), and with
    ``robot.limits: false`` the run goes (as for a velocity limit of 0)."""
    from dynmod_drake.models import load_model
    model = tmp_path / "zero.urdf"
    for transmission in (True, False):         # with a transmission or without, the same
        text = TWO_LINK.read_text() if transmission else re.sub(r"<transmission.*?</transmission>", "",
                                                                TWO_LINK.read_text(), flags=re.S)
        model.write_text(text.replace('effort="100"', 'effort="0"', 1))
        with pytest.warns(UserWarning, match=r"the effort limit 0 of \['shoulder'\], a placeholder, taken as none"):
            plant, info = load_model(str(model))
        assert info["zero_effort"] == ["shoulder"]
        assert [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()
                if plant.get_joint_actuator(i).joint().name() == "shoulder"] == [np.inf]
    assert main(["robots", str(model)]) == 0
    path = _file(tmp_path, OWN.replace(str(TWO_LINK), str(model)), "own")
    _refused(capsys, ["reproduce", path, "--out", tmp_path / "out", *SHORT],
             "gives the joint shoulder an effort limit of 0 (often a placeholder)", "robot.limits: false")
    path.write_text(path.read_text().replace("\nrobot:\n", "\nrobot:\n  limits: false\n", 1))
    assert "limits: false" in path.read_text()
    assert main(["reproduce", f"{path}::own", "--out", str(tmp_path / "out"), *SHORT]) == 0


# --- 5. dynmod run: its numbers, and no safety function that a number switches off -----------

@pytest.mark.parametrize("argv, message", [
    (["--duration", "nan"], "argument --duration: must be a finite number of seconds > 0, got 'nan'"),
    (["--duration", "-1"], "argument --duration: must be a finite number of seconds > 0, got '-1'"),
    (["--period", "-0.002"], "argument --period: must be a finite number of seconds > 0, got '-0.002'"),
    (["--speed-acceleration", "nan"], "argument --speed-acceleration: must be a finite number > 0, got 'nan'"),
    (["--speed-acceleration", "0"], "argument --speed-acceleration: must be a finite number > 0, got '0'"),
])
def test_dynmod_run_options_are_checked(capsys, argv, message):
    with pytest.raises(SystemExit) as stop:
        main(["run", str(EXPERIMENTS_DIR / "joint_direct.yaml"), "--robot", "sim"] + argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.slow
def test_a_model_warning_of_dynmod_run_is_one_line_in_dynmods_words(tmp_path):
    """Not Python's 'models.py:NNN: ModelWarning' with its source line, once more from the simulated robot's process."""
    model = tmp_path / "bare.urdf"
    model.write_text(re.sub(r"<transmission.*?</transmission>", "", TWO_LINK.read_text(), flags=re.S))
    path = _file(tmp_path, OWN.replace(str(TWO_LINK), str(model)), "own")
    done = subprocess.run([sys.executable, "-m", "dynmod_drake.app.cli", "run", str(path), "--robot", "sim",
                           "--duration", "0.1", "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    err = done.stderr.splitlines()
    said = [line for line in err if "have no actuator in the file" in line]
    assert len(said) == 1 and said[0].startswith("dynmod: warning: "), err


@pytest.mark.filterwarnings("ignore:.*have no actuator in the file")
def test_a_model_of_more_than_six_joints_is_refused_by_the_ur_commands_before_anything_listens(tmp_path, capsys):
    inertial = '<inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ' \
               'ixy="0" ixz="0" iyz="0"/></inertial>'
    links = "".join(f'<link name="l{i}">{inertial}</link>' for i in range(1, 8))
    joints = "".join(f'<joint name="j{i}" type="revolute"><parent link="{"world" if i == 1 else f"l{i - 1}"}"/>'
                     f'<child link="l{i}"/><origin xyz="0 0 0.2"/><axis xyz="0 {i % 2} {1 - i % 2}"/>'
                     '<limit lower="-3" upper="3" effort="100" velocity="3"/></joint>' for i in range(1, 8))
    model = tmp_path / "seven.urdf"
    model.write_text(f'<robot name="seven"><link name="world"/>{links}{joints}</robot>')
    path = _file(tmp_path, OWN.replace(str(TWO_LINK), str(model)).replace("q0: [0.1, 0.2]", "q0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]"), "seven")
    for argv in (["ursim", path], ["run", path, "--robot", "ur", "--host", "127.0.0.1", "--out", tmp_path / "o"]):
        _refused(capsys, argv, "seven.urdf has 7 joints; a UR arm has 6")


def test_dynmod_run_shorter_than_one_outer_period_is_refused_and_a_longer_one_runs(tmp_path, capsys):
    """joint_direct: robot period 2 ms, outer period 20 ms."""
    _refused(capsys, ["run", EXPERIMENTS_DIR / "joint_direct.yaml", "--robot", "sim", "--duration", "0.001",
                      "--out", tmp_path / "out"], "--duration 0.001 s is shorter than one robot period")
    _refused(capsys, ["run", EXPERIMENTS_DIR / "joint_direct.yaml", "--robot", "sim", "--duration", "0.02",
                      "--out", tmp_path / "out"], "schedule.period (0.02 s) must be below the run's duration",
             "tick only at t = 0")
    assert main(["run", str(EXPERIMENTS_DIR / "joint_direct.yaml"), "--robot", "sim", "--duration", "0.022",
                 "--out", str(tmp_path / "out")]) == 0
    # 11 periods, each run or (a loaded machine's late robot clock) missed; more only after a stall
    # longer than the outer period (its excess is dropped by the controller's clock)
    run, missed = re.search(r"(\d+) periods of 2 ms, (\d+) missed", capsys.readouterr().out).groups()
    assert int(run) + int(missed) >= 11 and int(run) >= 2


def test_dynmod_run_refuses_before_it_connects(tmp_path, capsys):
    jd = EXPERIMENTS_DIR / "joint_direct.yaml"
    _refused(capsys, ["run", jd, "--robot", "ur"], "--robot ur needs --host ADDRESS")
    _refused(capsys, ["run", jd, "--robot", "sim", "--host", "127.0.0.1"], "--host is the address of a real robot")
    _refused(capsys, ["run", jd, "--robot", "sim", "--period", "0.003", "--out", tmp_path],
             "--period 0.003: the controller's tick grid")
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    _refused(capsys, ["run", jd, "--robot", "sim", "--out", a_file], f"--out {a_file}: is a file")
    # a real robot's commands are clamped to the model file's limits: the arm's file has no velocity limits
    _refused(capsys, ["run", jd, "--robot", "ur", "--host", "127.0.0.1", "--out", tmp_path],
             "robot.model: models/arm3.sdf gives no velocity limit")
    # ur_rtde's speedJ takes at most 40 rad/s^2 (it would raise at the first command, the script uploaded);
    # the rehearsal robot takes more (a lockstep comparison's acceleration that never binds)
    velocity_ur10 = EXPERIMENTS_DIR / "examples" / "ur10_joint_direct.yaml"
    _refused(capsys, ["run", velocity_ur10, "--robot", "ur", "--host", "127.0.0.1", "--speed-acceleration", "1000",
                      "--dry-run", "--out", tmp_path], "--speed-acceleration) must be at most 40 rad/s^2 on a UR")


#: (field, a value that switches its safety function off or is outside what ur_rtde takes)
SAFETY = [("watchdog_frequency", "0.0"), ("watchdog_frequency", ".inf"), ("watchdog_frequency", "1000.0"),
          ("velocity_limit_scale", ".inf"), ("velocity_limit_scale", "2.0"), ("velocity_limit_scale", "0.0"),
          ("start_tolerance", "10.0"), ("start_tolerance", "0.0"), ("rest_velocity", "1.0e9"),
          ("stop_deceleration", "0.0"), ("stop_deceleration", "-10.0"), ("speed_acceleration", ".nan"),
          ("servo_lookahead", "1.0"), ("servo_gain", "5.0"), ("robot_period", "-0.002")]


@pytest.mark.parametrize("field, value", SAFETY)
def test_no_number_switches_a_safety_function_off(field, value):
    with pytest.raises(InputError, match=rf"^f.yaml: hardware\.{field} must be"):
        loads_scenario(JOINT_DIRECT + f"hardware: {{{field}: {value}}}\n", source="f.yaml")


# --- 6. no silently wrong result ---------------------------------------------------------------

def test_a_model_failure_is_a_failure_with_its_cause_not_a_divergence(tmp_path):
    from dynmod_drake.harness.runner import SimulationFailed, run
    text = (ROOT / "models" / "arm3.sdf").read_text()
    i = text.index('<link name="link3">')
    j = text.index("</link>", text.index('<link name="tool">'))
    massless = re.sub(r"<(i[xyz][xyz])>[^<]*</\1>", r"<\1>0</\1>",
                      re.sub(r"<mass>[^<]*</mass>", "<mass>0</mass>", text[i:j]))
    model = tmp_path / "massless.sdf"
    model.write_text(text[:i] + massless + text[j:].replace(
        "<drake:rotor_inertia>0.1</drake:rotor_inertia>", "<drake:rotor_inertia>0</drake:rotor_inertia>"))
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct_kinematic"]
    with pytest.raises(InputError, match="mass matrix that is not positive definite"):     # when read
        loads_scenario(JOINT_DIRECT.replace("models/arm3.sdf", str(model)), source="f.yaml")
    # a run that gets there all the same (the Python API, a model singular away from q = 0): the simulation's
    # failure, not "diverged at 0.000 s"
    import dynmod_drake.harness.recipes as recipes
    real = recipes.validate
    try:
        recipes.validate = lambda *a, **k: None
        scn.robot.model, scn.duration = str(model), 0.1
        from dynmod_drake.harness import scenarios
        scenarios._model_facts.cache_clear()
        with pytest.raises(SimulationFailed, match="failed at t = 0.0000 s with a finite state.*not positive-definite"):
            run(scn)
    finally:
        recipes.validate = real


@pytest.mark.parametrize("text", ["duration: 20.0\nduration: 5.0\n", "gains: {Lambda: [1.0], Lambda: [2.0]}\n"])
def test_a_key_given_twice_is_refused(text):
    with pytest.raises(InputError, match="malformed YAML at line .*is given twice"):
        loads_scenario(JOINT_DIRECT.replace("duration: 20.0\n", "") + text, source="f.yaml")


@pytest.mark.parametrize("field", ["schedule.jitter_seed", "faults.seed"])
def test_a_seed_is_an_integer_held_exactly(field):
    for seed in (2 ** 53, 2 ** 53 + 1, 10 ** 22, -1, 1.5):
        bad = (_schedule(_schedule(JOINT_DIRECT, "jitter: 0.1"), f"jitter_seed: {seed}") if field.startswith("schedule")
               else JOINT_DIRECT + f"faults: {{seed: {seed}}}\n")
        with pytest.raises(InputError, match=rf"^f.yaml: {field} must be an integer in \[0, 2\^53\), got "):
            loads_scenario(bad, source="f.yaml")
    two = [config_hash(variants(loads_scenario(JOINT_DIRECT + f"faults: {{seed: {s}}}\n"))["joint_direct"])
           for s in (2 ** 53 - 1, 2 ** 53 - 2)]
    assert two[0] != two[1]


# --- 7. the Python API checks what the loader checks, with its messages --------------------------

def _loader_message(tmp_path, section, line):
    path = _file(tmp_path, _section(JOINT_DIRECT, section, line))
    with pytest.raises(InputError) as e:
        load_scenario(path)
    return str(e.value)[len(f"{path}: "):]


@pytest.mark.parametrize("section, field, api, text", [
    ("schedule", "period", "0.02", 'period: "0.02"'), ("gains", "Lambda", [True], "Lambda: [true]"),
    ("gains", "Lambda", ["0.5"], 'Lambda: ["0.5"]'), ("law", "type", "fancy", "type: fancy"),
    ("schedule", "jitter_seed", 1.5, "jitter_seed: 1.5"), ("gains", "K1", [1.0, 2.0], "K1: [1.0, 2.0]"),
    ("gains", "coulomb_columns", 1, "coulomb_columns: 1"),
    ("diagnostics", "law_integration", "fancy", "law_integration: fancy"),
    ("schedule", "adaptation_period", -0.002, "adaptation_period: -0.002"),
])
def test_the_controller_says_what_the_loader_says(tmp_path, section, field, api, text):
    from dynmod_drake.control.controller import OuterLoopController, controller_arguments
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct"]
    setattr(scn, section, type(getattr(scn, section))(**{field: api}))
    with pytest.raises(InputError) as e:
        OuterLoopController(**controller_arguments(scn))
    assert str(e.value) == _loader_message(tmp_path, section, text)


def test_the_python_api_refuses_what_is_not_gains_or_a_target():
    from dynmod_drake.control.controller import OuterLoopController
    from dynmod_drake.control.trajectories import Sinusoid
    with pytest.raises(InputError, match="gains must be a Gains .*got 'robust'"):
        OuterLoopController(controller="joint_direct", model="models/arm3.sdf", gains="robust",
                            desired=Sinusoid(bias=[0.0] * 3))
    for bad in (dict(bias=[np.nan, 0.0, 0.0]), dict(omega=np.nan, bias=[0.0]), dict(bias=[0.0, 0.0], amplitude=[1.0]),
                dict(degrees=1)):
        with pytest.raises(InputError, match="Sinusoid"):       # when it is made, not at t = 0
            Sinusoid(**bad)


def test_run_of_a_scenario_checks_it_as_the_loader(tmp_path):
    from dynmod_drake.harness.runner import run
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct"]
    scn.duration = float("nan")
    with pytest.raises(InputError, match=r"^scenario: duration must be a finite number > 0, got nan$"):
        run(scn)


def test_the_python_api_of_the_robot_and_its_model_names_what_is_wrong():
    """What a user builds by hand (README, "Your own robot") is checked as the
    loader checks a file, each error naming the argument."""
    from dynmod_drake import ClosedArchitectureRobot, RobotModel, load_plant
    from dynmod_drake.control.sizing import sized_controller
    from dynmod_drake.control.trajectories import Sinusoid, swing
    from dynmod_drake.models import ModelError
    with pytest.raises(ModelError, match="joints must be a list of joint names, got 'shoulder'"):
        RobotModel(str(TWO_LINK), joints="shoulder")
    with pytest.raises(ModelError, match="rotor_inertia must be a list of numbers, got 0.5"):
        RobotModel(str(TWO_LINK), rotor_inertia=0.5)
    with pytest.raises(ModelError, match="hold.elbow must be a finite number, got 'abc'"):
        RobotModel(str(TWO_LINK), hold={"elbow": "abc"})
    for value in (float("nan"), float("inf")):      # never a joint welded at NaN
        with pytest.raises(ModelError, match=f"hold.elbow must be a finite number, got {value}"):
            RobotModel(str(TWO_LINK), hold={"elbow": value})
        with pytest.raises(ModelError, match=re.escape(f"base_pose[5] must be a finite number, got {value}")):
            RobotModel(str(TWO_LINK), base_pose=[0.0] * 5 + [value])
    with pytest.raises(ValueError, match="time_step must be a finite number of seconds >= 0"):
        load_plant(str(TWO_LINK), time_step=-1.0)
    for vendor, text in (({"K_P": ["30"], "K_I": [15.0]}, "vendor K_P must be 1 or 2 finite numbers > 0"),
                         ({"K_P": [30.0] * 5, "K_I": [15.0]}, "vendor K_P must be 1 or 2 finite numbers"),
                         ({"K_P": [30.0], "K_I": [15.0], "period": 0.0}, "vendor period must be a positive finite")):
        with pytest.raises(ValueError, match=re.escape(text)):
            ClosedArchitectureRobot(load_plant(str(TWO_LINK)), vendor=dict(type="pi_velocity", **vendor))
    desired = swing([0.1, 0.2])
    with pytest.raises(ValueError, match="period must be a positive finite number, got 0"):
        sized_controller(str(TWO_LINK), desired, period=0)
    with pytest.raises(ValueError, match="desired gives 3 joints, the model drives 2"):
        sized_controller(str(TWO_LINK), Sinusoid(bias=[0.0] * 3, amplitude=[0.1] * 3, omega=1.0))
    with pytest.raises(ValueError, match="swing: lower must have 1 or one entry per joint of q0 \\(2\\), got 3"):
        swing([0.1, 0.2], lower=[-1.0] * 3)
    assert swing([0.1, 0.2], lower=-1.0, upper=1.0) == swing([0.1, 0.2], lower=[-1.0] * 2, upper=[1.0] * 2)


def test_the_python_api_names_a_wrong_argument_of_the_second_round():
    """Each one was an AttributeError, a numpy or dict error, or a DivergedError from a constructor."""
    from dynmod_drake import ClosedArchitectureRobot, Gains, OuterLoopController, load_plant
    from dynmod_drake.control.trajectories import swing
    from dynmod_drake.harness.runner import run
    with pytest.raises(TypeError, match="plant must be a finalized MultibodyPlant .*got '.*two_link.urdf'"):
        ClosedArchitectureRobot(str(TWO_LINK))
    with pytest.raises(TypeError, match="vendor must be a dict with 'type' .*got 'pi_velocity'"):
        ClosedArchitectureRobot(load_plant(str(TWO_LINK)), vendor="pi_velocity")
    one = ClosedArchitectureRobot(load_plant(str(TWO_LINK)), vendor=dict(type="pi_velocity", K_P=[3.0], K_I=[1.5]))
    every = ClosedArchitectureRobot(load_plant(str(TWO_LINK)), vendor=dict(type="pi_velocity", K_P=[3.0] * 2,
                                                                          K_I=[1.5] * 2))
    def moved(robot):            # one gain per vendor is every joint's: the same motion
        from pydrake.systems.analysis import Simulator
        robot.get_input_port(0).FixValue(context := robot.CreateDefaultContext(), [0.3, -0.2])
        simulator = Simulator(robot, context)
        simulator.AdvanceTo(0.05)
        return robot.GetOutputPort("state_measured").Eval(context)
    np.testing.assert_array_equal(moved(one), moved(every))
    with pytest.raises(ValueError, match="swing: q0 must be a list of finite numbers .*got 'abc'"):
        swing("abc")
    with pytest.raises(ValueError, match="swing: q0 must be a list of finite numbers"):
        swing(np.zeros((2, 2)))            # not four joints
    assert len(swing(0.1).bias) == 1
    for name in ("amplitude", "omega"):
        with pytest.raises(ValueError, match=f"swing: {name} must be a finite number >= 0, got nan"):
            swing([0.0], **{name: float("nan")})
    arm, desired = "models/arm3.sdf", swing([0.0] * 3)
    OuterLoopController(controller="joint_direct", model=arm, desired=desired, gains=Gains(a_d0=np.zeros(19)))
    OuterLoopController(controller="joint_direct", model=arm, desired=desired, gains=Gains(Gamma_d=[1e308]))
    from dynmod_drake.control.trajectories import Sinusoid
    from dynmod_drake.models import ModelError
    with pytest.raises(ModelError, match=r"held_joints must be a mapping \{joint: position\}, got \['joint3'\]"):
        OuterLoopController(controller="joint_direct", model=arm, desired=desired, held_joints=["joint3"])
    with pytest.raises(ValueError, match=r"check_at must be 3 finite numbers, got \[0.0, 0.0\]"):
        OuterLoopController(controller="observer_tracking", model=arm, check_at=[0.0, 0.0],
                            desired=Sinusoid(bias=[1.0, 1.0, 0.0], amplitude=[0.1, 0.1, 0.0]))
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct"]
    scn.schedule = None
    with pytest.raises(InputError, match="^scenario: schedule must be a ScheduleConfig .*got None$"):
        run(scn)


def test_from_scenario_of_a_path_says_it_takes_a_scenario():
    from dynmod_drake.control.controller import OuterLoopController
    with pytest.raises(TypeError, match="from_scenario takes a Scenario .*load_scenario"):
        OuterLoopController.from_scenario(str(EXPERIMENTS_DIR / "joint_direct.yaml"))


def test_from_scenario_takes_a_keyword_in_place_of_the_scenarios(monkeypatch):
    """A keyword argument of the constructor replaces the scenario's (before:
    "dict() got multiple values for keyword argument 'desired'")."""
    from dynmod_drake.control.controller import OuterLoopController
    from dynmod_drake.models import RobotModel
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct"]
    assert not OuterLoopController.from_scenario(scn).HasInputPort("desired")
    assert OuterLoopController.from_scenario(scn, desired=None).HasInputPort("desired")
    model = RobotModel(scn.robot.model)
    limits = lambda c: {getattr(c.GetSubsystemByName(s.get_name()), "_limit", None)     # noqa: E731
                        for s in c.GetSystems()} - {None}
    assert limits(OuterLoopController.from_scenario(scn)) == {scn.divergence_limit}
    with monkeypatch.context() as m:       # the model given is the one used: the scenario's is not even read
        m.setattr(RobotModel, "from_config", classmethod(lambda cls, robot: pytest.fail("read the scenario's model")))
        assert limits(OuterLoopController.from_scenario(scn, model=model, error_limit=0.5)) == {0.5}


# --- 8. one line naming the file or the option, exit 2, no traceback --------------------------

@pytest.mark.parametrize("content, message", [
    (b"", "the scenario file is empty"), (b"# only a comment\n", "the scenario file is empty"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "is a binary file"),
    (b"name: caf\xe9\n", "is not UTF-8 text (byte 0xe9 at offset 9)"),
    ("name: mine\n".encode("utf-16"), "is UTF-16 text (its byte order mark says so); a scenario file is "
                                             "read as UTF-8: save it so"),
    ("name: mine\n".encode("utf-32"), "is UTF-32 text"),
    (b"description: " + b"[" * 5000 + b"]" * 5000 + b"\n", "malformed YAML: nested too deeply"),
    (b"schedule: {jitter_seed: 1" + b"0" * 5000 + b"}\n", "malformed YAML"),
])
def test_a_file_that_is_no_scenario_is_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "x.yaml"
    path.write_bytes(content)
    _refused(capsys, ["reproduce", path, "--out", tmp_path / "out"], f"{path}: {message}")


def test_a_folder_or_a_missing_file_named_like_a_scenario_is_one_line(tmp_path, capsys):
    (tmp_path / "d.yaml").mkdir()
    _refused(capsys, ["reproduce", tmp_path / "d.yaml"], f"{tmp_path / 'd.yaml'}: is a folder, not a scenario file")
    err = _refused(capsys, ["reproduce", tmp_path / "nope.yaml"], f"{tmp_path / 'nope.yaml'}: cannot read")
    assert len(err) < 200
    _refused(capsys, ["run", tmp_path / "nope.yaml", "--robot", "sim"], f"{tmp_path / 'nope.yaml'}: cannot read")


@pytest.mark.parametrize("address, message", [
    ("tcp://127.0.0.1:notaport", "argument --scheduler: must be the address of a Dask scheduler"),
    ("tcp://127.0.0.1", "argument --scheduler: must be the address of a Dask scheduler"),
    ("tcp://127.0.0.1:1", "--scheduler tcp://127.0.0.1:1: no Dask scheduler answers there (nothing listens"),
])
def test_a_bad_scheduler_address_is_one_line(tmp_path, capsys, address, message):
    start = time.time()
    try:
        code = main(["reproduce", "joint_direct_fast", "--scheduler", address, "--out", str(tmp_path),
                     "--duration", "0.05"])
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert time.time() - start < (5 if "nothing listens" in message else 40)   # a refusal: at once, no timeout


def test_the_rehearsal_robot_reports_its_failure_without_a_traceback(capfd):
    from dynmod_drake.hardware.simur import SimulatedUR, server_error
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct"]
    with SimulatedUR(scn) as ur:
        ur.control.speedJ([0.1] * 6, float("nan"), 0.002)      # a NaN acceleration reaches the simulated arm
        deadline = time.time() + 60
        while ur.control.isProgramRunning() and time.time() < deadline:
            time.sleep(0.05)
        running = ur.control.isProgramRunning()
        calls = ur.close()
    assert not running and "NaN" in server_error(calls)
    assert "Traceback" not in capfd.readouterr().err


def test_a_lock_file_that_is_a_folder_and_a_dangling_link_are_one_line(tmp_path, capsys):
    (tmp_path / "out" / ".dynmod.lock").mkdir(parents=True)
    _refused(capsys, ["reproduce", "joint_direct_kinematic", *SHORT, "--out", tmp_path / "out"],
             f"cannot open its lock file {tmp_path / 'out' / '.dynmod.lock'} (Is a directory)")
    (tmp_path / "link").symlink_to(tmp_path / "missing")
    _refused(capsys, ["reproduce", "joint_direct_kinematic", *SHORT, "--out", tmp_path / "link"],
             f"is a symbolic link to {tmp_path / 'missing'}, which does not exist")



def test_an_out_through_a_loop_of_symbolic_links_is_one_line_for_every_command(tmp_path, capsys):
    """pathlib's resolve() raised a RuntimeError for such a path (an internal error, exit 1)."""
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    for argv in (["reproduce", "joint_direct_kinematic", *SHORT], ["run", "joint_direct", "--robot", "sim"],
                 ["map", "outer_rate", "--quick"], ["faults"], ["robustness"]):
        for out in (tmp_path / "loop", tmp_path / "loop" / "x"):
            _refused(capsys, [*argv, "--out", out], f"--out {out}: a loop of symbolic links (give a folder)")
    _refused(capsys, ["bench", "--out", tmp_path / "loop"], "a loop of symbolic links (give a file)")
    _refused(capsys, ["reproduce", "joint_direct_kinematic", *SHORT, "--out", tmp_path / "loop" / ".." / "x"],
             "a loop of symbolic links")          # (its .. taken as the system takes it: through the loop)
    assert not (tmp_path / "x").exists()
    assert (tmp_path / "loop").is_symlink()          # not replaced by a file


def test_an_empty_out_is_refused_by_every_command_that_takes_one(capsys):
    """convert printed its result (--out "" taken as no --out) and bench named the working folder."""
    for argv in (["reproduce", "joint_direct_kinematic", *SHORT], ["run", "joint_direct", "--robot", "sim"],
                 ["map", "outer_rate", "--quick"], ["faults"], ["robustness"], ["bench"],
                 ["convert", str(EXPERIMENTS_DIR / "joint_direct.yaml")]):
        _refused(capsys, [*argv, "--out", ""], "dynmod: error: --out: an empty path (give a ")

@pytest.mark.slow
def test_a_scenario_file_named_in_the_working_directory_is_a_file_whatever_its_suffix(tmp_path, monkeypatch):
    from dynmod_drake.app.cli import _resolve
    monkeypatch.chdir(tmp_path)
    for name in ("my.YAML", "myscenario"):
        _file(tmp_path, JOINT_DIRECT, "mine", file=name)
        (path, runs), = _resolve([name, "mine_kinematic"])
        assert path == (tmp_path / name).resolve() and "mine_kinematic" in runs
    # and the command runs it (the file without a suffix, the one only its existence tells apart)
    assert main(["reproduce", "myscenario", "mine_kinematic", "--out", "out", *SHORT]) == 0
    assert (tmp_path / "out" / "mine_kinematic" / "metrics.json").is_file()


def test_an_unknown_name_is_one_short_line_with_the_close_ones(capsys):
    _refused(capsys, ["reproduce", "joint_drect"], "unknown experiment 'joint_drect'; did you mean joint_direct",
             "dynmod list")
    assert len(capsys.readouterr().err) < 400


def test_convert_of_an_earlier_period_that_is_not_a_number_is_one_line(tmp_path, capsys):
    old = (Path(__file__).parent / "data" / "earlier_layout_joint_direct.yaml").read_text()
    path = tmp_path / "old.yaml"
    path.write_text(old.replace("  period: 0.02\n", "  period: abc\n  law_substeps: 4\n", 1))
    _refused(capsys, ["convert", path], "schedule.period (a period of the earlier layout's gains) must be a finite "
                                        "number > 0, got 'abc'")


@pytest.mark.slow
def test_a_command_started_with_its_output_closed_runs_and_writes_its_files(tmp_path):
    """stdout (or stderr) closed when the command starts (``>&-``, some job
    runners): Python has no stream there; the command runs, writes its
    files and exits 0 (before: a traceback and exit 120, nothing written)."""
    import shlex
    cli = f"{shlex.quote(sys.executable)} -m dynmod_drake.app.cli"
    done = subprocess.run(["bash", "-c", f"{cli} list >&-"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    # all three closed: each becomes /dev/null, so no file the command opens later takes descriptor 0, 1
    # or 2 (what a C library writes to 2 would go into it)
    probe = (f"from dynmod_drake.app.cli import _closed_streams_to_devnull as f; f(); import os; "
             f"fd = os.open({str(tmp_path / 'x')!r}, os.O_CREAT | os.O_WRONLY); "
             f"open({str(tmp_path / 'fd')!r}, 'w').write(str(fd))")
    done = subprocess.run(["bash", "-c", f"{shlex.quote(sys.executable)} -c {shlex.quote(probe)} <&- >&- 2>&-"],
                          cwd=ROOT, timeout=120)
    assert done.returncode == 0 and int((tmp_path / "fd").read_text()) > 2
    out = tmp_path / "out"
    done = subprocess.run(["bash", "-c", f"{cli} reproduce joint_direct_kinematic --duration 0.05 --jobs 1 "
                                         f"--out {shlex.quote(str(out))} >&- 2>&-"], cwd=ROOT, timeout=300)
    assert done.returncode == 0 and (out / "joint_direct_kinematic" / "metrics.json").is_file()
    assert (out / "report.md").is_file()


def test_a_pipe_closed_before_the_buffered_output_is_written_loses_nothing(tmp_path, monkeypatch):
    """stdout a buffered pipe whose reader is gone (a shell's ``| head -1``
    that has exited): the command goes on, and neither its lines nor what is
    still buffered when it returns fail it (Python's flush at exit included)."""
    read, write = os.pipe()
    os.close(read)
    stream = open(write, "w", buffering=1 << 16)
    monkeypatch.setattr(sys, "stdout", stream)
    out = tmp_path / "out"
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), *SHORT]) == 0
    assert sys.stdout is stream
    stream.write("more than the buffer held\n" * 100)
    stream.flush()                                # the pipe's descriptor now leads nowhere: no BrokenPipeError
    monkeypatch.undo()
    stream.close()
    assert (out / "report.md").is_file() and "joint_direct_kinematic" in json.loads((out / "metrics.json").read_text())


@pytest.mark.slow
def test_a_reader_that_stops_reading_loses_nothing(tmp_path):
    """``dynmod reproduce ... | head -1``: the pipe closed after the first line;
    the command goes on, writes every run, metrics.json and report.md, no error."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "dynmod_drake.app.cli", "reproduce", "joint_direct", "--out", str(out),
                             *SHORT], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    proc.stdout.readline()
    proc.stdout.close()
    with proc.stderr:
        err = proc.stderr.read()
    assert proc.wait(240) == 0 and err == ""
    assert (out / "report.md").is_file() and "joint_direct_kinematic" in json.loads((out / "metrics.json").read_text())


# --- 9. a large file -----------------------------------------------------------------------------

@pytest.mark.slow
def test_a_large_file_is_refused_and_a_file_is_parsed_once(tmp_path, capsys, monkeypatch):
    big = tmp_path / "big.yaml"
    big.write_text(JOINT_DIRECT.replace("description: >-", "description: " + "x" * 10_000_000 + "\nfigures2: >-", 1))
    start = time.time()
    _refused(capsys, ["reproduce", big, "--out", tmp_path / "out"], f"{big}: the scenario file has 10.0 MB; at most 1 MB")
    assert time.time() - start < 10
    from dynmod_drake.harness import scenarios
    parsed = []
    real = scenarios._parse
    monkeypatch.setattr(scenarios, "_parse", lambda text, source: parsed.append(source) or real(text, source))
    path = _file(tmp_path, JOINT_DIRECT, "once")
    assert main(["reproduce", str(path), "--out", str(tmp_path / "out"), *SHORT]) == 0
    assert parsed.count(path) == 1     # one parse for the plan, the five runs, their hashes and the report


def test_dynmod_robots_names_the_file_not_its_placeholder(tmp_path, capsys):
    """A model dynmod robots cannot take: the line names the file (once), not the usage's MODEL."""
    inertial = ("<inertial><mass>1</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz><ixy>0</ixy>"
                "<ixz>0</ixz><iyz>0</iyz></inertia></inertial>")
    joint = '<joint name="{}" type="revolute"><parent>{}</parent><child>{}</child><axis><xyz>0 1 0</xyz></axis></joint>'
    model = tmp_path / "loop.sdf"
    model.write_text(f'<?xml version="1.0"?><sdf version="1.7"><model name="loop">'
                     f'<link name="a">{inertial}</link><link name="b">{inertial}</link>'
                     + joint.format("j1", "world", "a") + joint.format("j2", "a", "b")
                     + joint.format("j3", "world", "b") + "</model></sdf>")
    line = _refused(capsys, ["robots", model], f"{model}: joint 'j3' closes a kinematic loop")
    assert "MODEL" not in line and line.count(str(model)) == 1
    line = _refused(capsys, ["robots", tmp_path / "absent.urdf"], "model file not found")
    assert "MODEL" not in line


def test_a_model_attribute_drake_cannot_read_is_one_line_in_every_command(tmp_path, capsys):
    """A xacro leftover in a URDF attribute (``xyz="$(optenv X 0 0 1)"``, as
    pybullet's husky.urdf has): Drake's parser raises a ValueError; dynmod
    robots and dynmod reproduce both say it in one line, exit 2."""
    text = TWO_LINK.read_text().replace('<origin xyz="0 0 -0.5"/>', '<origin xyz="$(optenv ARM_XYZ 0 0 -0.5)"/>')
    model = tmp_path / "xacro_leftover.urdf"
    model.write_text(text)
    _refused(capsys, ["robots", model], "Drake cannot parse", "Expected 3 values for attribute xyz")
    path = _file(tmp_path, OWN.replace(str(TWO_LINK), str(model)), "leftover")
    _refused(capsys, ["reproduce", path, "--out", tmp_path / "out"], "Expected 3 values for attribute xyz")


def test_a_zero_velocity_limit_is_refused_where_the_drive_applies_it(tmp_path, capsys):
    """``<limit velocity="0">`` (a placeholder of some description packages):
    the simulated drive saturates each velocity command at the limit, so the
    joint could not move; refused in one line naming it, unless robot.limits
    is off (or the vendor takes positions); dynmod run refuses it too."""
    model = tmp_path / "still.urdf"
    model.write_text(TWO_LINK.read_text().replace('velocity="3"', 'velocity="0"', 1))
    own = OWN.replace(str(TWO_LINK), str(model))
    path = _file(tmp_path, own, "still")
    line = _refused(capsys, ["reproduce", path, "--out", tmp_path / "out"],
                    "gives the joint shoulder a velocity limit of 0", "robot.limits: false")
    assert "elbow" not in line
    _refused(capsys, ["run", path, "--robot", "sim", "--out", tmp_path / "out"], "velocity limit of 0")
    assert not (tmp_path / "out").exists()
    free = _file(tmp_path, own.replace("robot:\n", "robot:\n  limits: false\n"), "free")
    from dynmod_drake.harness.scenarios import load_scenario
    assert load_scenario(free).robot.limits is False      # loads: nothing saturates the commands
    from dynmod_drake.hardware.session import check_command_limits
    with pytest.raises(InputError, match="gives the joint shoulder a velocity limit of 0"):
        check_command_limits(load_scenario(free))


@pytest.mark.parametrize("field, value", [
    ("controller", "joint_foo"), ("kinematics", "bogus"), ("task_feedback", "bogus"),
    ("baseline_q_r", "bogus"), ("kinematic_baseline", "no"), ("kinematic_baseline", 1)])
def test_the_controllers_choices_are_refused_by_the_api_with_the_loaders_message(tmp_path, field, value):
    """OuterLoopController takes what a file takes: a text where a flag goes (kinematic_baseline="no"
    built the kinematic controller) or an unknown choice is refused with the loader's own line."""
    import yaml
    from dynmod_drake import OuterLoopController
    data = yaml.safe_load(OBSERVER_TRACKING)
    data[field] = value
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as loader:
        load_scenario(path)
    assert str(loader.value).startswith(f"{path}: {field} ")
    with pytest.raises(InputError) as api:
        OuterLoopController.from_scenario(load_scenario(EXPERIMENTS_DIR / "observer_tracking.yaml"),
                                          **{field: value})
    assert str(api.value) == str(loader.value)[len(f"{path}: "):]


# --- the eighth round's probes (docs/reliability.md, section 10) ---------------------------------

_PENDULUM = """
 <model name="{name}">
  <pose>{x} 0 0 0 0 0</pose>
  <link name="base"><inertial><mass>1</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz></inertia>
  </inertial></link>
  <link name="l1"><pose>0 0 0.5 0 0 0</pose><inertial><mass>1</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy>
  <izz>0.1</izz></inertia></inertial></link>
  <joint name="fix" type="fixed"><parent>world</parent><child>base</child></joint>
  <joint name="{joint}" type="revolute"><parent>base</parent><child>l1</child><axis><xyz>0 1 0</xyz></axis></joint>
 </model>"""


def test_a_world_of_two_models_each_welded_by_its_own_joint_loads(tmp_path, capsys):
    """An SDFormat <world> of two models, each attached by a fixed joint of the same name (joint names
    are unique within a model only): its roots are attached (dynmod welded one again, and Drake's
    AddJoint failed: exit 1); a driven joint's name in both models is refused in one line."""
    from dynmod_drake import RobotModel, load_plant
    world = '<?xml version="1.0"?><sdf version="1.9"><world name="w">{}</world></sdf>'
    two = tmp_path / "two.sdf"
    two.write_text(world.format(_PENDULUM.format(name="a", x=0, joint="j1")
                                + _PENDULUM.format(name="b", x=1, joint="J")))
    plant = load_plant(RobotModel(str(two)))
    assert plant.num_positions() == 2 and plant.num_bodies() == 5          # the world and four links, all attached
    assert main(["robots", str(two)]) == 0
    capsys.readouterr()
    same = tmp_path / "same.sdf"
    same.write_text(world.format(_PENDULUM.format(name="a", x=0, joint="j1")
                                 + _PENDULUM.format(name="b", x=1, joint="j1")))
    _refused(capsys, ["robots", same], "the joint name 'j1' is in more than one model", "(a, b)")
    weld = tmp_path / "weld.sdf"          # a driven joint's name that is another model's weld
    weld.write_text(world.format(_PENDULUM.format(name="a", x=0, joint="j1")
                                 + _PENDULUM.format(name="b", x=1, joint="J").replace('name="fix"', 'name="j1"')))
    _refused(capsys, ["robots", weld], "the joint name 'j1' is in more than one model", "(a, b)")


def test_the_robots_switches_take_true_or_false_only():
    """A text where a switch of the simulated robot goes (``limits="false"``, ``holding="no"``) was
    read as True: the drive's limits or the holding start switched on by a word meaning off. Each is
    refused as the loader refuses robot.limits and robot.start_holding."""
    from dynmod_drake import ClosedArchitectureRobot, RobotModel, load_plant
    from dynmod_drake.control.regressors import DynamicRegressor
    from dynmod_drake.models import ARM3_SDF
    from dynmod_drake.robot.flexible import FlexibleJointRobot
    vendor = {"type": "pi_velocity", "period": 0.0005, "K_P": [30.0], "K_I": [15.0]}

    def robot(**kw):
        return ClosedArchitectureRobot(load_plant(RobotModel(str(ARM3_SDF))), motor_gain=[60, 30, 10],
                                       vendor=vendor, **kw)

    for name, value in (("limits", "false"), ("joint_sensors", "no"), ("limits", 0)):
        with pytest.raises(InputError, match=f"^{name} must be true or false, got "):
            robot(**{name: value})
        with pytest.raises(InputError, match=f"^{name} must be true or false"):
            FlexibleJointRobot(load_plant(RobotModel(str(ARM3_SDF))), motor_gain=[60, 30, 10], stiffness=1e4,
                               rotor_damping=0.3, vendor=vendor, **{name: value})
    rigid = robot()
    with pytest.raises(InputError, match="^holding must be true or false, got 'no'"):
        rigid.set_initial_state(rigid.CreateDefaultContext(), [0.0, 0.0, 0.0], holding="no")
    rigid.set_initial_state(rigid.CreateDefaultContext(), [0.0, 0.0, 0.0], holding=np.True_)    # numpy's bool: one
    for name in ("coulomb", "base"):
        with pytest.raises(InputError, match=f"^{name} must be true or false"):
            DynamicRegressor(load_plant(RobotModel(str(ARM3_SDF))), **{name: "yes"})


def test_a_zero_dimensional_array_is_one_number_not_a_list():
    """``np.array(0.01)`` (what a reduction of an array gives) where a list of numbers goes: the
    checks called len() of it (TypeError); it is refused as a plain number is there, naming the
    field, in the constructor, set_gains and Sinusoid alike."""
    import dataclasses
    from dynmod_drake import OuterLoopController, Sinusoid
    scn = load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml")
    for name in ("Lambda", "K_c"):
        refused = rf"^gains\.{name} must be 1 or 3 finite numbers > 0, got array\(0\.01\)"
        with pytest.raises(InputError, match=refused):
            OuterLoopController.from_scenario(scn, gains=dataclasses.replace(scn.gains, **{name: np.array(0.01)}))
    controller = OuterLoopController.from_scenario(scn)
    with pytest.raises(InputError, match=r"^gains\.Lambda must be 1 or 3 finite numbers > 0, got array\(0\.01\)"):
        controller.set_gains(controller.CreateDefaultContext(), dataclasses.replace(scn.gains,
                                                                                    Lambda=np.array(0.01)))
    with pytest.raises(InputError, match=r"^Sinusoid\.bias must be finite numbers, got array\(0\.3\)"):
        Sinusoid(bias=np.array(0.3), amplitude=np.array(0.1), omega=1.0, phase=np.array(0.0))
    Sinusoid(bias=np.array([0.3]), amplitude=np.array([0.1]), omega=1.0, phase=np.array([0.0]))   # 1-D: a list


def test_a_misspelt_run_of_a_file_of_300_runs_is_a_short_line(tmp_path, capsys):
    """A user's sweep written out as 300 extra runs: FILE::RUN of a name it lacks lists the close
    names and a few of its runs, not all 300 (a line of 3400 characters)."""
    text = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text().replace("name: joint_direct", "name: mine")
    text = text.replace("models/arm3.sdf", str(EXPERIMENTS_DIR.parent / "models" / "arm3.sdf"))
    extra = "".join(f"  x{i}: {{on_demand: true, gains: {{alpha_bar: {1 + i / 1000}}}}}\n" for i in range(300))
    path = tmp_path / "mine.yaml"
    path.write_text(text.replace("\nextra_runs:\n", "\nextra_runs:\n" + extra, 1))
    runs = list(scenario_runs(path))
    assert len(runs) > 300 and "mine_x299" in runs
    line = _refused(capsys, ["reproduce", f"{path}::mine_x2999", "--out", tmp_path / "out"],
                    "has no run 'mine_x2999'; did you mean", f"(its runs: {', '.join(runs[:12])}, "
                    f"and {len(runs) - 12} more)")
    assert len(line) < 600, line



def test_a_run_folder_that_cannot_be_removed_is_named_whole(tmp_path, capsys, monkeypatch):
    """--force over a kept run on a read-only mount: the failure named 'replay.html' alone, with
    shutil's source line (exit 1, as a bug); now one line naming --out and the whole path, exit 2 as
    an --out that cannot be written. (A read-only mount is simulated: this test may run as root,
    whom permissions do not stop; os.unlink fails as it does there.)"""
    import errno
    import shutil as _shutil
    out = tmp_path / "out"
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), *SHORT]) == 0
    before = sorted(p.name for p in (out / "joint_direct_kinematic").iterdir())
    unlink = os.unlink

    def read_only(path, *args, **kwargs):        # every file of the run (shutil passes a name and dir_fd)
        if Path(path).name not in before:
            return unlink(path, *args, **kwargs)
        raise OSError(errno.EROFS, "Read-only file system", path)
    monkeypatch.setattr(_shutil.os, "unlink", read_only)
    capsys.readouterr()
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), "--jobs", "1", "--duration", "0.1",
                 "--force"]) == 2
    monkeypatch.setattr(_shutil.os, "unlink", unlink)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"dynmod: error: --out {out}: cannot remove the run "
                                                  "joint_direct_kinematic of another configuration"), err
    assert "(Read-only file system: " + str(out / "joint_direct_kinematic") in err, err
    assert sorted(p.name for p in (out / "joint_direct_kinematic").iterdir()) == before      # nothing lost


def test_run_on_a_ur_without_ur_rtde_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """An installed dynmod without ur_rtde: --robot ur said "pip install -e '.[ur]'" (a checkout's
    advice) after claiming --out, exit 1; now refused first, in one line saying what to install."""
    from dynmod_drake.hardware import ur
    monkeypatch.setattr(ur, "installed", lambda: False)
    line = _refused(capsys, ["run", "experiments/examples/ur10_joint_direct.yaml", "--robot", "ur", "--host",
                             "127.0.0.1", "--out", tmp_path / "out"], "pip install ur-rtde (in a checkout")
    assert line.startswith("dynmod: error: --robot ur needs ur_rtde, the pip package ur-rtde, which is not installed")
    assert not (tmp_path / "out").exists()


def test_a_robot_refuses_a_discrete_plant_and_another_robots_plant():
    """ClosedArchitectureRobot simulates a continuous plant: a discrete one (time_step 0.001) ran
    at its own step under the 0.5 ms vendor; one plant given to two robots ended in Drake's
    "already been built into a different Diagram" (after the second had changed the first's
    actuators' limits). Each is refused naming the plant, before anything is changed (so is a bad
    coulomb with limits=False). FlexibleJointRobot simulates a copy of the plant: it may share."""
    from dynmod_drake import ClosedArchitectureRobot, RobotModel, load_plant
    from dynmod_drake.models import ARM3_SDF
    from dynmod_drake.robot.flexible import FlexibleJointRobot
    vendor = {"type": "pi_velocity", "period": 0.0005, "K_P": [30.0], "K_I": [15.0]}
    with pytest.raises(ValueError, match=r"^plant must be continuous .*time_step 0\.001 s"):
        ClosedArchitectureRobot(load_plant(RobotModel(str(ARM3_SDF)), time_step=0.001), motor_gain=[60, 30, 10],
                                vendor=vendor)
    plant = load_plant(RobotModel(str(ARM3_SDF)))
    ClosedArchitectureRobot(plant, motor_gain=[60, 30, 10], vendor=vendor)
    efforts = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
    with pytest.raises(ValueError, match="^plant is the plant of another robot already"):
        ClosedArchitectureRobot(plant, motor_gain=[60, 30, 10], vendor=vendor, limits=False)
    with pytest.raises(InputError, match="^coulomb must be 3 finite numbers >= 0"):    # checked before the change
        ClosedArchitectureRobot(load_plant(RobotModel(str(ARM3_SDF))), motor_gain=[60, 30, 10], vendor=vendor,
                                limits=False, coulomb=[-1.0, 0.0, 0.0])
    assert [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()] == efforts
    FlexibleJointRobot(plant, motor_gain=[60, 30, 10], stiffness=1e4, rotor_damping=0.3, vendor=vendor)  # a copy



def test_the_robots_numbers_are_numbers_and_check_at_is_configurations():
    """motor_gain=['60', '30', '10'] (numpy read the texts), [True] * 3 (a gain of 1) and
    coulomb=['1', '1', '1'] were taken as numbers; check_at of another width or with NaN ended the
    interpreter in Drake's SetPositions. Each is refused naming the argument."""
    from dynmod_drake import ClosedArchitectureRobot, RobotModel, load_plant
    from dynmod_drake.models import ARM3_SDF
    vendor = {"type": "pi_velocity", "period": 0.0005, "K_P": [30.0], "K_I": [15.0]}

    def robot(**kw):
        return ClosedArchitectureRobot(load_plant(RobotModel(str(ARM3_SDF))), vendor=vendor,
                                       **{"motor_gain": [60, 30, 10], **kw})

    for motor_gain in (["60", "30", "10"], [True] * 3, [60.0, 30.0]):
        with pytest.raises(InputError, match=r"^motor_gain must be 3 finite numbers > 0, got "):
            robot(motor_gain=motor_gain)
    with pytest.raises(InputError, match=r"^coulomb must be 3 finite numbers >= 0, got \['1', '1', '1'\]"):
        robot(coulomb=["1", "1", "1"])
    for check_at in (np.zeros((2, 5)), [[0.0, np.nan, 0.0]], "q0", []):
        with pytest.raises(ValueError, match=r"^check_at must be a configuration of the 3 joints"):
            robot(check_at=check_at)
    robot(check_at=[0.1, 0.2, 0.3])                        # one configuration
    robot(check_at=[[0.1, 0.2, 0.3], [0.0, 0.5, -0.5]])    # rows of them


def test_a_map_duration_a_cell_cannot_run_for_is_refused_before_any_cell(tmp_path, capsys):
    """dynmod map two_rate --duration 0.1: its 0.2 s cells failed one by one as rows of the map
    (exit 0), where dynmod reproduce refuses that duration before any run. Refused the same way."""
    line = _refused(capsys, ["map", "two_rate", "--quick", "--duration", "0.1", "--workers", "1", "--out",
                             tmp_path / "out"], "map two_rate with --duration 0.1: ",
                    "schedule.period (0.2 s) must be below the run's duration (0.1 s)")
    assert "|period=0.2" in line and not (tmp_path / "out").exists()
    # and it says which duration works: the longest outer period of its cells (the map's own file)
    assert line.rstrip().endswith("its cells need a --duration above 0.2 s")
    from dynmod_drake.studies import maps
    from dynmod_drake.validation import InputError
    assert max(cell["set"]["schedule.period"] for cell in maps.MAPS["two_rate"].cells(quick=True)) == 0.2
    with pytest.raises(InputError, match="above 0.2 s"):
        maps.check_duration(["two_rate"], quick=True, duration=0.2)
    maps.check_duration(["two_rate"], quick=True, duration=0.21)


def test_a_path_with_a_line_break_is_still_one_line(tmp_path, capsys):
    """A file or --out named with a newline split the one-line message in two."""
    _refused(capsys, ["reproduce", str(tmp_path / "no\nsuch.yaml"), "--out", tmp_path / "out"], "no\\nsuch.yaml")
    (tmp_path / "f\nile").write_text("")
    _refused(capsys, ["reproduce", "joint_direct", "--out", tmp_path / "f\nile"], "f\\nile")


def test_an_mjcf_free_joint_is_named_where_its_body_is_welded(tmp_path):
    """An MJCF base on <freejoint/> at pos 0 0 0.5: Drake leaves it free, dynmod welds it at
    robot.base_pose; the warning said so without the free joint or that its pos was not kept (as it
    says for a URDF floating joint). <joint type="free"> too."""
    from dynmod_drake import RobotModel, load_plant
    from dynmod_drake.models import ModelWarning
    body = ('<mujoco model="m"><worldbody><body name="base" pos="0 0 0.5">{}'
            '<inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/><body name="l1" pos="0 0 0.3">'
            '<joint name="j1" type="hinge" axis="0 1 0"/><inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>'
            '</body></body></worldbody></mujoco>')
    for free in ("<freejoint/>", '<joint name="f" type="free"/>'):
        path = tmp_path / "free.xml"
        # (and a note of Drake's on an attribute it ignores: its text did not take the file's place)
        path.write_text(body.format(free).replace('type="hinge"', 'type="hinge" frictionloss="0.1"'))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            load_plant(RobotModel(str(path)))
        said = [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]
        assert any(re.search(r"the root body 'base' not attached to the world: welded .* \(the file's floating "
                             r"joint of 'base' is no joint in Drake, and its pos 0 0 0.5 is not kept", m) for m in said), said


def test_two_run_results_compare_by_their_values():
    """result == pickle.loads(pickle.dumps(result)) raised numpy's "truth value of an array is
    ambiguous" (the dataclass's own == over a dict of arrays). Equal: every name, metric and
    logged value, NaN equal to NaN; unequal: one logged value or one metric changed."""
    import copy
    import pickle
    from dynmod_drake.harness.runner import RunResult, run
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, at_duration, load_scenario, variants
    scn = at_duration(variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct"], 0.1)
    result = run(scn)
    assert result == pickle.loads(pickle.dumps(result))
    again = run(scn)                 # the same simulation; its metrics' wall times are its own
    assert result != again and result.log.keys() == again.log.keys()
    again.metrics = dict(again.metrics, **{k: v for k, v in result.metrics.items() if "seconds" in k})
    assert result == again, [k for k in result.metrics if result.metrics[k] != again.metrics[k]]
    other = copy.deepcopy(result)
    other.log["state"][-1, 0] += 1e-15
    assert result != other
    other = copy.deepcopy(result)
    other.metrics["final_error"] = float(np.float64(result.metrics["final_error"]))   # a float of the same value
    assert result == other
    other.metrics["final_error"] *= 1 + 1e-15
    assert result != other
    nan = RunResult("d", {"final_error": float("nan"), "rms": [1.0, float("nan")]}, {"t": np.array([0.0, np.nan])})
    assert nan == pickle.loads(pickle.dumps(nan)) and nan != RunResult("d", {"final_error": 1.0}, nan.log)
    assert result != "joint_direct" and RunResult("a", {}, {}) != RunResult("b", {}, {})


def test_a_run_too_long_to_compute_and_a_period_too_short_to_tell_are_refused(tmp_path, capsys):
    """duration: 1e300 (or robot.vendor.period: 1e-13) loaded and ran without a word until a
    Ctrl-C; robot.vendor.period: 1e-15 was refused as an unstable K_P whose "largest stable"
    value is 0. More than scenarios.MOST_STEPS steps is refused, naming the steps; a period whose
    loop's growth rounds to 1 is refused as the period's."""
    from dynmod_drake import ClosedArchitectureRobot, load_plant
    from dynmod_drake.harness.scenarios import (EXPERIMENTS_DIR, MOST_STEPS, at_duration, check_fits_run,
                                                load_scenario, variants)
    from dynmod_drake.models import ARM3_SDF
    from dynmod_drake.robot.closed import PeriodTooShort
    for name, text, words in (
            ("long", "duration: 1.0e+300\n", "the run's duration (1e+300 s) is 2e+303 steps of 0.0005 s"),
            ("fine", "robot:\n  vendor: {period: 1.0e-13}\n", "the run's duration (20 s) is 2e+14 steps of 1e-13 s"),
            ("round", "robot:\n  vendor: {period: 1.0e-15}\n", "robot.vendor.period: vendor period 1e-15 s: the "
                                                                "vendor loop's growth per tick rounds to 1")):
        path = tmp_path / f"{name}.yaml"
        path.write_text(f"name: {name}\n" + text)
        _refused(capsys, ["reproduce", path, "--jobs", "1", "--out", tmp_path / "out"], words)
    _refused(capsys, ["reproduce", "joint_direct", "--duration", "1e9", "--out", tmp_path / "out"],
             "the run's --duration (1e+09 s) is 2e+12 steps")
    assert not (tmp_path / "out").exists()
    _refused(capsys, ["robustness", "--robust-duration", "1e9", "--out", tmp_path / "out"],
             "the run's --robust-duration (1e+09 s) is 2e+12 steps")        # before the pairs run
    assert not (tmp_path / "out").exists()
    run = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct"]   # 0.5 ms steps
    assert MOST_STEPS == 1e10
    check_fits_run(at_duration(run, 5e6))                             # 1e10 steps of 0.5 ms: the limit runs
    with pytest.raises(InputError, match="more than 1e\\+10: days of computing"):
        check_fits_run(at_duration(run, 5.00001e6))
    with pytest.raises(PeriodTooShort, match="rounds to 1"):          # the API says it as the file does
        ClosedArchitectureRobot(load_plant(ARM3_SDF), vendor=dict(type="pi_velocity", period=1e-15, K_P=[30.0],
                                                                  K_I=[15.0]))
    ClosedArchitectureRobot(load_plant(ARM3_SDF), vendor=dict(type="pi_velocity", period=1e-12, K_P=[30.0],
                                                              K_I=[15.0]))


def test_a_loop_that_rounds_to_one_names_what_makes_it(tmp_path, capsys):
    """A growth per tick of 1 to rounding is the period's only if the same gains at a real servo
    loop's period are told from 1: K_I: [1e-20] at 0.5 ms was blamed on the period (review of
    the ninth round's mend); gains of 0 are refused as > 0, by the file and the API alike (the
    API took K_I = 0 as far as the loop's check)."""
    from dynmod_drake import ClosedArchitectureRobot, load_plant
    from dynmod_drake.models import ARM3_SDF
    from dynmod_drake.robot.closed import GainsTooSmall
    path = tmp_path / "tiny.yaml"
    path.write_text("name: tiny\nrobot:\n  vendor: {K_I: [1.0e-20]}\n")
    line = _refused(capsys, ["reproduce", path, "--out", tmp_path / "out"], "tiny.yaml: robot.vendor: the vendor's "
                    "0.5 ms loop does not decay within the floating-point resolution", "K_I [1e-20, 1e-20, 1e-20]")
    assert "period" not in line.split("robot.vendor")[1].split(":")[0]
    path.write_text("name: kd0\nrobot:\n  vendor: {type: pid_position, K_P: [15.0], K_I: [10.0], K_D: [0.0]}\n")
    _refused(capsys, ["reproduce", path, "--out", tmp_path / "out"], "robot.vendor.K_D must be 1 or 3 finite "
             "numbers > 0, got [0.0]")
    plant = load_plant(ARM3_SDF)
    for vendor in (dict(type="pi_velocity", K_P=[30.0], K_I=[0.0]),
                   dict(type="pid_position", K_P=[15.0], K_I=[10.0], K_D=[0.0])):
        with pytest.raises(InputError, match=r"must be 1 or 3 finite numbers > 0, got \[0.0\]"):
            ClosedArchitectureRobot(plant, vendor=vendor)
    with pytest.raises(GainsTooSmall, match="a gain too small to act in a tick"):
        ClosedArchitectureRobot(load_plant(ARM3_SDF), vendor=dict(type="pi_velocity", K_P=[30.0], K_I=[1e-20]))
