"""popup fit: one plane per segment, and the popped-up depth."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from popup_cli.commands.options import Debug, Input, MinArea, Output, Seed
from popup_cli.commands.runner import check_option, say, stage
from popup_cli.constants import MIN_AREA, MIN_INLIER_FRACTION, RANSAC_THRESHOLD

# the defaults of popup_cli.fit.FIT_DEFAULTS (not imported: `popup --help` stays light;
# tests/test_prior.py checks that they agree)
DEFAULTS = {"method": "ransac", "threshold": RANSAC_THRESHOLD, "iterations": 200,
            "min_inlier_fraction": MIN_INLIER_FRACTION, "split": True, "min_area": MIN_AREA,
            "refine_normal": False, "normal_from": "inliers"}


def fit(
    input: Input = "-",
    output: Output = None,
    method: Annotated[str, typer.Option(
        "--method", help="ransac: median normal + 1-parameter RANSAC on d (the paper's); "
                         "open3d: Open3D's 3-point segment_plane.")] = DEFAULTS["method"],
    threshold: Annotated[float, typer.Option(
        "--threshold", help="Inlier tolerance on |n·X + d|, relative to d.")]
    = DEFAULTS["threshold"],
    iterations: Annotated[int, typer.Option(
        "--iterations", help="RANSAC hypotheses per plane.", min=1)] = DEFAULTS["iterations"],
    min_inlier_fraction: Annotated[float, typer.Option(
        "--min-inlier-fraction", help="Segments whose plane explains less are split.")]
    = DEFAULTS["min_inlier_fraction"],
    no_split: Annotated[bool, typer.Option(
        "--no-split", help="One plane per segment, never split (the paper's).")] = False,
    min_area: MinArea = DEFAULTS["min_area"],
    refine_normal: Annotated[bool, typer.Option(
        "--refine-normal", help="Refine each plane's normal by total least squares on its "
                                "inlier points (default: the median normal, as the paper).")]
    = DEFAULTS["refine_normal"],
    normal_from: Annotated[str, typer.Option(
        "--normal-from", help="inliers: each plane's normal is the mean normal of all its "
                              "inlier pixels; sample: the median normal of the RANSAC's "
                              "sample (the paper's median normal, popup's earlier "
                              "default).")] = DEFAULTS["normal_from"],
    camera_height: Annotated[Optional[float], typer.Option(
        "--camera-height", help="Rescale the scene so the floor is this many metres "
                                "below the camera.", show_default=False)] = None,
    prior: Annotated[str, typer.Option(
        "--prior", help="Plane priors in the aligned frame: none (as fitted), gravity "
                        "(near-level planes level, near-vertical vertical), atlanta (walls "
                        "also share a few directions), manhattan (walls along x or z).")]
    = "gravity",
    seed: Seed = 0,
    debug: Debug = False,
):
    """Fit planes to segments and pop pixels onto them.

    Needs 'depth', 'normals' and 'labels'; writes 'planes', 'plane_depth',
    updated 'labels' (split or dropped segments) and per-plane statistics in meta.

    Example: popup fit segmented.npz -o fitted.npz --camera-height 1.6
    """
    from popup_cli.bundle import read_bundle, write_bundle
    from popup_cli.fileio import check_binary_target
    from popup_cli.fit import fit_bundle

    with stage("fit", debug):
        check_option("--threshold", threshold, low=0, high=1, low_open=True, high_open=True)
        check_option("--min-inlier-fraction", min_inlier_fraction, low=0, high=1)
        check_option("--iterations", iterations, low=1, high=100000)
        check_option("--camera-height", camera_height, low=0, low_open=True, high=1000)
        check_binary_target(output)
        bundle = read_bundle(input)
        res = fit_bundle(bundle, method=method, threshold=threshold, iterations=iterations,
                         min_inlier_fraction=min_inlier_fraction, split=not no_split,
                         min_area=min_area, refine_normal=refine_normal,
                         normal_from=normal_from,
                         camera_height=camera_height, rng=seed, prior=prior)
        scale_note = ""
        if camera_height is not None:
            scale_note = (f", scaled ×{bundle.meta['scale']['factor']:.3f} to a "
                          f"{camera_height} m camera height")
        write_bundle(bundle, output)
        say("fit", f"{res.info['n_planes']} planes from {res.info['n_segments']} segments "
                   f"({res.info['n_split']} split off); kept measured depth at "
                   f"{res.info['n_grazing']} grazing and {res.info['n_jump']} jump "
                   f"pixels{scale_note}")
