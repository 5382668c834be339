"""The package as a user installs it: a wheel built from the source, installed into
a fresh virtual environment away from the source tree, predicts with the model it
carries (no editable install, no `models/` folder beside it)."""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT


def _copy_source(dst):
    # the source tree as a clone has it: not the local training data and runs (GBs)
    ignore = shutil.ignore_patterns(".git", ".venv", "venv", "node_modules", "build", "dist",
                                    "*.egg-info", "__pycache__", "out", ".pytest_cache",
                                    "data", "runs")
    shutil.copytree(ROOT, dst, ignore=ignore)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    src = tmp_path_factory.mktemp("src") / "popup"
    _copy_source(src)
    dist = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps",
                           "--no-build-isolation", "-q", "-w", str(dist)],
                          capture_output=True, text=True)
    if proc.returncode != 0 and "setuptools" in proc.stderr and "No module" in proc.stderr:
        pytest.skip("setuptools is not installed: cannot build the wheel offline")
    assert proc.returncode == 0, proc.stderr
    (whl,) = dist.glob("popup_cli-*.whl")
    return whl


def test_wheel_carries_the_model(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "popup_cli/models/popup-small.onnx" in names
    assert not any(n.startswith("models/") for n in names)  # nothing outside the package


def test_wheel_alone_predicts(wheel, tmp_path):
    """Install the wheel into a fresh venv (its dependencies borrowed from this
    environment's site-packages, read as a plain path so the editable install of
    the source tree is not seen) and predict the example from another folder."""
    env_dir = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    py = env_dir / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                              "['purelib'])"], capture_output=True, text=True, check=True)
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    Path(purelib.stdout.strip(), "borrowed-deps.pth").write_text("\n".join(deps) + "\n")
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                           "--no-deps", "--no-index", str(wheel)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    work = tmp_path / "elsewhere"
    work.mkdir()
    shutil.copy(ROOT / "examples" / "room.png", work / "room.png")
    env = {k: v for k, v in os.environ.items() if k not in ("POPUP_MODEL", "PYTHONPATH")}
    where = subprocess.run([str(py), "-c", "import popup_cli; print(popup_cli.__file__)"],
                           capture_output=True, text=True, cwd=work, env=env, check=True)
    assert str(env_dir) in where.stdout, where.stdout  # the wheel's copy, not the source
    popup = env_dir / "bin" / "popup"
    proc = subprocess.run([str(popup), "predict", "room.png", "-o", "room.npz"],
                          capture_output=True, text=True, cwd=work, env=env)
    assert proc.returncode == 0, proc.stderr
    with np.load(work / "room.npz", allow_pickle=False) as z:
        assert z["depth"].shape == (256, 512) and (z["depth"] > 0).all()
        assert "popup-small" in str(z["meta"])
