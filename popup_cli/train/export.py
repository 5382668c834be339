"""ONNX export with popup's contract in ``metadata_props`` (DESIGN §4)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from popup_cli import __version__

__all__ = ["export", "CONTRACT_KEY"]

from popup_cli.contract import CONTRACT_KEY  # noqa: E402  (re-exported)


def contract(cfg, name):
    """The metadata a model states so that ``popup predict`` can run it."""
    from popup_cli.contract import NORMALISATION, channels_for
    from popup_cli.train.net import STRIDE
    channels = channels_for(cfg["channels"])
    outputs = output_names(cfg.get("layout", False))
    units = {"depth": "metres (range)", "boundary": "1/m"}
    if cfg.get("layout"):  # (N, 2, W): per column, rows floor and ceiling (DESIGN §4)
        units["layout"] = ("radians: per column the latitude where the room's walls meet "
                           "the floor (row 0) and the ceiling (row 1)")
    return {"name": name, "format": "popup-model", "version": 1, "popup": __version__,
            "input": "image", "channels": channels, "n_channels": len(channels),
            "normalisation": dict(NORMALISATION),
            "layout": "NCHW float32", "stride": STRIDE, "train_size": list(cfg["size"]),
            "outputs": outputs,
            # "local": normals in each pixel's own frame, n = Ry(−lon)·n_local (DESIGN §4)
            "normals_frame": cfg.get("loss", {}).get("normals_frame", "camera"),
            "units": units,
            "frame": "equirect-yup-v1", "width": cfg["width"], "loss": cfg.get("loss", {}),
            "training_data": cfg["data"]}


def output_names(layout):
    """The ONNX outputs, in order: the contract's three maps, and ``layout`` for a network
    with the layout head."""
    return ["depth", "normals", "boundary"] + (["layout"] if layout else [])


def export(checkpoint, output, *, name="popup", opset=17, check=True):
    """Write ``output`` (.onnx) from a checkpoint; returns info dict with
    ``size_mb`` and ``parity`` (max |ONNX Runtime − PyTorch| on random input)."""
    from popup_cli.train import require_torch
    torch = require_torch()
    import io

    import onnx

    from popup_cli.train.loop import load_checkpoint
    from popup_cli.train.net import CHANNEL_MODES, Exported, PlaneAwareNet

    state = load_checkpoint(checkpoint)
    cfg = state["config"]
    net = PlaneAwareNet(width=cfg["width"], channels=CHANNEL_MODES[cfg["channels"]],
                        layout=cfg.get("layout", False))
    net.load_state_dict(state["model"])
    net.eval()
    model = Exported(net)
    h, w = cfg["size"]
    x = torch.rand(1, net.channels, h, w)
    buf = io.BytesIO()
    import warnings
    with warnings.catch_warnings():  # the TorchScript exporter's notes on Slice folding
        warnings.simplefilter("ignore")
        _export(torch, model, x, buf, opset)
    proto = onnx.load_from_string(buf.getvalue())
    return _finish(proto, cfg, name, state, net, model, h, w, check, output)


def _export(torch, model, x, buf, opset):
    names = output_names(model.net.layout)
    axes = {k: {0: "N", 2: "H", 3: "W"} for k in ("image", "depth", "normals", "boundary")}
    if model.net.layout:
        axes["layout"] = {0: "N", 2: "W"}
    torch.onnx.export(model, (x,), buf, input_names=["image"], output_names=names,
                      opset_version=opset, dynamic_axes=axes, dynamo=False)


def _finish(proto, cfg, name, state, net, model, h, w, check, output):
    """Add the contract to the graph's metadata, check parity, write the file."""
    import torch

    from popup_cli.fileio import atomic_write

    meta = contract(cfg, name)
    meta["checkpoint"] = {"epoch": state["epoch"], "step": state["step"],
                          "wall_s": round(state["wall_s"], 1)}
    entry = proto.metadata_props.add()
    entry.key, entry.value = CONTRACT_KEY, json.dumps(meta)
    data = proto.SerializeToString()
    parity = float("nan")
    if check:
        import onnxruntime as ort
        sess = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
        x = torch.rand(1, net.channels, h // 2 * 2, w // 2 * 2)
        with torch.no_grad():
            ref = [t.numpy() for t in model(x)]
        got = sess.run(None, {"image": x.numpy()})
        parity = max(float(np.abs(a - b).max()) for a, b in zip(ref, got))
    atomic_write(Path(output), data)
    return {"size_mb": len(data) / 1e6, "parity": parity, "contract": meta}
