"""Atomic file writes and the stdin/stdout stream rules shared by every stage."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from popup_cli.errors import InputError

__all__ = ["atomic_write", "is_stream", "check_binary_target", "write_output", "read_input"]


def is_stream(target):
    """True when ``target`` names a standard stream (``None`` or ``"-"``)."""
    return target is None or str(target) == "-"


def atomic_write(path, data):
    """Write ``data`` (bytes) to ``path`` through a temporary file beside it and
    a rename, so that the target is either absent, the old file or complete."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"output folder does not exist: {parent}")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; honour the umask instead
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_binary_target(target, what="bundle"):
    """Refuse to write binary data to a terminal (DESIGN.md §5)."""
    if is_stream(target) and sys.stdout.isatty():
        raise InputError(f"refusing to write a binary {what} to a terminal: "
                         f"use -o FILE or pipe the output into the next stage")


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
