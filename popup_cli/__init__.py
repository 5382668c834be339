"""popup: piecewise-planar 3D models from one indoor 360° panorama.

The package is a set of library functions on NumPy arrays (``popup_cli.sphere``,
``popup_cli.segment``, ``popup_cli.fit``, ...) and a thin command-line layer
(``popup_cli.cli``) over them. The frame, units and the scene bundle follow
``DESIGN.md``: equirectangular images, y-up right-handed camera frame, depth as
range along the ray in metres.
"""

__version__ = "0.1.0"
