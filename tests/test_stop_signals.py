"""A stop (Ctrl-C, SIGTERM) at the edges of a command, in processes of their own: while Python
still imports the command line, while the Dask workers start, and while the process exits
(docs/reliability.md, section 3). The rest of the stop's promises: tests/test_reliability.py."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _default_sigint():
    """Ctrl-C as on a terminal: a test run started in the background of a shell ignores SIGINT,
    and its children would inherit that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow           # seven short commands
def test_a_stop_in_the_first_seconds_is_one_line_and_its_exit_code(tmp_path):
    """Ctrl-C or SIGTERM while the command line is still importing (pydrake, numba, Dask: a second
    or more) or starting its workers: a traceback of the import, pydrake's critical line of an
    interrupted initialization, an ImportError, or Dask's AssertionError at exit of a cluster whose
    workers were starting. Now one line and 128 + the signal, at every moment (the console script's
    entry catches the signals before it imports anything)."""
    assert subprocess.run([sys.executable, "-c", "import sys, dynmod_drake.app.entry; "
                           "print(sorted(m for m in ('pydrake', 'numba', 'numpy') if m in sys.modules))"],
                          capture_output=True, text=True, check=True).stdout.strip() == "[]"
    code = "import sys; from dynmod_drake.app.entry import main; sys.exit(main(sys.argv[1:]))"
    seen = []
    for i, delay in enumerate((0.2, 0.4, 0.7, 1.0, 1.4, 1.8, 2.3)):
        sig = (signal.SIGINT, signal.SIGTERM)[i % 2]
        proc = subprocess.Popen([sys.executable, "-c", code, "reproduce", "joint_direct", "--duration", "0.2",
                                 "--jobs", "2", "--out", str(tmp_path / f"out{i}")],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_default_sigint)
        time.sleep(delay)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        seen.append((delay, sig, proc.returncode, err))
    for delay, sig, returncode, err in seen:
        assert returncode == 128 + sig and err.count("\n") == 1 and err.startswith("dynmod: interrupted"), \
            (delay, sig, returncode, err[-2000:])


@pytest.mark.slow           # eight short commands
def test_a_stop_while_the_process_exits_changes_nothing():
    """Ctrl-C just after the command's last line (Python's logging shutting down at exit) printed a
    KeyboardInterrupt traceback with exit code 0, or ended the process by SIGINT without a word
    (Python puts its handlers back to the default while it finalizes). Sent 0-20 ms after the last
    byte of `dynmod list`: exit 0 and nothing on stderr, or (the command still returning) the one
    line and 130."""
    code = "import sys; from dynmod_drake.app.entry import main; sys.exit(main())"
    command = [sys.executable, "-c", code, "list"]
    whole = subprocess.run(command, capture_output=True, check=True, cwd=ROOT).stdout
    outcomes = []
    for delay in (0.0, 0.001, 0.002, 0.004, 0.007, 0.01, 0.015, 0.02):
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
                                preexec_fn=_default_sigint)
        got = b""
        while len(got) < len(whole):
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                break
            got += chunk
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        outcomes.append((delay, proc.returncode, err.decode()))
    for delay, returncode, err in outcomes:
        assert (returncode, err) in ((0, ""), (130, "dynmod: interrupted\n")), (delay, returncode, err)
