"""Running the per-panorama task over many inputs: local processes or Dask.

Both engines stream the inputs (a bounded window of tasks in flight, never the
whole list), run :func:`popup_cli.batch.task.process_item` on each, and hand
every record to ``on_result`` as it arrives; :func:`run_batch` then writes
``OUT_DIR/summary.json``. The task and its outputs are the same whichever
engine runs it, so the outputs are too (byte for byte, at the same thread
count: ONNX Runtime's float sums may depend on it).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

from popup_cli.batch.inputs import IMAGE_SUFFIXES, iter_items
from popup_cli.batch.task import abort_cleanup, process_item, skipped_record
from popup_cli.errors import InputError, MissingDependencyError

__all__ = ["run_batch", "ENGINES", "SUMMARY_NAME"]

ENGINES = ("local", "dask")
SUMMARY_NAME = "summary.json"
WINDOW = 2  # tasks in flight per worker slot


def _unique_items(inputs, out_dir):
    """The items of ``inputs``, each file once (a folder and a file in it may both
    be named)."""
    seen = set()
    for item in iter_items(inputs, exclude=[out_dir]):
        real = os.path.realpath(item.path)
        if real not in seen:
            seen.add(real)
            yield item


def _tasks(inputs, out_dir, records, opts, started):
    """(index, path, folder) per unique input still to do; duplicates (recorded as
    failed) and finished outputs (skipped) come as (index, None, None), their
    record already in ``records``. ``started`` gets index: (path, folder) of each
    task handed out."""
    seen_rel = {}
    for item in _unique_items(inputs, out_dir):
        folder = str(Path(out_dir) / item.rel)
        index = len(records)
        records.append(None)
        if item.rel in seen_rel:
            records[index] = {"input": item.path, "output": folder, "status": "failed",
                              "error": f"output folder {item.rel}/ is already made from "
                                       f"{seen_rel[item.rel]}", "seconds": 0.0,
                              "n_planes": None, "photo_edges": None}
            yield index, None, None
            continue
        seen_rel[item.rel] = item.path
        done = None if opts.overwrite else skipped_record(item.path, folder)
        if done is not None:
            records[index] = done
            yield index, None, None
            continue
        started[index] = (item.path, folder)
        yield index, item.path, folder


def _finished_in_flight(records, started, since):
    """After an interruption: the tasks handed out whose folder a worker finished
    before its record came back are counted as done (their result.json says so, and
    was written by this run: after ``since``, a ``time.time()``; with ``--overwrite``
    an older finished folder is not this run's work), so that summary.json tells
    what is on disk."""
    from popup_cli.batch.task import RESULT_NAME, finished_numbers, is_done
    for index, (path, folder) in started.items():
        if records[index] is None:
            prev = is_done(path, folder)
            try:
                fresh = (Path(folder) / RESULT_NAME).stat().st_mtime >= since
            except OSError:
                fresh = False
            if prev is not None and fresh:
                records[index] = {"input": str(path), "output": str(folder),
                                  "status": "ok", "error": None, **finished_numbers(prev)}


def _worker_stop(signum, frame):
    """SIGTERM in a worker (from the parent, or its death): no half-made folder
    stays behind, and the worker exits at once (not after its queued tasks)."""
    abort_cleanup()
    os._exit(128 + signum)


def _init_worker(threads):
    """A local worker: its thread budget, quiet on Ctrl-C (the parent stops it),
    cleans up on SIGTERM, and dies with its parent (Linux)."""
    os.environ["POPUP_WORKER_THREADS"] = str(threads)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_stop)
    try:
        import cv2
        cv2.setNumThreads(threads)
    except ImportError:  # pragma: no cover - cv2 is a dependency
        pass
    if sys.platform.startswith("linux"):
        import ctypes
        try:
            ctypes.CDLL("libc.so.6").prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except OSError:  # pragma: no cover
            pass


def _run_serial(tasks, opts, records, on_result):
    for index, path, folder in tasks:
        rec = records[index] if path is None else process_item(path, folder, opts)
        records[index] = rec
        on_result(rec)


def _quiet_stop_sentinels(pool):
    """Keep a stopped pool's stop sentinels quiet. When the run is interrupted the
    workers are terminated, and the executor's manager thread may still feed its
    None sentinels into the call queue's closed pipe: CPython 3.11's feeder thread then
    prints a traceback (OSError: Bad file descriptor) after popup's last line
    (cpython gh-132969's family of shutdown(wait=False) races). Must run before the
    first submit: the feeder thread binds the hook when it starts."""
    queue = getattr(pool, "_call_queue", None)
    hook = getattr(queue, "_on_queue_feeder_error", None)
    if hook is None:  # pragma: no cover - another Python's executor
        return

    def on_error(e, obj):
        if obj is None and isinstance(e, OSError):
            return  # a sentinel for a worker that is already gone
        hook(e, obj)
    queue._on_queue_feeder_error = on_error


def _stop_workers(pool):
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + 10
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()


def _run_local(tasks, opts, records, on_result, jobs):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    threads = opts.threads or max(1, (os.cpu_count() or 1) // jobs)
    saved = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    for k in saved:  # read by numpy's BLAS when a worker imports it
        os.environ[k] = str(threads)
    pool = None  # started at the first panorama to do (a rerun may have none)
    pending = {}
    try:
        for index, path, folder in tasks:
            if path is None:
                on_result(records[index])
                continue
            if pool is None:
                pool = ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"),
                                           initializer=_init_worker, initargs=(threads,))
                _quiet_stop_sentinels(pool)
            pending[pool.submit(process_item, path, folder, opts)] = index
            while len(pending) >= WINDOW * jobs:
                _collect(pending, records, on_result)
        while pending:
            _collect(pending, records, on_result)
        if pool is not None:
            pool.shutdown()
    except BaseException:
        if pool is not None:
            _stop_workers(pool)
        raise
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _collect(pending, records, on_result):
    """Hand on the records of the local tasks that finish next."""
    from concurrent.futures import FIRST_COMPLETED, wait
    done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
    for fut in done:
        index = pending.pop(fut)
        records[index] = fut.result()
        on_result(records[index])


def _dask_client(scheduler):
    try:
        from distributed import Client
    except ImportError:
        raise MissingDependencyError("--engine dask needs Dask's distributed scheduler: "
                                     "pip install 'popup-cli[dask]'") from None
    if scheduler is None:
        raise InputError("--engine dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
    if isinstance(scheduler, str):
        try:
            return Client(scheduler, timeout="20s"), True
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: "
                             f"{str(exc).splitlines()[0]}") from None
    return scheduler, False  # a Client (or anything with its API) made by the caller


def _run_dask(tasks, opts, records, on_result, client):
    from distributed import as_completed

    slots = sum(client.nthreads().values()) or 1
    stream = as_completed()
    in_flight = 0
    futures, index_of = [], {}
    try:
        for index, path, folder in tasks:
            if path is None:
                on_result(records[index])
                continue
            fut = client.submit(process_item, path, folder, opts, pure=False,
                                key=f"popup-run-{index}-{os.getpid()}-{time.time_ns()}")
            index_of[fut.key] = index
            futures.append(fut)
            stream.add(fut)
            in_flight += 1
            while in_flight >= WINDOW * slots:
                in_flight -= _next_dask(stream, index_of, records, on_result)
        while in_flight:
            in_flight -= _next_dask(stream, index_of, records, on_result)
    except BaseException:
        client.cancel([f for f in futures if not f.done()])
        raise


def _next_dask(stream, index_of, records, on_result):
    fut = next(stream)
    index = index_of.pop(fut.key)
    records[index] = fut.result()
    on_result(records[index])
    fut.release()
    return 1


def _summary(records, out_dir, opts, engine, jobs, t0, interrupted):
    from dataclasses import asdict

    from popup_cli import __version__
    done = [r for r in records if r is not None]
    counts = {s: sum(r["status"] == s for r in done) for s in ("ok", "skipped", "failed")}
    return {"popup_version": __version__, "engine": engine, "jobs": jobs,
            "out_dir": str(out_dir), "seconds": round(time.perf_counter() - t0, 3),
            "interrupted": interrupted, "n_inputs": len(records), **counts,
            "options": asdict(opts), "items": done}


def run_batch(inputs, out_dir, opts, *, jobs=None, engine="local", scheduler=None,
              on_start=None, on_result=None):
    """Turn every panorama in ``inputs`` into its folder below ``out_dir``.

    inputs : paths, folders (recursive) or glob patterns.
    opts : :class:`~popup_cli.batch.task.RunOptions`.
    jobs : local worker processes (default: the cores); 1 runs in this process.
    engine : ``"local"`` or ``"dask"`` (then ``scheduler``: an address such as
        ``tcp://host:8786``, or a ``distributed.Client``).
    on_start(total) and on_result(record) : progress callbacks.

    Returns the summary (also written to ``out_dir/summary.json``, even after an
    interruption, which then re-raises).
    """
    if engine not in ENGINES:
        raise InputError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    jobs = jobs or os.cpu_count() or 1
    if jobs < 1:
        raise InputError(f"--jobs must be ≥ 1, got {jobs}")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output folder is a file: {out_dir}")
    total = sum(1 for _ in _unique_items(inputs, out_dir))
    if total == 0:
        raise InputError(f"no panoramas ({', '.join(IMAGE_SUFFIXES)}) in "
                         f"{', '.join(map(str, inputs))}")
    jobs = min(jobs, total)  # no idle workers for a short list
    client, own = _dask_client(scheduler) if engine == "dask" else (None, False)
    try:
        return _run(inputs, out_dir, opts, jobs, engine, client, total, on_start, on_result)
    finally:
        if own:
            client.close()


def _run(inputs, out_dir, opts, jobs, engine, client, total, on_start, on_result):
    from popup_cli.fileio import atomic_write

    out_dir.mkdir(parents=True, exist_ok=True)
    if on_start:
        on_start(total)
    on_result = on_result or (lambda rec: None)
    records, t0, interrupted, started = [], time.perf_counter(), False, {}
    wall0 = time.time() - 1.0  # (a margin for coarse file-system timestamps)
    tasks = _tasks(inputs, out_dir, records, opts, started)
    try:
        if engine == "dask":
            _run_dask(tasks, opts, records, on_result, client)
        elif jobs == 1:
            _run_serial(tasks, opts, records, on_result)
        else:
            _run_local(tasks, opts, records, on_result, jobs)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        if interrupted:
            _finished_in_flight(records, started, wall0)
        summary = _summary(records, out_dir, opts, engine, jobs, t0, interrupted)
        atomic_write(out_dir / SUMMARY_NAME, (json.dumps(summary, indent=1) + "\n").encode())
    return summary
