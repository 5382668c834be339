"""Run many `popup` commands fast for the test suite: import popup and its heavy
libraries once, then fork one child per command.

Each child is a fresh process as far as the command can tell: its own argv,
environment, working folder, stdin, stdout and stderr (files, not the server's),
address-space limit and timeout; it runs the console script's own
``popup_cli.cli.main()`` and exits with its code. Only the interpreter start and
the imports (about a second per command on a busy 2-core machine) are shared.
Tests that need a real process tree (pipes between commands, signals, the
installed console script, import-time behaviour) use real subprocesses instead.

Usage: popup_forkserver.py IN_FD OUT_FD (inherited pipe ends); one JSON object per line
each way.
Request: {"argv": [...], "env": {...}, "cwd": "...", "stdin": "<path or null>",
"out": "<path>", "err": "<path>", "rlimit_as": bytes or null (address space the command
may add to what the server's imports hold), "timeout": seconds}.
Reply: {"rc": int} (-9 for a child killed at its timeout).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import sys
import time


def _preload():
    """The modules the subcommands import lazily (everything but the GPU-free torch
    training code when torch is missing)."""
    import importlib

    for name in ("popup_cli.maps", "numpy", "scipy.ndimage", "cv2", "onnxruntime", "open3d",
                 "trimesh", "skimage", "popup_cli.cli", "popup_cli.bundle",
                 "popup_cli.fileio", "popup_cli.exchange", "popup_cli.segment",
                 "popup_cli.fit", "popup_cli.layout", "popup_cli.mesh", "popup_cli.predict",
                 "popup_cli.align", "popup_cli.derive", "popup_cli.preview",
                 "popup_cli.evaluate", "popup_cli.metrics", "popup_cli.synth",
                 "popup_cli.batch", "popup_cli.render", "typer"):
        importlib.import_module(name)
    try:
        import torch  # noqa: F401
        importlib.import_module("popup_cli.train.loop")
        importlib.import_module("popup_cli.train.export")
    except ImportError:
        pass


def _child(req, fds):
    """In the forked child: become the command, run it, exit with its code."""
    os.setsid()  # its own process group: the timeout kills what it started too
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    from popup_cli.maps import opencv_environment
    opencv_environment()  # what importing popup_cli.maps does in a fresh process
    if req.get("rlimit_as"):  # bytes of address space beyond what the imports took
        with open("/proc/self/statm") as fh:
            have = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        lim = have + int(req["rlimit_as"])
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    stdin = os.open(req["stdin"] or os.devnull, os.O_RDONLY)
    out = os.open(req["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    err = os.open(req["err"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    for fd, target in ((stdin, 0), (out, 1), (err, 2)):
        os.dup2(fd, target)
        os.close(fd)
    for fd in fds:
        os.close(fd)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.argv = ["popup", *req["argv"]]
    code = 0
    try:
        from popup_cli.cli import main
        main()
    except SystemExit as exc:  # as the interpreter does: a message is printed, exit 1
        if exc.code is None or isinstance(exc.code, int):
            code = exc.code or 0
        else:
            print(exc.code, file=sys.stderr)
            code = 1
    except BaseException:  # as the interpreter would: the traceback on stderr, exit 1
        import traceback
        traceback.print_exc()
        code = 1
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(code)


def _wait(pid, timeout):
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > deadline:
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(pid, 0)
            return -9
        time.sleep(0.002)


def main():
    fds = int(sys.argv[1]), int(sys.argv[2])
    _preload()
    requests = os.fdopen(fds[0], "r")
    replies = os.fdopen(fds[1], "w")
    replies.write(json.dumps({"ready": True}) + "\n")
    replies.flush()
    for line in requests:
        req = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            try:
                _child(req, fds)
            finally:
                os._exit(111)
        rc = _wait(pid, float(req.get("timeout") or 120))
        replies.write(json.dumps({"rc": rc}) + "\n")
        replies.flush()


if __name__ == "__main__":
    main()
