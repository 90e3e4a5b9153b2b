"""FMU files unpacked once per process, not once per instance.

An instance needs its FMU unpacked (fmpy loads the binary from the folder, the FMU reads its
resources there): 35-40 ms of inflating and writing for the native pair at every crossing, about as
long as the FMI calls of its start-up, and a study or a fit instantiates the same files at every
point.  `acquire` returns the folder of a file, unpacking it the first time; `release` gives it back.
A folder is shared by the live instances of one file and kept while any is alive; of the folders no
instance uses, the `KEEP` most recently released stay for the next instance, the others are removed
(a fit meets hundreds of joint designs, an FMU each).  A file is known by its real path, size and
modification time: a file rebuilt in place is unpacked again.  The folders live under the command's
temporary root (`master.process.tempdirs`), removed at exit whatever happens.
"""
from __future__ import annotations

import os
import shutil
import threading
from collections import OrderedDict

from fmpy import extract

from master.process import tempdirs

KEEP = 4   # unpacked files kept with no instance alive [-]

_lock = threading.Lock()
_folders = {}          # key -> folder
_users = {}            # folder -> live instances
_idle = OrderedDict()  # folder -> key, the unused ones, least recently released first


def _key(path):
    st = os.stat(path)
    return os.path.realpath(path), st.st_size, st.st_mtime_ns


def acquire(path, prefix="mbej-fmu-"):
    """The folder FMU ``path`` is unpacked into (unpacked now if no folder of this file version is
    kept); every call must be matched by one `release`.  Raises what `fmpy.extract` raises."""
    key = _key(path)
    with _lock:
        folder = _folders.get(key)
        if folder is not None and os.path.isdir(folder):
            _idle.pop(folder, None)
            _users[folder] = _users.get(folder, 0) + 1
            return folder
    folder = tempdirs.mkdtemp(prefix=prefix)
    try:
        extract(str(path), unzipdir=folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    with _lock:
        old = _folders.get(key)
        if old is not None and old != folder and not _users.get(old):  # (a kept folder that was removed)
            _idle.pop(old, None)
        _folders[key] = folder
        _users[folder] = 1
    return folder


def release(folder):
    """An instance no longer uses ``folder``; unused folders beyond `KEEP` are removed."""
    drop = []
    with _lock:
        n = _users.get(folder, 0) - 1
        if n > 0:
            _users[folder] = n
            return
        _users.pop(folder, None)
        key = next((k for k, f in _folders.items() if f == folder), None)
        if key is None:
            drop.append(folder)
        else:
            _idle[folder] = key
            while len(_idle) > KEEP:
                old, old_key = _idle.popitem(last=False)
                _folders.pop(old_key, None)
                drop.append(old)
    for f in drop:
        shutil.rmtree(f, ignore_errors=True)
