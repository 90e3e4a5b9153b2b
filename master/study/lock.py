"""One study or fit per ``--out`` at a time (issue 29: two studies started 0.5 s apart on one --out
both exited 0 and left interleaved, unreadable lines in runs.jsonl).

`lock_out` takes an exclusive ``flock`` on ``<out>/.mbej-cosim.lock`` and writes its pid and command
into it; a second command on the same folder is refused (ScenarioError, exit 2) naming the pid
that holds it.  The kernel drops the lock when its holder dies, however it dies (``kill -9`` too),
so a lock file left by a dead process is taken over (and said so).  The holder removes the file at
exit; a command that opened the file just before it was removed sees that it locked a removed
file and tries again.
"""
from __future__ import annotations

import atexit
import os
import sys
from pathlib import Path

LOCK_NAME = ".mbej-cosim.lock"
_HELD = {}  # lock path -> file descriptor held by this process


def _read(fd):
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return os.read(fd, 200).decode("utf-8", "replace").strip()
    except OSError:
        return ""


def _same_file(fd, path):
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False


def lock_out(out, what="study", log=None):
    """Hold ``<out>/.mbej-cosim.lock`` for the rest of this process (``out`` is made if missing, and
    removed again at `release` if it is still empty: a command refused later leaves nothing); the
    lock path.  ScenarioError naming the holder's pid if another process holds it."""
    import fcntl

    from master.inputs.scenario import ScenarioError

    path = Path(out) / LOCK_NAME
    if str(path) in _HELD:
        return path
    made = not Path(out).exists()
    Path(out).mkdir(parents=True, exist_ok=True)
    for _ in range(20):
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(fd)
            os.close(fd)
            if made:
                _remove_if_empty(out)
            pid, _, command = holder.partition(" ")
            raise ScenarioError(f"--out {str(out)!r} is in use by another mbej-cosim {command or 'command'} "
                                f"(pid {pid or 'unknown'}, {path.name}): two on one folder would mix their "
                                f"stored lines; wait for it to end, or give another --out") from None
        except OSError:  # a file system without locks: go on unlocked rather than refuse every study
            os.close(fd)
            return None
        if not _same_file(fd, path):  # removed by its last holder between our open and our lock
            os.close(fd)
            continue
        before = _read(fd)
        if before and log is not None and before.split(" ")[0] != str(os.getpid()):
            log(f"taking over {path} from pid {before.split(' ')[0]}, which no longer runs")
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, f"{os.getpid()} {what}\n".encode())
        _HELD[str(path)] = (fd, made)
        atexit.register(release, path)
        return path
    raise ScenarioError(f"--out {str(out)!r}: could not take its lock {path.name} (it was removed and made "
                        f"again 20 times meanwhile)")


def release(path):
    """Remove the lock file and drop the lock (at exit; a no-op if this process does not hold it)."""
    fd, made = _HELD.pop(str(path), (None, False))
    if fd is None:
        return
    try:
        if _same_file(fd, path):
            os.unlink(path)
    except OSError as exc:
        print(f"mbej-cosim: warning: could not remove the lock {path}: {exc}", file=sys.stderr)
    finally:
        os.close(fd)
    if made:
        _remove_if_empty(Path(path).parent)


def _remove_if_empty(folder):
    try:
        os.rmdir(folder)
    except OSError:  # not empty (the command wrote its results), or gone
        pass


def release_all():
    """Release every lock this process holds (a command's end: `master.cli.main`)."""
    for path in list(_HELD):
        release(path)
