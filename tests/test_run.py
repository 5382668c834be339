"""popup run: folders of panoramas, failure isolation, resume, interruption, Dask."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from popup_cli.batch import RunOptions, iter_items, run_batch
from popup_cli.bundle import read_bundle

from conftest import ROOT, run_popup

OUTPUTS = ("bundle.npz", "room.glb", "planes.json", "preview.png", "result.json")


@pytest.fixture(scope="session")
def panos(tmp_path_factory):
    """12 inputs: 10 synthetic panoramas (4 in a subfolder), a corrupt JPEG, a 4:3 PNG."""
    from popup_cli.synth import synth_scene
    top = tmp_path_factory.mktemp("panos")
    (top / "floor2").mkdir()
    for i in range(10):
        rgb = synth_scene(11, i, size=(64, 128))["rgb"]
        folder = top / "floor2" if i >= 6 else top
        cv2.imwrite(str(folder / f"room_{i:02d}.png"), rgb[..., ::-1])
    ok, jpg = cv2.imencode(".jpg", np.full((64, 128, 3), 120, np.uint8))
    (top / "corrupt.jpg").write_bytes(jpg.tobytes()[:300])
    cv2.imwrite(str(top / "floor2" / "four_three.png"), np.zeros((96, 128, 3), np.uint8))
    return top


GOOD = [f"room_{i:02d}" for i in range(6)] + [f"floor2/room_{i:02d}" for i in range(6, 10)]


def _files(out):
    """relative path → bytes of every output file but the run's own records."""
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name not in ("result.json", "summary.json")}


def _hidden(out):
    return [p for p in out.rglob(".*")]


@pytest.fixture(scope="session")
def first_run(panos, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    proc = run_popup("run", panos, "-o", out, "--jobs", "2", "--threads", "1")
    return out, proc


def test_run_makes_ten_folders_and_reports_two_failures(first_run, panos):
    out, proc = first_run
    assert proc.returncode == 1, proc.stderr
    for rel in GOOD:
        folder = out / rel
        res = json.loads((folder / "result.json").read_text())
        shell = ("layout.json", "plan.svg", "shell.glb") if res["layout_error"] is None else ()
        assert sorted(p.name for p in folder.iterdir()) == sorted(OUTPUTS + shell), rel
        planes = json.loads((folder / "planes.json").read_text())["planes"]
        b = read_bundle(folder / "bundle.npz")
        assert res["status"] == "ok" and res["n_planes"] == len(planes) == len(b["planes"])
        assert {"rgb", "depth", "normals", "boundary", "labels", "planes",
                "plane_depth"} <= set(b.arrays)
        assert [s["name"] for s in b.meta["stages"]] == \
            ["predict", "segment", "fit"] + (["layout"] if shell else []) + ["mesh"]
        if shell:
            lay = json.loads((folder / "layout.json").read_text())
            assert lay == b.meta["layout"] and len(lay["polygon"]) >= 3
            assert res["photo_edges"] == lay["photo_edges"] and 0 <= res["photo_edges"] <= 1
            assert (folder / "plan.svg").read_text().startswith("<svg")
            assert (folder / "shell.glb").read_bytes()[:4] == b"glTF"
        assert (folder / "room.glb").read_bytes()[:4] == b"glTF"
        img = cv2.imread(str(folder / "preview.png"))
        assert img is not None and img.shape[1] == 3 * 512
    assert not (out / "corrupt").exists() and not (out / "floor2" / "four_three").exists()
    assert _hidden(out) == []
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["n_inputs"], summary["ok"], summary["skipped"], summary["failed"]) == \
        (12, 10, 0, 2)
    failed = {Path(r["input"]).name: r["error"] for r in summary["items"]
              if r["status"] == "failed"}
    assert failed["corrupt.jpg"] == "not a readable image (corrupt or truncated?)"
    assert "W = 2H, got 96x128" in failed["four_three.png"]
    for r in summary["items"]:
        assert set(r) >= {"input", "output", "status", "error", "seconds", "n_planes",
                          "photo_edges"}
        res = (Path(r["output"]) / "result.json")
        assert r["photo_edges"] == (json.loads(res.read_text())["photo_edges"]
                                    if r["status"] == "ok" else None)
    assert f"failed: {panos / 'corrupt.jpg'}: not a readable image" in proc.stderr
    low = sorted((r["photo_edges"], str(Path(r["output"]) / "plan.svg"))
                 for r in summary["items"]
                 if r["photo_edges"] is not None and r["photo_edges"] < 0.5)
    check = "check these plans first, the photo's edges confirm least of their walls: "
    assert (check in proc.stderr) == bool(low)
    if low:
        assert f"{check}{low[0][1]} ({low[0][0]:.0%})" in proc.stderr
    assert "10 done, 0 skipped (done before), 2 failed" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_rerun_skips_finished_and_retries_failures(first_run, panos):
    out, _ = first_run
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()
              and p.name != "summary.json"}
    proc = run_popup("run", panos, "-o", out, "--jobs", "2", "--threads", "1")
    assert proc.returncode == 1
    assert "0 done, 10 skipped (done before), 2 failed" in proc.stderr
    assert {p: p.stat().st_mtime_ns for p in before} == before
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(r["status"] for r in summary["items"]) == ["failed"] * 2 + ["skipped"] * 10
    assert all(r["n_planes"] is not None for r in summary["items"] if r["status"] == "skipped")
    assert any(isinstance(r["photo_edges"], float) for r in summary["items"]
               if r["status"] == "skipped")


def test_changed_input_and_overwrite_are_redone(panos, tmp_path):
    one = tmp_path / "one.png"
    one.write_bytes((panos / "room_00.png").read_bytes())
    out = tmp_path / "out"
    run_popup("run", one, "-o", out, "--jobs", "1", check=0)
    stamp = (out / "one" / "result.json").stat().st_mtime_ns
    run_popup("run", one, "-o", out, "--jobs", "1", check=0)
    assert (out / "one" / "result.json").stat().st_mtime_ns == stamp
    run_popup("run", one, "-o", out, "--jobs", "1", "--overwrite", "--ply", check=0)
    assert (out / "one" / "room.ply").exists()
    os.utime(one, ns=(time.time_ns(), time.time_ns() + 10**9))
    proc = run_popup("run", one, "-o", out, "--jobs", "1", "--no-preview", check=0)
    assert "1 done, 0 skipped" in proc.stderr
    assert not (out / "one" / "preview.png").exists()  # the folder was remade, not patched


def _wait_for(cond, timeout=60):
    t = time.monotonic() + timeout
    while time.monotonic() < t:
        try:
            if cond():
                return True
        except FileNotFoundError:  # a folder the run renamed while rglob walked it
            pass
        time.sleep(0.05)
    return False


def _start_run(panos, out, stderr=subprocess.DEVNULL):
    """`popup run` on the panoramas in the background (2 jobs, 1 thread each)."""
    cmd = [sys.executable, "-m", "popup_cli", "run", str(panos), "-o", str(out),
           "--jobs", "2", "--threads", "1"]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=stderr)


def test_killed_run_resumes_to_the_same_outputs(first_run, panos, tmp_path):
    ref, _ = first_run
    out = tmp_path / "out"
    proc = _start_run(panos, out)
    assert _wait_for(lambda: len(list(out.rglob("result.json"))) >= 3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    time.sleep(1.0)  # the workers die with their parent (SIGTERM on its death)
    # every visible folder is complete
    done = [p.parent for p in out.rglob("result.json")]
    assert 3 <= len(done) < 10
    for folder in done:
        assert set(OUTPUTS) <= {p.name for p in folder.iterdir()} <= \
            set(OUTPUTS) | {"layout.json", "plan.svg", "shell.glb"}
    visible = [p for p in out.rglob("*") if p.is_dir() and not p.name.startswith(".")
               and p.name != "floor2" and not any(q.name.startswith(".") for q in p.parents)]
    assert sorted(visible) == sorted(done)
    again = run_popup("run", panos, "-o", out, "--jobs", "2", "--threads", "1")
    assert again.returncode == 1
    assert f"{10 - len(done)} done, {len(done)} skipped" in again.stderr
    assert _files(out) == _files(ref)
    assert _hidden(out) == []


def test_sigterm_stops_cleanly(panos, tmp_path):
    out = tmp_path / "out"
    proc = _start_run(panos, out, stderr=subprocess.PIPE)
    assert _wait_for(lambda: len(list(out.rglob("result.json"))) >= 1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.decode().strip().endswith("popup run: interrupted")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["ok"] >= 1
    assert _hidden(out) == []


def test_interrupted_summary_counts_folders_finished_in_flight(first_run, panos):
    """A worker can finish a folder just before the run is stopped, its record not yet
    back: the summary still counts it (it tells what is on disk)."""
    from popup_cli.batch.engines import _finished_in_flight
    out, _ = first_run
    started = {0: (str(panos / "room_00.png"), str(out / "room_00")),
               1: (str(panos / "room_01.png"), str(out / "nowhere"))}
    records = [None, None]
    made = (out / "room_00" / "result.json").stat().st_mtime
    _finished_in_flight(records, started, since=made - 1)
    res = json.loads((out / "room_00" / "result.json").read_text())
    assert records[0]["status"] == "ok" and records[0]["n_planes"] == res["n_planes"]
    # (its layout's share too, as every other record of the summary has it)
    assert records[0]["photo_edges"] == res.get("photo_edges")
    assert records[1] is None
    # a folder finished before this run started (--overwrite redoing it) is not counted
    records = [None, None]
    _finished_in_flight(records, started, since=made + 10)
    assert records == [None, None]


def test_dask_gives_byte_identical_outputs(first_run, panos, tmp_path):
    import distributed  # in the test extra: this test never skips
    ref, _ = first_run
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        summary = run_batch([panos], out, RunOptions(threads=1), engine="dask",
                            scheduler=cluster.scheduler_address)
        assert (summary["ok"], summary["failed"]) == (10, 2)
        assert _files(out) == _files(ref)
        again = run_batch([panos], out, RunOptions(threads=1), engine="dask",
                          scheduler=cluster.scheduler_address)
        assert (again["skipped"], again["failed"]) == (10, 2)
        # the machine's cores shared by both workers' threads, not each worker's own
        from popup_cli.batch.task import _worker_threads
        with distributed.Client(cluster) as client:
            assert client.submit(_worker_threads, pure=False).result() == \
                max(1, (os.cpu_count() or 1) // 2)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["engine"] == "dask" and on_disk["skipped"] == 10


@pytest.mark.parametrize("args, message", [
    (["nowhere/"], "popup run: error: no such file or folder: nowhere/"),
    (["EMPTY"], "popup run: error: no panoramas (.jpg, .jpeg, .png) in EMPTY"),
    (["PANO", "--engine", "spark"], "popup run: error: engine must be one of local, dask, "
                                    "got 'spark'"),
    (["PANO", "--engine", "dask"], "popup run: error: --engine dask needs --scheduler ADDRESS"),
    (["PANO", "--model", "MODEL"], "popup run: error: MODEL: not a loadable ONNX model"),
    (["PANO", "-o", "PANO"], "popup run: error: output folder is a file: PANO"),
])
def test_run_bad_usage(args, message, panos, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    bad_model = tmp_path / "bad.onnx"
    bad_model.write_bytes(b"not onnx")
    subst = {"EMPTY": str(empty), "PANO": str(panos / "room_00.png"), "MODEL": str(bad_model)}
    args = [subst.get(a, a) for a in args]
    message = message.replace("EMPTY", str(empty)).replace("MODEL", str(bad_model))
    message = message.replace("PANO", subst["PANO"])
    if "-o" not in args:
        args += ["-o", str(tmp_path / "out")]
    proc = run_popup("run", *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), proc.stderr


def test_inputs_are_streamed_in_a_stable_order(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / ".hidden").mkdir()
    for name in ("z.jpg", "a.png", "a.jpg", "notes.txt", "b/c.JPEG", ".hidden/x.png",
                 "b/.tmp.png"):
        (tmp_path / name).write_bytes(b"")
    out = tmp_path / "b" / "out"
    out.mkdir()
    (out / "preview.png").write_bytes(b"")
    items = list(iter_items([tmp_path], exclude=[out]))
    assert [(Path(i.path).relative_to(tmp_path).as_posix(), i.rel) for i in items] == [
        ("a.jpg", "a.jpg"), ("a.png", "a.png"), ("z.jpg", "z"), ("b/c.JPEG", "b/c")]
    assert [i.rel for i in iter_items([str(tmp_path / "*.jpg")])] == ["a", "z"]
    assert [i.rel for i in iter_items([tmp_path / "z.jpg"])] == ["z"]


def test_duplicates_run_once_and_clashing_names_fail(panos, tmp_path):
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "room_00.png").write_bytes((panos / "room_01.png").read_bytes())
    out = tmp_path / "out"
    proc = run_popup("run", panos / "room_00.png", panos / "room_00.png", other / "room_00.png",
                     "-o", out, "--jobs", "1", "--no-preview")
    assert proc.returncode == 1
    summary = json.loads((out / "summary.json").read_text())
    assert [r["status"] for r in summary["items"]] == ["ok", "failed"]
    assert summary["items"][1]["error"] == \
        f"output folder room_00/ is already made from {panos / 'room_00.png'}"
    assert summary["items"][1]["photo_edges"] is None  # (the summary's keys on every record)
    assert "popup run: 2 panoramas" in proc.stderr


def test_output_folders_have_normal_permissions(first_run):
    """Folders built under a temporary name keep a normal folder's mode (not
    mkdtemp's 0700) once renamed into place."""
    out, _ = first_run
    mask = os.umask(0)
    os.umask(mask)
    for rel in GOOD:
        assert ((out / rel).stat().st_mode & 0o777) == (0o777 & ~mask), rel


def test_a_stopped_pools_sentinels_fail_quietly(capsys):
    """The feeder thread of a pool stopped mid-run can fail to send a worker's stop
    sentinel (None) into a closed pipe; that is silent (it printed a traceback after
    'popup run: interrupted'), and any other feeder error still reports as before."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from popup_cli.batch.engines import _quiet_stop_sentinels
    pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
    try:
        _quiet_stop_sentinels(pool)
        hook = pool._call_queue._on_queue_feeder_error
        hook(OSError(9, "Bad file descriptor"), None)
        assert capsys.readouterr().err == ""
        try:
            raise ValueError("not a sentinel")
        except ValueError as exc:
            hook(exc, "other")
        assert "not a sentinel" in capsys.readouterr().err
    finally:
        pool.shutdown()


def test_a_tampered_result_is_redone_or_echoed_only_as_numbers(tmp_path):
    """A folder whose result.json is not a JSON object is not finished (it is made
    again, no crash); a finished one's photo_edges reaches the summary only as a share
    in [0, 1] (NaN, a string or 7 become null), its plane count only as an integer."""
    from popup_cli.batch.task import _input_stamp, is_done, skipped_record
    pano = tmp_path / "p.png"
    pano.write_bytes(b"not read here")
    folder = tmp_path / "out" / "p"
    folder.mkdir(parents=True)
    (folder / "result.json").write_text("[1, 2]")
    assert is_done(pano, folder) is None and skipped_record(pano, folder) is None
    for value, want in (("NaN", None), ('"0.5"', None), ("7", None), ("0.25", 0.25)):
        stamp = json.dumps({"status": "ok", "n_planes": 3, **_input_stamp(pano)})
        (folder / "result.json").write_text(stamp[:-1] + f', "photo_edges": {value}}}')
        assert skipped_record(pano, folder)["photo_edges"] == want, value
    for value, want in (('"3"', None), ("1e400", None), ("-2", None), ("true", None), ("3", 3)):
        stamp = json.dumps({"status": "ok", **_input_stamp(pano)})
        (folder / "result.json").write_text(stamp[:-1] + f', "n_planes": {value}}}')
        assert skipped_record(pano, folder)["n_planes"] == want, value
