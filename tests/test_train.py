"""The network, the plane-aware loss, a short training run, ONNX export and
popup predict. Needs the train extra (PyTorch); CI installs it and sets
POPUP_REQUIRE_TORCH=1 so that a missing torch fails instead of skipping."""

import json
import math
import os

import numpy as np
import pytest

if not os.environ.get("POPUP_REQUIRE_TORCH"):
    pytest.importorskip("torch")
import torch  # noqa: E402

from conftest import run_popup  # noqa: E402
from popup_cli.errors import InputError  # noqa: E402
from popup_cli.train.loss import (LossConfig, berhu, plane_weight, rays_like,  # noqa: E402
                                  scale_terms, total_loss)
from popup_cli.train.net import PlaneAwareNet, wrap_pad  # noqa: E402


def test_berhu_branches():
    x = torch.tensor([0.1, -0.5, 1.0, -2.0])
    mask = torch.ones(4, dtype=torch.bool)
    t = 0.2 * 2.0  # 20 % of the largest error
    want = [0.1, (0.25 + t * t) / (2 * t), (1 + t * t) / (2 * t), (4 + t * t) / (2 * t)]
    np.testing.assert_allclose(berhu(x, mask).numpy(), want, rtol=1e-6)
    small = torch.tensor([0.05, 0.2, 0.3])  # T = 0.06: 0.05 is below it
    np.testing.assert_allclose(berhu(small, torch.ones(3, dtype=torch.bool)).numpy()[0],
                               0.05, rtol=1e-6)


def test_plane_weight():
    x = torch.tensor([1.0, 2.0, 3.0])
    c = torch.tensor([0.0, 1.0, 2.0])
    np.testing.assert_allclose(plane_weight(x, c).numpy(), [1, 2 / math.e, 3 / math.e ** 2],
                               rtol=1e-6)


def test_plane_distance_term_is_zero_for_the_true_plane_and_grows_off_it():
    h, w = 16, 32
    rays = rays_like(torch.zeros(1, 1, h, w))
    n = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, h, w)  # wall z = -2
    bz = rays[:, 2:3]
    valid = bz < -0.3
    depth = torch.where(valid, 2.0 / (-bz).clamp_min(1e-3), torch.ones_like(bz))
    gt = {"depth": depth, "normals": n, "boundary": torch.zeros(1, 1, h, w)}
    pred = {"depth": depth.clone(), "normals": n.clone(), "boundary": torch.zeros(1, 1, h, w)}
    l_z, l_n, l_c, l_d = scale_terms(pred, gt, valid, rays, LossConfig())
    assert float(l_z) == 0 and float(l_d) == 0 and float(l_c) == 0
    assert float(l_n) == pytest.approx(-1.0)
    pred["depth"] = depth * 1.1  # the plane pushed back by 10 %: n·X off by 0.2 m
    l_z, _, _, l_d = scale_terms(pred, gt, valid, rays, LossConfig(berhu=False))
    assert float(l_d) == pytest.approx(0.2 ** 2, rel=1e-4)  # L2 ablation: (n·X − n*·X*)²
    assert float(l_z) > 0


def test_network_shapes_and_wrap_padding():
    net = PlaneAwareNet(width=0.125)
    out = net(torch.rand(2, 5, 32, 64))
    assert out["depth"].shape == (2, 1, 32, 64) and out["normals_half"].shape == (2, 3, 16, 32)
    assert (out["depth"] > 0).all() and (out["boundary"] >= 0).all()
    x = torch.arange(6.0).view(1, 1, 1, 6)
    assert wrap_pad(x, 0, 2)[0, 0, 0].tolist() == [4, 5, 0, 1, 2, 3, 4, 5, 0, 1]
    assert PlaneAwareNet(width=0.125, channels=3)(torch.rand(1, 3, 32, 64))["depth"].shape[1] == 1


def test_baseline_and_ablation_switches():
    net = PlaneAwareNet(width=0.125)
    out = net(torch.rand(1, 5, 32, 64))
    gt = {"depth": torch.rand(1, 1, 32, 64) + 1,
          "normals": torch.nn.functional.normalize(torch.randn(1, 3, 32, 64), dim=1),
          "boundary": torch.rand(1, 1, 32, 64)}
    _, logs = total_loss(out, gt, LossConfig(kind="baseline"))
    assert "l2_1" in logs and "z_1" not in logs
    full, _ = total_loss(out, gt)
    no_plane, _ = total_loss(out, gt, LossConfig(plane_loss=False))
    assert float(no_plane.detach()) < float(full.detach())


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from popup_cli.synth import synth_many
    from popup_cli.train.loop import TrainConfig, train
    root = tmp_path_factory.mktemp("train")
    synth_many(root / "data", 10, seed=3, size=(32, 64))
    cfg = TrainConfig(data=str(root / "data"), out=str(root / "run"), size=(32, 64),
                      width=0.125, epochs=6, batch=4, lr=2e-3, val_count=2, seed=1)
    train(cfg, log=lambda m: None)
    return root, cfg


def test_a_few_steps_lower_the_loss(tiny_run):
    root, _ = tiny_run
    hist = json.loads((root / "run" / "history.json").read_text())
    assert len(hist) == 6 and hist[-1]["train_loss"] < hist[0]["train_loss"]
    assert "abs_rel" in hist[-1]["held_out"]["depth"]


def test_resume_continues_where_it_stopped(tiny_run, tmp_path):
    import shutil
    from popup_cli.train.loop import TrainConfig, load_checkpoint, train
    root, cfg = tiny_run
    shutil.copytree(root / "run", tmp_path / "run")
    (tmp_path / "run" / "last.pt").unlink()
    shutil.copy(tmp_path / "run" / "epoch_003.pt", tmp_path / "run" / "last.pt")
    cfg2 = TrainConfig(**{**cfg.__dict__, "out": str(tmp_path / "run")})
    train(cfg2, resume=True, log=lambda m: None)
    a = load_checkpoint(root / "run" / "last.pt")["model"]
    b = load_checkpoint(tmp_path / "run" / "last.pt")["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k])  # same batches, same seeds: same weights


def test_init_starts_from_the_weights_with_a_fresh_schedule(tiny_run, tmp_path):
    from popup_cli.train.loop import TrainConfig, load_checkpoint, train
    root, cfg = tiny_run
    start = root / "run" / "epoch_003.pt"
    cfg2 = TrainConfig(**{**cfg.__dict__, "out": str(tmp_path / "ft"), "epochs": 1,
                          "max_steps": 0, "lr": 1e-12, "init": str(start)})
    train(cfg2, log=lambda m: None)
    got = load_checkpoint(tmp_path / "ft" / "last.pt")
    a = load_checkpoint(start)["model"]
    for k in a:  # a learning rate of 1e-12 keeps the weights where they started
        torch.testing.assert_close(got["model"][k], a[k], rtol=0, atol=1e-6)
    assert got["epoch"] == 1 and len(got["history"]) == 1  # its own, fresh history
    assert got["config"]["init"] == str(start)
    wide = TrainConfig(**{**cfg2.__dict__, "out": str(tmp_path / "w"), "width": 0.25})
    with pytest.raises(InputError, match="is not this run's"):
        train(wide, log=lambda m: None)


def test_export_parity_and_predict(tiny_run, tmp_path):
    root, _ = tiny_run
    model = tmp_path / "m.onnx"
    run_popup("export-onnx", root / "run" / "last.pt", "-o", model, check=0)
    from popup_cli.predict import Model
    m = Model(model)
    assert m.contract["channels"] == ["R", "G", "B", "lat", "lon"] and m.contract["stride"] == 4
    import onnxruntime as ort
    from popup_cli.train.export import export
    info = export(root / "run" / "last.pt", tmp_path / "m2.onnx")
    assert info["parity"] < 1e-4
    # dynamic H, W: run at another size than the training one
    out = ort.InferenceSession(str(model)).run(None, {"image": np.random.rand(1, 5, 48, 96)
                                                      .astype(np.float32)})
    assert out[0].shape == (1, 1, 48, 96)
    import cv2
    img = (np.random.default_rng(0).random((40, 80, 3)) * 255).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "pano.png"), img)
    proc = run_popup("predict", tmp_path / "pano.png", "--model", model, "--size", "32x64",
                     check=0)
    from popup_cli.bundle import bundle_from_bytes
    b = bundle_from_bytes(proc.stdout)
    assert b.shape == (32, 64) and b.meta["model"]["sha256"] == m.sha256
    np.testing.assert_allclose(np.linalg.norm(b["normals"], axis=-1), 1, atol=1e-4)
    seg = run_popup("segment", input=proc.stdout, check=0)
    fit = run_popup("fit", input=seg.stdout, check=0)
    run_popup("mesh", "-", "-o", tmp_path / "room.glb", "--level", "4", input=fit.stdout,
              check=0)
    # the network at a smaller size, its maps resampled to the working size
    small = run_popup("predict", tmp_path / "pano.png", "--model", model, "--size", "64x128",
                      "--run-size", "32x64", check=0)
    bs = bundle_from_bytes(small.stdout)
    from popup_cli.predict import predict_maps
    rgb = np.ascontiguousarray(cv2.imread(str(tmp_path / "pano.png"))[..., ::-1])
    want = predict_maps(m, rgb, size=(64, 128), run_size=(32, 64))[0]
    assert bs.shape == (64, 128)
    np.testing.assert_allclose(bs["depth"], want, rtol=1e-5)
    # normals derived from the predicted depth (auto picks them for models without lon)
    dn = run_popup("predict", tmp_path / "pano.png", "--model", model, "--size", "64x128",
                   "--run-size", "32x64", "--normals", "depth", check=0)
    bd = bundle_from_bytes(dn.stdout)
    from popup_cli.derive import derive
    from popup_cli.maps import orient_normals, resize_map
    from popup_cli.predict import VIEWS, run_views
    raw = run_views(m, resize_map(rgb, (32, 64), kind="linear"), VIEWS)["depth"]
    want_n = resize_map(derive(np.maximum(raw, 1e-3).astype(np.float32)).normals, (64, 128),
                        kind="normals")
    np.testing.assert_allclose(bd["normals"], orient_normals(want_n)[0], atol=1e-5)
    assert bd.meta["model"]["normals"] == "depth" and bs.meta["model"]["normals"] == "network"
    from popup_cli.predict import normals_source
    assert normals_source(m) == "network"
    m.contract = {**m.contract, "channels": ["R", "G", "B", "lat"]}
    assert normals_source(m) == "depth" and normals_source(m, "network") == "network"
    bad = run_popup("predict", tmp_path / "pano.png", "--model", model, "--run-size", "30x60")
    assert bad.returncode == 2 and bad.stderr.strip() == (
        "popup predict: error: the network runs at HxW with W = 2H and H divisible by 4, "
        "got 30x60")
    tiny = run_popup("predict", tmp_path / "pano.png", "--model", model, "--run-size", "16x32")
    assert tiny.returncode == 2 and tiny.stderr.startswith(
        "popup predict: error: the model cannot run at 16x32 (") and len(
        tiny.stderr.strip().splitlines()) == 1


def test_predict_on_a_terminal_writes_beside_the_input(tiny_run, tmp_path):
    import cv2
    import pty
    import subprocess
    import sys
    from conftest import ROOT
    root, _ = tiny_run
    model = tmp_path / "m.onnx"
    run_popup("export-onnx", root / "run" / "last.pt", "-o", model, check=0)
    cv2.imwrite(str(tmp_path / "hall.png"), np.zeros((32, 64, 3), np.uint8))
    master, slave = pty.openpty()
    proc = subprocess.run([sys.executable, "-m", "popup_cli", "predict", str(tmp_path / "hall.png"),
                           "--model", str(model)], stdout=slave, stderr=subprocess.PIPE, cwd=ROOT)
    os.close(slave)
    os.close(master)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "hall.popup.npz").exists()
    assert "hall.popup.npz" in proc.stderr.decode()


@pytest.mark.parametrize("case", ["bad model", "not 2:1", "corrupt jpeg", "no contract",
                                  "contract not an object", "contract field of a wrong type",
                                  "contract channels null", "contract stride zero",
                                  "contract train_size one number"])
def test_predict_errors(case, tmp_path, tiny_run):
    import cv2
    good = tmp_path / "pano.png"
    cv2.imwrite(str(good), np.zeros((32, 64, 3), np.uint8))
    args, msg = None, None
    if case == "bad model":
        (tmp_path / "m.onnx").write_bytes(b"not a model")
        args, msg = [good, "--model", tmp_path / "m.onnx"], "not a loadable ONNX model"
    elif case == "not 2:1":
        cv2.imwrite(str(tmp_path / "sq.png"), np.zeros((40, 60, 3), np.uint8))
        args, msg = [tmp_path / "sq.png"], "W = 2H, got 40x60"
    elif case == "corrupt jpeg":
        (tmp_path / "c.jpg").write_bytes(b"\xff\xd8\xff\xe0" + b"\x00" * 20)
        args, msg = [tmp_path / "c.jpg"], "not a readable image"
    else:
        import onnx
        from onnx import TensorProto, helper
        node = helper.make_node("Identity", ["image"], ["depth"])
        graph = helper.make_graph([node], "g", [helper.make_tensor_value_info(
            "image", TensorProto.FLOAT, [1, 5, 8, 16])], [helper.make_tensor_value_info(
                "depth", TensorProto.FLOAT, [1, 5, 8, 16])])
        # (at the opset popup exports: onnx's newest can be ahead of onnxruntime's)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
        msg = "states no popup contract"
        if case == "contract not an object":  # JSON, but a list (was: AttributeError)
            helper.set_model_props(model, {"popup_contract": "[1, 2]"})
            msg = "its 'popup_contract' metadata is not a JSON object"
        elif case == "contract field of a wrong type":  # (was: TypeError)
            helper.set_model_props(model, {"popup_contract": '{"name": "x", "channels": 5}'})
            msg = "its popup_contract's 'channels' must be a list of strings"
        elif case == "contract channels null":  # (was: TypeError from set(None))
            helper.set_model_props(model, {"popup_contract": '{"name": "x", "channels": null}'})
            msg = "its popup_contract's 'channels' must be a list of strings"
        elif case == "contract stride zero":  # (was: ZeroDivisionError in check_sizes)
            helper.set_model_props(model, {"popup_contract": '{"name": "x", "stride": 0}'})
            msg = "its popup_contract's 'stride' must be an integer from 1 to 4096"
        elif case == "contract train_size one number":  # (was: ValueError unpacking it)
            helper.set_model_props(model, {"popup_contract": '{"name": "x", "train_size": [256]}'})
            msg = "its popup_contract's 'train_size' must be [H, W], two integers"
        onnx.save(model, str(tmp_path / "plain.onnx"))
        args = [good, "--model", tmp_path / "plain.onnx"]
    root, _ = tiny_run
    model = tmp_path / "ok.onnx"
    if case in ("not 2:1", "corrupt jpeg"):
        run_popup("export-onnx", root / "run" / "last.pt", "-o", model, check=0)
        args += ["--model", model]
    proc = run_popup("predict", *args, "-o", tmp_path / "out.npz")
    assert proc.returncode == 2, proc.stderr
    assert msg in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out.npz").exists()


def test_local_frame_targets_give_the_same_loss():
    """Normals in each pixel's own frame (DESIGN §4): with targets and rays turned
    into that frame, a perfect prediction has the same loss terms as in the camera
    frame, and a yaw-rolled scene has the same local normals column for column."""
    torch = pytest.importorskip("torch")
    from popup_cli.analytic import analytic_room
    from popup_cli.sphere import equirect_lonlat, normals_from_local, normals_to_local
    from popup_cli.train.loss import LossConfig, rays_like, scale_terms
    from popup_cli.train.loop import _targets

    room = analytic_room(32, seed=1)
    batch = {"depth": room["depth"][None], "normals": room["normals"][None],
             "boundary": room["boundary"][None]}
    got = {}
    for frame in ("camera", "local"):
        gt = _targets(batch, "cpu", frame)
        valid = gt["depth"] > 0
        got[frame] = [t.item() for t in scale_terms(gt, gt, valid,
                                                    rays_like(gt["depth"], frame),
                                                    LossConfig(normals_frame=frame))]
        assert got[frame][3] < 1e-8  # L_D: the true plane distance in either frame
    np.testing.assert_allclose(got["local"], got["camera"], atol=1e-6)
    lon = equirect_lonlat(32, 64)[0]
    local = normals_to_local(room["normals"], lon)
    np.testing.assert_allclose(normals_from_local(local, lon), room["normals"], atol=1e-6)
    # a yaw of k columns turns camera normals but leaves local ones as they were
    k = 16
    delta = 2 * np.pi * k / 64
    c, s = np.cos(delta), np.sin(delta)
    n = np.roll(room["normals"], k, axis=1).astype(np.float64)
    yawed = n.copy()
    yawed[..., 0], yawed[..., 2] = n[..., 0] * c - n[..., 2] * s, n[..., 0] * s + n[..., 2] * c
    np.testing.assert_allclose(normals_to_local(yawed, lon), np.roll(local, k, axis=1),
                               atol=1e-5)
    del torch


# -- the per-column room shell (train --layout) ------------------------------------------

def test_layout_targets_of_a_square_room():
    from popup_cli.train.data import layout_targets
    meta = {"synth": {"floor_plan": [[-2, -2], [2, -2], [2, 2], [-2, 2]], "camera_height": 1.5,
                      "ceiling": "flat", "ceiling_y": 1.0}}
    w = 8  # column centres at longitudes -157.5, -112.5, ..., 157.5 degrees
    t = layout_targets(meta, w)
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    r = 2 / np.maximum(np.abs(np.sin(lon)), np.abs(np.cos(lon)))  # to the square's walls
    np.testing.assert_allclose(t[0], -np.arctan2(1.5, r), rtol=1e-6)
    np.testing.assert_allclose(t[1], np.arctan2(1.0, r), rtol=1e-6)
    sloped = layout_targets({"synth": {**meta["synth"], "ceiling": "sloped"}}, w)
    assert np.isnan(sloped[1]).all() and np.isfinite(sloped[0]).all()
    tilted = layout_targets({"synth": {**meta["synth"], "rotation": np.eye(3).tolist()}}, w)
    assert np.isnan(tilted).all() and np.isnan(layout_targets({}, w)).all()


def test_augment_turns_and_flips_the_layout_with_the_columns():
    from popup_cli.train.data import augment
    n, h, w = 6, 8, 16
    col = np.arange(w, dtype=np.float32)
    batch = {"rgb": np.zeros((n, h, w, 3), np.uint8),
             "depth": np.tile(col + 1, (n, h, 1)),  # a column marker colour jitter leaves
             "normals": np.zeros((n, h, w, 3), np.float32),
             "boundary": np.zeros((n, h, w), np.float32),
             "layout": np.tile(col, (n, 2, 1))}
    out = augment(batch, np.random.default_rng(5))
    moved = 0
    for i in range(n):
        np.testing.assert_array_equal(out["layout"][i, 0], out["depth"][i, 0] - 1)
        np.testing.assert_array_equal(out["layout"][i, 1], out["depth"][i, 0] - 1)
        moved += not np.array_equal(out["layout"][i, 0], col)
    assert moved >= n - 1  # turned (and some mirrored), not left alone


def test_column_latitudes_is_a_soft_argmax_interpolated_around_the_seam():
    from popup_cli.train.net import column_latitudes
    h, w = 8, 4
    logits = torch.full((1, 2, h, w), -60.0)
    rows = [1, 2, 5, 6]  # one row per column, both channels
    for c, r in enumerate(rows):
        logits[0, :, r, c] = 60.0
    lat = lambda r: math.pi / 2 - (r + 0.5) / h * math.pi  # noqa: E731
    got = column_latitudes(logits)[0, 0].numpy()
    want = []
    for c in range(w):  # full-width columns 2c and 2c + 1, a quarter from the neighbours
        want += [0.75 * lat(rows[c]) + 0.25 * lat(rows[c - 1]),
                 0.75 * lat(rows[c]) + 0.25 * lat(rows[(c + 1) % w])]
    np.testing.assert_allclose(got, want, rtol=1e-5)


@pytest.fixture(scope="module")
def layout_run(tmp_path_factory, tiny_run):
    from popup_cli.synth import synth_many
    from popup_cli.train.loop import TrainConfig, train
    root = tmp_path_factory.mktemp("layout")
    synth_many(root / "data", 10, seed=4, size=(32, 64))
    cfg = TrainConfig(data=str(root / "data"), out=str(root / "run"), size=(32, 64),
                      width=0.125, channels="none", epochs=4, batch=4, lr=2e-3, val_count=2,
                      seed=1, layout=True, loss={"normals_frame": "local"})
    logs = []
    train(cfg, log=logs.append)
    return root, cfg, logs


def test_a_layout_run_learns_the_boundaries_and_exports_them(layout_run, tmp_path):
    root, cfg, logs = layout_run
    hist = json.loads((root / "run" / "history.json").read_text())
    first, last = hist[0]["held_out"]["layout"], hist[-1]["held_out"]["layout"]
    assert last["floor_mean_deg"] < first["floor_mean_deg"]
    assert "layout floor" in logs[-1]
    from popup_cli.train.export import export
    info = export(root / "run" / "last.pt", tmp_path / "m.onnx")
    assert info["parity"] < 1e-4 and info["contract"]["outputs"][-1] == "layout"
    assert "layout" in info["contract"]["units"]
    import onnxruntime as ort
    sess = ort.InferenceSession(str(tmp_path / "m.onnx"))
    out = sess.run(["layout"], {"image": np.random.rand(2, 3, 48, 96).astype(np.float32)})[0]
    assert out.shape == (2, 2, 96)  # dynamic N and W
    assert (np.abs(out) <= math.pi / 2).all()
    # popup predict keeps it, resampled to the working width, for popup layout
    import cv2
    img = (np.random.default_rng(1).random((64, 128, 3)) * 255).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "pano.png"), img)
    proc = run_popup("predict", tmp_path / "pano.png", "--model", tmp_path / "m.onnx",
                     "--size", "64x128", "--no-align", check=0)
    from popup_cli.bundle import bundle_from_bytes
    from popup_cli.predict import Model, resample_columns
    b = bundle_from_bytes(proc.stdout)
    lb = b.meta["layout_boundary"]
    assert len(lb["floor_lat"]) == len(lb["ceiling_lat"]) == 128 and lb["model"] == "popup"
    m = Model(tmp_path / "m.onnx")
    from popup_cli.maps import resize_map
    from popup_cli.predict import VIEWS, run_views
    raw = run_views(m, resize_map(img[..., ::-1].copy(), (32, 64), kind="linear"),
                    VIEWS)["layout"]
    np.testing.assert_allclose(lb["floor_lat"], resample_columns(raw, 128)[0], atol=1e-5)


def test_init_gives_a_network_a_new_layout_head_and_refuses_the_reverse(tiny_run, layout_run,
                                                                         tmp_path):
    from popup_cli.train.loop import TrainConfig, load_checkpoint, train
    root, cfg = tiny_run
    start = root / "run" / "last.pt"
    logs = []
    cfg2 = TrainConfig(**{**cfg.__dict__, "out": str(tmp_path / "ft"), "epochs": 1,
                          "max_steps": 1, "lr": 1e-12, "init": str(start), "layout": True})
    train(cfg2, log=logs.append)
    assert any("the layout head new" in m for m in logs)
    got = load_checkpoint(tmp_path / "ft" / "last.pt")["model"]
    a = load_checkpoint(start)["model"]
    assert any(k.startswith("layout_") for k in got) and not any(k.startswith("layout_")
                                                                for k in a)
    for k in a:
        torch.testing.assert_close(got[k], a[k], rtol=0, atol=1e-6)
    lroot, lcfg, _ = layout_run
    back = TrainConfig(**{**lcfg.__dict__, "out": str(tmp_path / "b"), "layout": False,
                          "init": str(lroot / "run" / "last.pt"), "max_steps": 1})
    with pytest.raises(InputError, match="do not fit this network"):
        train(back, log=lambda m: None)


def test_layout_targets_only_from_the_room_kinds_asked_for(layout_run):
    from popup_cli.train.data import load_folder
    root, _, _ = layout_run
    names = sorted(p.name for p in (root / "data").glob("*.npz"))[:3]
    every = load_folder(root / "data", (32, 64), names)["layout"]
    home = load_folder(root / "data", (32, 64), names, layout_rooms="home")["layout"]
    large = load_folder(root / "data", (32, 64), names, layout_rooms="large")["layout"]
    assert np.isfinite(every[:, 0]).all()  # popup synth's default rooms are home-sized
    np.testing.assert_array_equal(home, every)
    assert np.isnan(large).all()


def test_slim_and_interpolated_checkpoints(tiny_run, tmp_path):
    """slim: the weights without the optimizer (a third of the size) still resume a
    finished run as done; interpolate: (1 − α)·A + α·B exactly, B's config, and the
    tools refuse what they cannot do in one line."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path
    from popup_cli.train.loop import (TrainConfig, interpolate_checkpoints, load_checkpoint,
                                      slim_checkpoint, train)
    root, cfg = tiny_run
    full = root / "run" / "last.pt"
    slim = tmp_path / "slim.pt"
    slim_checkpoint(full, slim)
    assert slim.stat().st_size < 0.5 * full.stat().st_size
    s = load_checkpoint(slim)
    assert "optimizer" not in s and s["epoch"] == cfg.epochs
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(slim, run / "last.pt")
    logs = []
    train(TrainConfig(**{**cfg.__dict__, "out": str(run)}), resume=True, log=logs.append)
    assert any("weights only" in m for m in logs)
    for k, v in load_checkpoint(run / "last.pt")["model"].items():
        torch.testing.assert_close(v, s["model"][k])  # nothing left to train: unchanged
    a = load_checkpoint(root / "run" / "epoch_003.pt")["model"]
    b = load_checkpoint(full)["model"]
    for alpha in (0.0, 0.3, 1.0):
        interpolate_checkpoints(root / "run" / "epoch_003.pt", full, alpha, tmp_path / "i.pt")
        got = load_checkpoint(tmp_path / "i.pt")
        assert got["interpolated"]["alpha"] == alpha and got["config"] == s["config"]
        for k in b:
            want = b[k] if not b[k].is_floating_point() else \
                ((1 - alpha) * a[k].double() + alpha * b[k].double()).float()
            torch.testing.assert_close(got["model"][k], want, rtol=0, atol=1e-7)
    mid = tmp_path / "mid.pt"
    state = load_checkpoint(full)
    state["batch"] = 1
    torch.save(state, mid)
    with pytest.raises(InputError, match="stopped mid-epoch"):
        slim_checkpoint(mid, tmp_path / "x.pt")
    tool = Path(__file__).resolve().parents[1] / "models" / "checkpoint_tools.py"
    bad = subprocess.run([sys.executable, str(tool), "interpolate", str(full), str(full), "1.5",
                          str(tmp_path / "y.pt")], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.strip() == \
        "checkpoint_tools: error: alpha must be in [0, 1], got 1.5"
