"""popup predict's views (popup_cli.predict.run_views): the network's outputs averaged
over ways of seeing one panorama that show the same room exactly."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import run_popup


@pytest.fixture(scope="module")
def shipped():
    from popup_cli.predict import load_model
    from popup_cli.synth import synth_scene
    img = synth_scene(11, 0, size=(128, 256))["rgb"]
    return load_model(), np.ascontiguousarray(img)


def _mirrored(out):
    """Outputs of the mirrored panorama: the columns reversed, normals' x negated."""
    n = out["normals"][:, ::-1] * np.array([-1.0, 1.0, 1.0])
    return {"depth": out["depth"][:, ::-1], "boundary": out["boundary"][:, ::-1],
            "normals": n, "layout": out["layout"][:, ::-1]}


def _turned(out):
    """Outputs of the panorama turned half round (columns rolled by W/2)."""
    w = out["depth"].shape[1]
    roll = lambda a: np.roll(a, w // 2, axis=1)  # noqa: E731
    return {"depth": roll(out["depth"]), "boundary": roll(out["boundary"]),
            "normals": roll(out["normals"]) * np.array([-1.0, 1.0, -1.0]),
            "layout": roll(out["layout"])}


@pytest.mark.parametrize("views", [2, 4])
def test_views_average_is_exactly_equivariant(shipped, views):
    """The mean over the panorama and its mirror gives the mirror's outputs mirrored,
    exactly (to float rounding); with the half turns too, turning gives them turned. A
    wrong sign or column order in putting a view back breaks this."""
    from popup_cli.predict import run_views
    model, img = shipped
    base = run_views(model, img, views)
    transforms = [(img[:, ::-1], _mirrored)]
    if views == 4:
        transforms.append((np.roll(img, img.shape[1] // 2, axis=1), _turned))
    for other, expect in transforms:
        got, want = run_views(model, np.ascontiguousarray(other), views), expect(base)
        for key in ("depth", "boundary", "normals", "layout"):
            np.testing.assert_allclose(got[key], want[key], atol=2e-5, err_msg=key)
    one = run_views(model, img, 1)  # one view is not: the network itself is not
    assert np.abs(run_views(model, np.ascontiguousarray(img[:, ::-1]), 1)["depth"]
                  - _mirrored(one)["depth"]).max() > 1e-3
    np.testing.assert_allclose(np.linalg.norm(base["normals"], axis=-1), 1, atol=1e-5)


def test_views_option(tmp_path):
    import cv2
    from popup_cli.bundle import bundle_from_bytes
    from popup_cli.synth import synth_scene
    cv2.imwrite(str(tmp_path / "p.png"), synth_scene(11, 0, size=(128, 256))["rgb"][..., ::-1])
    b = bundle_from_bytes(run_popup("predict", tmp_path / "p.png", "--views", "4",
                                    check=0).stdout)
    assert b.meta["model"]["views"] == 4 and b.meta["stages"][-1]["params"]["views"] == 4
    bad = run_popup("predict", tmp_path / "p.png", "--views", "3")
    assert bad.returncode == 2 and bad.stderr.strip() == \
        "popup predict: error: --views must be 1, 2 or 4, got 3"
    bad = run_popup("run", tmp_path, "-o", tmp_path / "out", "--views", "0")
    assert bad.returncode == 2 and bad.stderr.strip() == \
        "popup run: error: --views must be 1, 2 or 4, got 0"
