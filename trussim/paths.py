"""Files a command reads or writes, checked before any work starts.

Reading: a path must name a regular file (a FIFO would block forever, ``/dev/zero`` or
``/dev/urandom`` never end) no larger than a limit, and the limit is checked on the open file
before a byte is read. Writing: the folder that will receive an output is probed (a folder is
made in it and removed at once), so ``/proc/x``, a read-only folder or a name too long for the
file system is refused before a build of minutes, not after it.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path

from trussim.errors import ConfigError, TrussimError

#: Characters added to an output's name for its temporary siblings (".NAME.trussim-new-XXXXXXXX").
SIBLING_EXTRA = 32


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def read_regular_file(path: str | os.PathLike, max_bytes: int, what: str,
                      error: type[TrussimError] = ConfigError, hint: str = "") -> bytes:
    """The bytes of a regular file of at most `max_bytes`, or `error` naming `what`.

    stat() first, so that a FIFO or device is never opened (opening some devices acts);
    the opened file is checked again (fstat), so a file swapped in between is caught too.
    """
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise error(f"{what}: is {_kind(os.stat(path).st_mode)}, not a regular file")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(f"{what}: cannot read ({exc.strerror or exc})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{what}: is {_kind(info.st_mode)}, not a regular file")
        if info.st_size > max_bytes:
            raise error(f"{what}: {info.st_size} bytes, more than the limit of {max_bytes} "
                        f"bytes{hint}")
        chunks, total = [], 0
        while total <= max_bytes:  # the file may grow after fstat: read one byte past the limit
            chunk = os.read(fd, max_bytes + 1 - total)
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > max_bytes:
            raise error(f"{what}: more than the limit of {max_bytes} bytes{hint}")
        return b"".join(chunks)
    except OSError as exc:
        raise error(f"{what}: cannot read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def text_path(value: object, flag: str) -> str:
    """A path argument as text: a non-empty str or os.PathLike without NUL bytes."""
    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)):
        raise ConfigError(f"{flag} must be a path (str or os.PathLike), got "
                          f"{type(value).__name__} {value!r}")
    text = os.fspath(value)
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{flag} {text!r}: empty path; give a file or folder name")
    if "\x00" in text:
        raise ConfigError(f"{flag} {text!r}: a path cannot hold a NUL character")
    return text


def nearest_existing(path: Path) -> Path:
    """`path` or its nearest ancestor that exists (the folder a new output is made in)."""
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def check_names(flag: str, path: Path, folder: Path) -> None:
    """Every part of `path` short enough for the file system, with room for our siblings."""
    limit = _name_max(folder) - SIBLING_EXTRA
    shown = str(path) if len(str(path)) <= 60 else f"{str(path)[:57]}..."
    for part in path.parts:
        if len(os.fsencode(part)) > limit:
            raise ConfigError(f"{flag} {shown}: a name of {len(os.fsencode(part))} bytes; at "
                              f"most {limit} fit here (with room for trussim's temporary "
                              "names)")
    if len(os.fsencode(str(path))) > 4000:
        raise ConfigError(f"{flag} {shown}: path longer than 4000 bytes")


def probe_writable(flag: str, shown: object, folder: Path) -> None:
    """Make and remove a folder in `folder`: the only test that catches /proc, read-only
    mounts and ACLs alike (os.access trusts the mode bits, and root passes those)."""
    if not folder.is_dir():
        raise ConfigError(f"{flag} {shown}: {folder} is a file, not a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".trussim-probe-", dir=folder)
        os.rmdir(probe)
    except OSError as exc:
        why = exc.strerror or str(exc)
        if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            why = f"not writable ({why})"
        raise ConfigError(f"{flag} {shown}: cannot write in {folder} ({why})") from None


def check_output_file(flag: str, value: object, suffixes: tuple[str, ...] = ()) -> Path:
    """A file to be written: its folder exists and is writable; it is not a folder, FIFO or
    device (writing into a FIFO blocks, into /dev/full fails after the work)."""
    path = Path(os.path.abspath(text_path(value, flag)))
    if suffixes and path.suffix.lower() not in suffixes:
        raise ConfigError(f"{flag} {value}: expected a file ending in {' or '.join(suffixes)}")
    if os.path.lexists(path):
        mode = os.stat(path).st_mode if path.exists() else 0
        if stat.S_ISDIR(mode):
            raise ConfigError(f"{flag} {value}: is a folder; give a file name")
        if not stat.S_ISREG(mode):
            raise ConfigError(f"{flag} {value}: exists and is {_kind(mode)}; give a new file "
                              "name or a regular file to replace")
    if not path.parent.is_dir():
        raise ConfigError(f"{flag} {value}: folder {path.parent} does not exist")
    check_names(flag, Path(path.name), path.parent)
    probe_writable(flag, value, path.parent)
    return path


def check_output_folder(flag: str, value: object) -> Path:
    """A folder to be made (with its parents) or written into: absolute, lexically normal
    (``a/missing/../b`` is ``a/b``, as the OS would refuse to walk through ``missing``)."""
    path = Path(os.path.abspath(text_path(value, flag)))
    existing = nearest_existing(path)
    if existing == path and not path.is_dir():
        raise ConfigError(f"{flag} {value}: exists and is not a folder")
    check_names(flag, path.relative_to(existing) if existing != path else Path(path.name),
                existing if existing.is_dir() else existing.parent)
    probe_writable(flag, value, existing)
    return path
