"""Bounds checked before anything is allocated (DESIGN.md §5).

A panorama may have at most :func:`max_pixels` pixels (default 8192×16384,
``$POPUP_MAX_PIXELS`` or ``popup --max-pixels N`` to change it). Image sizes are
read from the file header (PNG, JPEG) before decoding, and bundle members from
their ``.npy`` headers before any decompression, so a small file that claims or
inflates to a huge array is refused in one line instead of eating the memory.
"""

from __future__ import annotations

import os
import struct

from popup_cli.errors import InputError

__all__ = ["DEFAULT_MAX_PIXELS", "max_pixels", "set_max_pixels", "check_pixels",
           "image_header_size"]

DEFAULT_MAX_PIXELS = 8192 * 16384
_ENV = "POPUP_MAX_PIXELS"


def max_pixels():
    """The largest panorama (H·W pixels) popup accepts."""
    text = os.environ.get(_ENV)
    if not text:
        return DEFAULT_MAX_PIXELS
    try:
        value = int(text)
    except ValueError:
        raise InputError(f"${_ENV} must be a whole number of pixels, got {text!r}") from None
    if value < 4:
        raise InputError(f"${_ENV} must be ≥ 4, got {value}")
    return value


def set_max_pixels(value):
    """Set the limit for this process and the workers it starts."""
    if value < 4:
        raise InputError(f"--max-pixels must be ≥ 4, got {value}")
    os.environ[_ENV] = str(int(value))


def check_pixels(h, w, what):
    """Refuse an H×W panorama over the limit, naming ``what`` and the switch."""
    limit = max_pixels()
    if h * w > limit:
        raise InputError(f"{what} is {h}x{w} = {h * w:,} pixels, over the limit of "
                         f"{limit:,} (raise it with popup --max-pixels N or ${_ENV})")


def image_header_size(data):
    """(H, W) from a PNG or JPEG header, or None for other formats.

    Raises InputError for a PNG/JPEG whose header is truncated or malformed.
    """
    head = bytes(data[:32])
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        if len(head) < 24 or head[12:16] != b"IHDR":
            raise InputError("not a readable image (PNG without an image header)")
        w, h = struct.unpack(">II", head[16:24])
        return h, w
    if head.startswith(b"\xff\xd8"):
        return _jpeg_size(data)
    return None


# Start-of-frame markers (baseline, progressive, lossless, ...), not DHT/JPG/DAC.
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_size(data):
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            raise InputError("not a readable image (corrupt JPEG marker before the frame header)")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:  # no length
            i += 2
            continue
        (length,) = struct.unpack(">H", bytes(data[i + 2:i + 4]))
        if length < 2:
            raise InputError("not a readable image (corrupt JPEG segment length)")
        if marker in _SOF:
            if i + 9 > n:
                break
            h, w = struct.unpack(">HH", bytes(data[i + 5:i + 9]))
            return h, w
        if marker == 0xD9:
            break
        i += 2 + length
    raise InputError("not a readable image (JPEG without a frame header: corrupt or truncated?)")
