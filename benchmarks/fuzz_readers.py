"""Long fuzzing of the bundle and image readers (CI runs 2,000 cases in
tests/test_fuzz.py; this runs as many as you like).

    python benchmarks/fuzz_readers.py [--cases 20000] [--seed 0]

Mutates a valid stored and a deflated bundle, a PNG and a JPEG (byte flips,
chosen bytes, truncations, duplicated runs) and feeds random bytes, and checks
that every reader either succeeds or raises popup's own error (exit 2 at the
CLI). Prints a table of outcomes per target; exits 1 if anything else was raised.
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
import traceback
from pathlib import Path

import cv2
import numpy as np

from popup_cli.analytic import analytic_room
from popup_cli.bundle import bundle_from_bytes, bundle_to_bytes
from popup_cli.errors import PopupError
from popup_cli.maps import read_image_rgb


def mutate(data, rng):
    data = bytearray(data)
    for _ in range(int(rng.integers(1, 7))):
        if not data:
            break
        op, pos = int(rng.integers(0, 4)), int(rng.integers(0, len(data)))
        if op == 0:
            data[pos] ^= int(rng.integers(1, 256))
        elif op == 1:
            data[pos] = int(rng.choice([0, 0xFF, 0x7F, 0x80, 0x41]))
        elif op == 2:
            del data[pos:]
        else:
            data[pos:pos] = data[pos:pos + int(rng.integers(1, 65))]
    return bytes(data)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    room = analytic_room(16, seed=1)
    rgb = np.ascontiguousarray(room["rgb"][..., ::-1])
    seeds = {"bundle (stored)": bundle_to_bytes(room),
             "bundle (deflated)": bundle_to_bytes(room, compress=True),
             "png": cv2.imencode(".png", rgb)[1].tobytes(),
             "jpg": cv2.imencode(".jpg", rgb)[1].tobytes()}
    outcomes = collections.defaultdict(collections.Counter)
    bad = []
    tmp = Path(tempfile.mkdtemp())
    t0 = time.perf_counter()
    for i in range(args.cases):
        name = list(seeds)[i % len(seeds)]
        data = mutate(seeds[name], rng) if i % 10 else rng.bytes(int(rng.integers(0, 4096)))
        try:
            if name.startswith("bundle"):
                bundle_from_bytes(data)
            else:
                path = tmp / f"f.{name}"
                path.write_bytes(data)
                read_image_rgb(path)
            outcomes[name]["read"] += 1
        except PopupError:
            outcomes[name]["refused (popup error)"] += 1
        except Exception:  # noqa: BLE001 - what the fuzzer is looking for
            outcomes[name]["OTHER EXCEPTION"] += 1
            bad.append((name, data, traceback.format_exc()))
    dt = time.perf_counter() - t0
    print(f"{args.cases} cases in {dt:.1f} s")
    print("| target | read | refused (popup error) | other exception |")
    print("|---|---:|---:|---:|")
    for name in seeds:
        c = outcomes[name]
        print(f"| {name} | {c['read']} | {c['refused (popup error)']} | {c['OTHER EXCEPTION']} |")
    for name, data, tb in bad[:3]:
        print(f"\n{name}: {len(data)} bytes\n{tb}", file=sys.stderr)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
