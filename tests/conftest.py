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


class ForkServer:
    """`popup` commands run by tests/tools/popup_forkserver.py: popup imported once,
    one forked child per command (its own argv, environment, folder, stdin, stdout,
    stderr, limits), so that a command costs milliseconds instead of an interpreter
    start and a second of imports. One command at a time (a lock)."""

    def __init__(self):
        import tempfile
        import threading
        self.lock = threading.Lock()
        self.tmp = Path(tempfile.mkdtemp(prefix="popup-forkserver-"))
        self.proc = None
        self.count = 0

    def _start(self):
        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        self.proc = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / "tools" / "popup_forkserver.py"),
             str(req_r), str(rep_w)], pass_fds=(req_r, rep_w), cwd=ROOT,
            stdin=subprocess.DEVNULL)
        os.close(req_r)
        os.close(rep_w)
        self.requests = os.fdopen(req_w, "w")
        self.replies = os.fdopen(rep_r, "r")
        assert json.loads(self.replies.readline()) == {"ready": True}

    def run(self, argv, *, input=None, env=None, cwd=ROOT, rlimit_as=None, timeout=120):
        with self.lock:
            if self.proc is None or self.proc.poll() is not None:
                self._start()
            self.count += 1
            base = self.tmp / f"c{self.count}"
            stdin = None
            if input is not None:
                stdin = str(base) + ".in"
                Path(stdin).write_bytes(input)
            out, err = str(base) + ".out", str(base) + ".err"
            self.requests.write(json.dumps({
                "argv": [str(a) for a in argv], "env": dict(env if env is not None else
                                                            os.environ),
                "cwd": str(cwd), "stdin": stdin, "out": out, "err": err,
                "rlimit_as": rlimit_as, "timeout": timeout}) + "\n")
            self.requests.flush()
            rc = json.loads(self.replies.readline())["rc"]
            stdout, stderr = Path(out).read_bytes(), Path(err).read_bytes()
            for p in (stdin, out, err):
                if p:
                    os.unlink(p)
            return subprocess.CompletedProcess(["popup", *map(str, argv)], rc, stdout, stderr)

    def close(self):
        import shutil
        try:
            if self.proc is not None:
                self.requests.close()  # the server's loop ends at EOF
                self.replies.close()
                if self.proc.poll() is None:
                    try:
                        self.proc.wait(30)
                    except subprocess.TimeoutExpired:
                        self.proc.kill()
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)


_SERVER = None


def fork_server():
    global _SERVER
    if _SERVER is None:
        _SERVER = ForkServer()
    return _SERVER


def pytest_sessionfinish(session, exitstatus):
    if _SERVER is not None:
        _SERVER.close()


def run_popup(*args, input=None, check=None, env=None, real=False):
    """Run the real `popup` command line (``popup_cli.cli.main``, the console script's
    entry point) in a process of its own: a child forked from a server that has
    popup imported (fast), or with ``real=True`` (or ``$POPUP_TEST_REAL_PROCESSES=1``
    for the whole suite) a fresh ``python -m popup_cli``.

    Returns CompletedProcess with bytes stdout and text stderr.
    """
    full_env = {**os.environ, **(env or {})}
    if real or os.environ.get("POPUP_TEST_REAL_PROCESSES") == "1":
        proc = subprocess.run([sys.executable, "-m", "popup_cli", *map(str, args)],
                              input=input, capture_output=True, env=full_env, cwd=ROOT)
    else:
        proc = fork_server().run(args, input=input, env=full_env)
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
