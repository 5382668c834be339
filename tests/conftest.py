"""Shared fixtures: analytic scenes (exact answers) and a CLI runner."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from popup_cli.analytic import add_noise, analytic_room
from popup_cli.bundle import bundle_to_bytes

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def room():
    """An analytic room at 256x512 with exact depth, normals, labels, planes."""
    return analytic_room(256, seed=3)


@pytest.fixture(scope="session")
def room_bytes(room):
    """The room as a bundle without labels/planes: what `popup segment` reads."""
    from popup_cli.bundle import Bundle
    arrays = {k: v for k, v in room.arrays.items() if k not in ("labels", "planes")}
    return bundle_to_bytes(Bundle(arrays, dict(room.meta)))


def run_popup(*args, input=None, check=None, env=None):
    """Run the real `popup` command (python -m popup_cli) in a subprocess.

    Returns CompletedProcess with bytes stdout and text stderr.
    """
    proc = subprocess.run([sys.executable, "-m", "popup_cli", *map(str, args)], input=input,
                          capture_output=True, env={**os.environ, **(env or {})}, cwd=ROOT)
    proc.stderr = proc.stderr.decode("utf-8", "replace")
    if check is not None:
        assert proc.returncode == check, proc.stderr
    return proc


def npz_bytes(**arrays):
    """Raw .npz bytes of arbitrary arrays (to build malformed bundles)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def meta_array(**extra):
    from popup_cli.bundle import new_meta
    return np.array(json.dumps({**new_meta("test"), **extra}))


@pytest.fixture(scope="session")
def noisy_room(room):
    return add_noise(room, seed=11)
