"""Atomic file writes and the stdin/stdout stream rules shared by every stage."""

from __future__ import annotations

import os
import stat
import sys
import tempfile
from pathlib import Path

from popup_cli.errors import InputError, ProcessingError

__all__ = ["make_temp_folder", "atomic_write", "is_stream", "check_binary_target",
           "check_output_path", "write_output", "read_input"]


def is_stream(target):
    """True when ``target`` names a standard stream (``None`` or ``"-"``)."""
    return target is None or str(target) == "-"


# Names that mean this process's standard output whatever it is connected to.
_STDOUT_NAMES = {"/dev/stdout", "/dev/fd/1", "/proc/self/fd/1"}


def _resolve_target(path):
    """What writing to ``path`` means (DESIGN.md §5): ``("stdout", None)``,
    ``("direct", path)`` for a character device, FIFO or socket (no rename), or
    ``("atomic", real_path)`` with symlinks followed so the link itself survives."""
    if str(path) in _STDOUT_NAMES:
        return "stdout", None
    try:
        st = os.stat(path)  # follows symlinks
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"output is a folder, not a file: {path}")
        if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode) or stat.S_ISSOCK(st.st_mode):
            return "direct", path
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"output is not a regular file: {path}")
    if os.path.islink(path):  # a link (possibly dangling): replace its target, keep the link
        return "atomic", Path(os.path.realpath(path))
    return "atomic", path


def _write_direct(path, data):
    try:
        with open(path, "wb", buffering=0) as fh:
            view = memoryview(data)
            while view:
                n = fh.write(view)
                view = view[n:]
    except OSError as exc:
        raise ProcessingError(f"writing {path} failed: {exc.strerror or exc}") from None


def atomic_write(path, data):
    """Write ``data`` (bytes) to ``path`` through a temporary file beside it and
    a rename, so that the target is either absent, the old file or complete.

    A character device or FIFO (``/dev/null``, a named pipe) is written directly,
    ``/dev/stdout`` goes to standard output, a symlink's target is replaced in the
    target's own folder (the link is kept) and a folder is refused."""
    path = Path(path)
    how, resolved = _resolve_target(path)
    if how == "stdout":
        if sys.stdout.isatty():
            raise InputError(f"refusing to write binary data to a terminal ({path})")
        try:
            sys.stdout.buffer.write(data)
            sys.stdout.buffer.flush()
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise ProcessingError(f"writing to standard output failed: {exc.strerror}") from None
        return
    if how == "direct":
        _write_direct(resolved, data)
        return
    path = resolved
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"output folder does not exist: {parent}")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise InputError(f"cannot write in {parent}: {exc.strerror}") from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; honour the umask instead
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise ProcessingError(f"writing {path} failed: {exc.strerror or exc}") from None
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def make_temp_folder(parent, prefix, suffix=""):
    """A hidden temporary folder in ``parent`` (to be renamed into place when
    complete) with the permissions of a folder made normally (mkdtemp's 0700
    would otherwise become the finished folder's)."""
    path = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=parent))
    os.chmod(path, 0o777 & ~_umask())
    return path


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_binary_target(target, what="bundle"):
    """Refuse to write binary data to a terminal (DESIGN.md §5), and refuse an
    output that cannot be written (a folder, a missing folder) before any work."""
    if is_stream(target):
        if sys.stdout.isatty():
            raise InputError(f"refusing to write a binary {what} to a terminal: "
                             f"use -o FILE or pipe the output into the next stage")
        return
    check_output_path(target)


def check_output_path(target):
    """Raise InputError now if writing ``target`` later would fail for a reason
    the user can see in advance (a folder, a missing parent folder)."""
    how, resolved = _resolve_target(Path(target))
    if how == "atomic":
        parent = resolved.parent if str(resolved.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"output folder does not exist: {parent}")


def write_output(data, target, what="bundle"):
    """Write bytes to a file atomically, or to stdout when ``target`` is a stream."""
    if is_stream(target):
        check_binary_target(target, what)
        out = sys.stdout.buffer
        out.write(data)
        out.flush()
    else:
        atomic_write(target, data)


def read_input(source, what="bundle"):
    """Read all bytes from a file, or from stdin when ``source`` is a stream."""
    if is_stream(source):
        if sys.stdin is None or sys.stdin.isatty():
            raise InputError(f"no input: give a {what} file or pipe one in")
        data = sys.stdin.buffer.read()
        if not data:
            raise InputError(f"empty input on stdin: expected a {what}")
        return data
    path = Path(source)
    if not path.exists():
        raise InputError(f"no such file: {path}")
    if path.is_dir():
        raise InputError(f"expected a {what} file, got a folder: {path}")
    data = path.read_bytes()
    if not data:
        raise InputError(f"empty file: {path}")
    return data
