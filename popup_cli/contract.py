"""The network contract (DESIGN.md §4) in one place: the input channels and their
encoding, the metadata key, the normals' frame. ``predict`` (ONNX Runtime) and
``train`` (PyTorch) both encode inputs and read outputs through this module, so a
model always runs on the inputs it was trained on.

To add an input channel: add it to :data:`CHANNEL_MAPS` (how it is computed from
the pixel grid) and to a mode in :data:`CHANNEL_SETS`; the network's width follows.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CONTRACT_KEY", "CHANNEL_SETS", "CHANNEL_MAPS", "NORMALISATION", "channels_for",
           "encode_input", "normals_to_camera"]

CONTRACT_KEY = "popup_contract"  # the ONNX metadata_props key holding the JSON contract

# coordinate channels, from the (lon, lat) grid of DESIGN.md §1, each in [−1, 1]
CHANNEL_MAPS = {"lat": lambda lon, lat: lat / (np.pi / 2), "lon": lambda lon, lat: lon / np.pi}
NORMALISATION = {"rgb": "[0,1]", "lat": "lat/(pi/2)", "lon": "lon/pi"}
# train --channels MODE -> the channel names after R, G, B
CHANNEL_SETS = {"latlon": ["lat", "lon"], "lat": ["lat"], "lon": ["lon"], "none": []}


def channels_for(mode):
    """The full channel list of a ``train --channels`` mode: R, G, B then coordinates."""
    return ["R", "G", "B"] + CHANNEL_SETS[mode]


def encode_input(rgb, channels):
    """(N, H, W, 3) or (H, W, 3) uint8 → (N, C, H, W) float32 network input: RGB in
    [0, 1], then the coordinate channels named in ``channels`` (after R, G, B)."""
    from popup_cli.sphere import equirect_lonlat

    rgb = np.asarray(rgb)
    if rgb.ndim == 3:
        rgb = rgb[None]
    n, h, w, _ = rgb.shape
    x = rgb.astype(np.float32).transpose(0, 3, 1, 2) / 255.0
    extra = [name for name in channels[3:]]
    if not extra:
        return np.ascontiguousarray(x)
    lon, lat = equirect_lonlat(h, w)
    coords = np.stack([CHANNEL_MAPS[name](lon, lat) for name in extra]).astype(np.float32)
    return np.concatenate([x, np.broadcast_to(coords, (n,) + coords.shape)], axis=1)


def normals_to_camera(normals, contract, lon):
    """A network's normals (..., H, W, 3) in the camera frame, as its contract says
    (``normals_frame``: ``camera``, or ``local``: n = Ry(−lon)·n_local)."""
    if contract.get("normals_frame", "camera") == "local":
        from popup_cli.sphere import normals_from_local
        return normals_from_local(normals, lon).astype(np.float32)
    return normals
