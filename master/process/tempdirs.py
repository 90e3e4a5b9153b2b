"""Temporary folders of a command, removed on every way out.

Every temporary folder the master makes (an FMU's unpacked copy, an SSP archive read, ...) is
made under one root per command, ``<tmp>/mbej-cosim-<pid>-XXXX`` (`mkdtemp`), which is removed at
exit (atexit, which also runs after Ctrl-C and after an error), by the second Ctrl-C's immediate
exit (`master.process.interrupt`), and, for a process that could not clean up (SIGKILL, a crash), by the
next command: `root` first removes the roots of processes that no longer exist.  Pool workers
inherit the root through ``$MBEJ_TMP_ROOT`` and make their folders under it, so a worker killed
with its study leaves nothing its parent does not remove.
"""
from __future__ import annotations

import atexit
import glob
import os
import shutil
import tempfile

ENV = "MBEJ_TMP_ROOT"
PREFIX = "mbej-cosim-"
_root = {"path": None, "owned": False}


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep():
    """Remove the roots left by processes that no longer exist (killed, crashed)."""
    for path in glob.glob(os.path.join(tempfile.gettempdir(), f"{PREFIX}*-*")):
        try:
            pid = int(os.path.basename(path)[len(PREFIX):].split("-")[0])
        except ValueError:
            continue
        if pid != os.getpid() and not _alive(pid):
            shutil.rmtree(path, ignore_errors=True)


def root():
    """This command's root (made on first use; a pool worker's is its parent's)."""
    if _root["path"] is None:
        inherited = os.environ.get(ENV)
        if inherited and os.path.isdir(inherited):
            _root["path"] = inherited
        else:
            sweep()
            _root["path"] = tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-")
            _root["owned"] = True
            os.environ[ENV] = _root["path"]  # workers started from now on make theirs inside
            atexit.register(cleanup)
    return _root["path"]


def mkdtemp(prefix):
    """A new temporary folder under this command's root."""
    return tempfile.mkdtemp(prefix=prefix, dir=root())


def cleanup():
    """Remove this command's root (if it made it: a worker leaves its parent's alone)."""
    if _root["owned"] and _root["path"]:
        shutil.rmtree(_root["path"], ignore_errors=True)
        if os.environ.get(ENV) == _root["path"]:
            del os.environ[ENV]
        _root["path"], _root["owned"] = None, False
