"""Every file the user names, checked once before it is read, and every archive member before any
unpacker sees it (issue 29).

`check_input_file` is the one check of a path that is read: it must exist and be a regular file
(a FIFO would block the reader for ever, /dev/zero or /dev/urandom never end, a folder is no
file) of at most a size bound; it only calls ``stat``, so a FIFO never blocks it.
`read_input_file` reads such a file (opened with O_NONBLOCK besides: a file swapped for a FIFO
between the stat and the open still cannot block).  Both raise `InputFileError` (exit 2) naming
the option or file.

`check_members` refuses an archive (an FMU, an SSP) with a member an unpacker could write outside
its folder or onto a device with: an absolute path, a drive letter, a ``..`` component (also
where a backslash makes one on Windows: ``..\\x``), a colon (a drive or an NTFS stream), a
symbolic link or another special file (the Unix mode in the zip's external attributes), a Windows
device name (CON, PRN, AUX, NUL, COM1..9, LPT1..9, with any extension), or an unpacked size
beyond a bound (a zip bomb).  The FMU reader (`master.coupling.simulator.read_archive`) and the SSP reader
(`master.ssp.read.read_ssp`, which every runner and ``check-ssp`` call first, for the archive and
every FMU inside it) use it.
"""
from __future__ import annotations

import os
import re
import stat
import zipfile

from master.inputs.checks import ScenarioError

MAX_INPUT_BYTES = 1 << 20      # a scenario or targets file (TOML) [bytes]: ours are < 2 kB
MAX_ARCHIVE_BYTES = 1 << 30    # an FMU or SSP file [bytes]: ours are 0.3-12 MB (every platform's binaries)
MAX_UNPACKED_BYTES = 4 << 30   # the members of one archive, unpacked [bytes]
MAX_STORE_BYTES = 1 << 30      # a study's or fit's store (runs.jsonl) [bytes]: 2000 points take ~10 MB

# Windows opens these names as devices whatever their extension ("nul.txt" is NUL); ¹²³ count too
_DEVICES = {"CON", "PRN", "AUX", "NUL", "CONIN$", "CONOUT$",
            *(f"{p}{d}" for p in ("COM", "LPT") for d in "123456789\u00b9\u00b2\u00b3")}
_SPECIAL = {stat.S_IFLNK: "a symbolic link", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
            stat.S_IFIFO: "a FIFO", stat.S_IFSOCK: "a socket"}


class InputFileError(ScenarioError):
    """A file the user named cannot be read as what it is meant to be (exit 2, the message names it)."""


def _kind(mode):
    if stat.S_ISDIR(mode):
        return "a directory"
    return _SPECIAL.get(stat.S_IFMT(mode), "not a regular file")


def check_input_file(path, label, limit, what="file"):
    """The ``os.stat_result`` of an input file: an existing regular file of at most ``limit`` bytes;
    `InputFileError` naming ``label`` (an option, "scenario file", ...) and the path otherwise.
    ``what`` names what the file should be ("an FMU file") in the message."""
    text = os.fspath(path) if path is not None else ""
    if not str(text):
        raise InputFileError(f"{label}: an empty path was given (name {what})")
    try:
        st = os.stat(text)
    except FileNotFoundError:
        dangling = os.path.islink(text)
        raise InputFileError(f"{label} {str(text)!r} "
                             f"{'is a dangling symbolic link' if dangling else 'does not exist'}") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL character in the path
        raise InputFileError(f"{label} {str(text)!r} cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = _kind(st.st_mode)
        raise InputFileError(f"{label} {str(text)!r} is {kind}, not a regular file: give {what}")
    if st.st_size > limit:
        raise InputFileError(f"{label} {str(text)!r} is {st.st_size:,} bytes, more than the {limit:,} {what} "
                             f"may have")
    return st


def read_input_file(path, label, limit=MAX_INPUT_BYTES, what="a TOML file"):
    """The bytes of an input file (`check_input_file`), read without blocking and at most ``limit``
    bytes (a file that grew since the check is refused, not read on)."""
    check_input_file(path, label, limit, what)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):  # swapped since the check
                raise InputFileError(f"{label} {str(path)!r} is not a regular file: give {what}")
            data = fh.read(limit + 1)
    except OSError as exc:
        raise InputFileError(f"{label} {str(path)!r} cannot be read: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise InputFileError(f"{label} {str(path)!r} is larger than the {limit:,} bytes {what} may have")
    return data


def member_problem(info: zipfile.ZipInfo):
    """Why an unpacker must not write archive member ``info``, or None if it is safe."""
    name = info.filename
    if "\x00" in name:
        return "a name with a NUL character"
    path = name.replace("\\", "/")  # Windows unpackers split at backslashes too
    if path.startswith("/"):
        return "an absolute path"
    if re.match(r"[A-Za-z]:", path):
        return "a path with a drive letter"
    for part in path.split("/"):
        if part == "..":
            return "a path with a parent-folder component '..'"
        if ":" in part:
            return "a name with a colon (a drive or an NTFS stream on Windows)"
        if part.split(".")[0].rstrip(" ").upper() in _DEVICES:
            return f"a Windows device name ({part!r})"
    mode = info.external_attr >> 16
    if stat.S_IFMT(mode) in _SPECIAL:
        return _SPECIAL[stat.S_IFMT(mode)]
    return None


def check_members(zf: zipfile.ZipFile, what, limit=MAX_UNPACKED_BYTES):
    """`InputFileError` naming ``what`` (the archive) and the first unsafe member (`member_problem`),
    or the unpacked size if it exceeds ``limit``; the member names otherwise."""
    infos = zf.infolist()
    for info in infos:
        problem = member_problem(info)
        if problem is not None:
            raise InputFileError(f"{what}: archive member {info.filename!r} is {problem}: refused (an unpacker "
                                 f"could write outside its folder or onto a device)")
    total = sum(i.file_size for i in infos)
    if total > limit:
        raise InputFileError(f"{what}: its members unpack to {total:,} bytes, more than the {limit:,} allowed")
    return [i.filename for i in infos]
