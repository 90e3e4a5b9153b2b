"""What a long computation tells a terminal while it runs.

The library reports to a *progress sink* it is given (None: nobody listens), the command line
decides whether there is one: a job names each phase (``sink.phase(name, total)``: the crossing,
the reference run, with their simulated durations), the runs' time loops report the simulated
time now and then (``sink.update(t)``, through an `observers.ProgressReport`) and the job closes
the sink at the end (``sink.close()``).  ``mbej-cosim`` makes a `TerminalProgress` (tqdm bars on
stderr) only when stderr is a terminal (`for_terminal`), so pipes, files and tests get no bars.
"""
from __future__ import annotations

import os
import sys


class TerminalProgress:
    """One tqdm bar per phase on ``file`` (stderr), in simulated seconds, with tqdm's own
    estimate of the time left."""

    def __init__(self, file=None):
        self.file = file or sys.stderr
        self.bar = None

    def phase(self, name, total=None):
        from tqdm import tqdm

        self.close()
        if total is None:
            print(f"{name} ...", file=self.file, flush=True)
            return
        fmt = "{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s simulated [{elapsed}<{remaining}]"
        try:  # a terminal that reports no size (0 x 0: a bare pty) gets 100 x 24: tqdm would hide the bar
            size = os.get_terminal_size(self.file.fileno())
            width, height = size.columns or 100, size.lines or 24
        except (AttributeError, ValueError, OSError):
            width, height = 100, 24
        self.bar = tqdm(total=float(total), desc=name, file=self.file, bar_format=fmt, mininterval=0.25,
                        leave=False, ncols=width, nrows=height)

    def update(self, t):
        bar = self.bar
        if bar is not None and t > bar.n:
            bar.update(min(t, bar.total) - bar.n)

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def for_terminal(stream=None):
    """A `TerminalProgress` if ``stream`` (default stderr) is a terminal, else None."""
    stream = stream or sys.stderr
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    return TerminalProgress(stream) if tty else None
