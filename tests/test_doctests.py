"""The runnable examples in the public functions' docstrings (numpydoc Examples)."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["popup_cli.segment", "popup_cli.fit", "popup_cli.mesh", "popup_cli.align",
           "popup_cli.layout", "popup_cli.derive", "popup_cli.bundle", "popup_cli.sphere",
           "popup_cli.polygon", "popup_cli.commands.run", "popup_cli.predict"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0
    assert res.attempted > 0  # every listed module has examples


def test_at_least_ten_examples():
    finder = doctest.DocTestFinder()
    n = sum(1 for name in MODULES for t in finder.find(importlib.import_module(name))
            if t.examples)
    assert n >= 10


def test_top_level_api_is_lazy_and_complete():
    import subprocess
    import sys
    code = ("import sys, popup_cli; assert 'numpy' not in sys.modules; "
            "from popup_cli import read_bundle, segment_planes, fit_planes, build_mesh, "
            "align_panorama, layout_bundle, export_glb; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    import popup_cli
    for name in popup_cli.__all__:
        assert callable(getattr(popup_cli, name)) or name == "__version__", name
