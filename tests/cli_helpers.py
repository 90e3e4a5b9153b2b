"""The command line as the robustness tests drive it: in this process (`call`), in a subprocess
(`cli`), in its own session (`spawn`) or on a terminal (`Terminal`), with the short scenario
(`short`) and the session's FMUs (`fmu_dir`)."""
from __future__ import annotations

import contextlib
import io
import itertools
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from master.cli import main

SHORT = "[run]\nd_out = 0.6\nref_speed_kmh = 20.0\n"
FAST = ["--dt", "5e-4", "--step", "5e-4", "--step-far", "0"]  # every step exchanged: the Ctrl-C tests catch the loops
ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("robust") / "short.toml"
    path.write_text(SHORT)
    return str(path)


@pytest.fixture(scope="module")
def fmu_dir(fmus_built):
    return str(Path(fmus_built["vehicle"]).parent)


def cli(*argv, timeout=900):
    """Run ``mbej-cosim ARGV`` in a subprocess: (exit status, stdout, stderr, seconds)."""
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "master.cli", *map(str, argv)], capture_output=True, text=True,
                       timeout=timeout, env=ENV, stdin=subprocess.DEVNULL)
    return p.returncode, p.stdout, p.stderr, time.monotonic() - t0


def _default_sigint():
    """In the child: SIGINT's default action.  A shell starts background jobs with SIGINT ignored,
    and an ignored SIGINT is inherited (and respected: `master.process.interrupt`); the tests send it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def spawn(*argv, **kw):
    """``mbej-cosim ARGV`` started in its own session (a signal to its process group is what
    Ctrl-C sends; this test process is not in it)."""
    return subprocess.Popen([sys.executable, "-m", "master.cli", *map(str, argv)], env=ENV, start_new_session=True,
                            stdin=subprocess.DEVNULL, preexec_fn=_default_sigint, **kw)


class Terminal:
    """A command whose stderr is a terminal (a pty, so progress bars show), in its own session
    (a signal to its process group is what Ctrl-C sends; this test process is not in it)."""

    def __init__(self, *argv):
        master, slave = pty.openpty()
        self.proc = spawn(*argv, stdout=subprocess.PIPE, stderr=slave)
        os.close(slave)
        self.fd, self.err = master, b""

    def read(self, timeout):
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if ready:
            try:
                chunk = os.read(self.fd, 65536)
            except OSError:  # the child closed the terminal
                return False
            if not chunk:
                return False
            self.err += chunk
        return True

    def wait_for(self, pattern, timeout=900):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            self.read(0.02)
            if re.search(pattern, self.err):
                return True
        return False

    def ctrl_c(self):
        os.killpg(self.proc.pid, signal.SIGINT)

    def finish(self, timeout=900):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.read(0.05):
            if self.proc.poll() is not None and not select.select([self.fd], [], [], 0.05)[0]:
                break
        out = self.proc.communicate(timeout=max(1.0, deadline - time.monotonic()))[0].decode()
        os.close(self.fd)
        return self.proc.returncode, out, self.err.decode(errors="replace")


def _session_processes(sid):
    """Pids of the live processes of session ``sid`` (Linux /proc; zombies left out)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(entry.name))
    return pids




def call(*argv):
    """``main(ARGV)`` in this process: (exit status, stdout, stderr); argparse's exit is a status."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def _case_base(tmp_path_factory):
    return tmp_path_factory.mktemp("matrix"), itertools.count()


@pytest.fixture
def case_dir(_case_base):
    """A fresh empty folder per matrix case, under one folder for the module: pytest's tmp_path
    costs ~0.1 s per test here (it lists a base folder holding a thousand others)."""
    base, counter = _case_base
    d = base / f"c{next(counter)}"
    d.mkdir()
    return d
