"""popup: piecewise-planar 3D models from one indoor 360° panorama.

The package is a set of library functions on NumPy arrays and a thin
command-line layer (``popup_cli.cli``) over them. The frame, units and the scene
bundle follow ``DESIGN.md``: equirectangular images, y-up right-handed camera
frame, depth as range along the ray in metres.

The stages are importable from here (lazily: importing ``popup_cli`` loads no
numerical library until a name is used)::

    from popup_cli import read_bundle, segment_bundle, fit_bundle, layout_bundle
"""

__version__ = "0.1.0"

# public name -> module that defines it
_API = {
    "Bundle": "bundle", "read_bundle": "bundle", "write_bundle": "bundle",
    "bundle_from_bytes": "bundle", "bundle_to_bytes": "bundle",
    "read_image_rgb": "maps",
    "align_panorama": "align", "find_alignment": "align", "align_bundle": "align",
    "rotate_equirect": "align",
    "predict_bundle": "predict", "load_model": "predict",
    # derive: popup_cli.derive.derive (the module shares the name, so it is not here)
    "derive_bundle": "derive",
    "segment_planes": "segment", "segment_bundle": "segment",
    "fit_planes": "fit", "fit_bundle": "fit", "snap_planes": "fit",
    "layout_bundle": "layout", "room_layout": "layout", "plan_svg": "layout",
    "plan_png": "layout", "shell_mesh": "layout",
    "build_mesh": "mesh", "mesh_bundle": "mesh", "export_glb": "mesh", "export_ply": "mesh", "export_obj": "mesh",
    "with_texture_coords": "mesh", "texture_jpeg": "mesh",
    "analytic_room": "analytic", "add_noise": "analytic", "add_network_errors": "analytic",
    "synth_scene": "synth",
}
__all__ = sorted(_API)


def __getattr__(name):
    if name in _API:
        import importlib
        value = getattr(importlib.import_module(f"popup_cli.{_API[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'popup_cli' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
