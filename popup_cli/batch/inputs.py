"""Finding panoramas: files, folders (recursive) and globs, streamed.

Each panorama becomes an :class:`Item`: its path and the output folder it gets,
relative to OUT_DIR — ``<relative path>/<stem>`` for a file found in a folder
(relative to that folder), ``<stem>`` for a file named on the command line.
Folders are walked in sorted order, one directory listing in memory at a time,
so the order (and every output name) is the same on every run. Two images with
the same stem in one folder (``a.jpg``, ``a.png``) get their full names as
folders (``a.jpg/``, ``a.png/``).
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path

from popup_cli.errors import InputError

__all__ = ["Item", "iter_items", "count_items", "IMAGE_SUFFIXES"]

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


@dataclass(frozen=True)
class Item:
    """One panorama: ``path`` (as found) and ``rel``, its output folder below OUT_DIR
    (POSIX separators)."""

    path: str
    rel: str


def _is_image(name):
    return name.lower().endswith(IMAGE_SUFFIXES) and not name.startswith(".")


def _dir_items(files, rel_dir):
    """Items of the image files of one directory (sorted names, stems disambiguated)."""
    names = sorted(f for f in files if _is_image(f))
    stems = [os.path.splitext(n)[0] for n in names]
    for name, stem in zip(names, stems):
        leaf = name if stems.count(stem) > 1 else stem
        yield name, f"{rel_dir}/{leaf}" if rel_dir else leaf


def _walk(top, exclude):
    for root, dirs, files in os.walk(top, onerror=None, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and os.path.realpath(os.path.join(root, d)) not in exclude)
        rel_dir = os.path.relpath(root, top)
        rel_dir = "" if rel_dir == "." else Path(rel_dir).as_posix()
        for name, rel in _dir_items(files, rel_dir):
            yield Item(os.path.join(root, name), rel)


def _glob_base(pattern):
    """The folder part of a glob before its first wildcard (outputs are relative to it)."""
    parts = Path(pattern).parts
    base = []
    for p in parts:
        if glob.has_magic(p):
            break
        base.append(p)
    return str(Path(*base)) if base else "."


def iter_items(inputs, *, exclude=()):
    """Yield an :class:`Item` per panorama in ``inputs`` (paths, folders, globs).

    exclude : folders never descended into (OUT_DIR, when it lies inside an input).
    Raises :class:`~popup_cli.errors.InputError` for a path that does not exist.
    """
    exclude = {os.path.realpath(e) for e in exclude}
    for raw in inputs:
        raw = str(raw)
        if os.path.isdir(raw):
            yield from _walk(raw, exclude)
        elif os.path.exists(raw):
            yield Item(raw, Path(raw).stem)
        elif glob.has_magic(raw):
            base = _glob_base(raw)
            for path in sorted(glob.iglob(raw, recursive=True)):
                if os.path.isdir(path):
                    yield from _walk(path, exclude)
                elif _is_image(os.path.basename(path)):
                    rel = Path(os.path.relpath(path, base)).with_suffix("").as_posix()
                    yield Item(path, rel)
        else:
            raise InputError(f"no such file or folder: {raw}")


def count_items(inputs, *, exclude=()):
    """How many items :func:`iter_items` yields (a pass over names only)."""
    return sum(1 for _ in iter_items(inputs, exclude=exclude))
