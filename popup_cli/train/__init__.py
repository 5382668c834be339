"""Training the plane-aware network (needs the ``train`` extra: PyTorch).

:mod:`net` the RectNet-style two-branch network, :mod:`loss` the paper's
plane-aware loss and the OmniDepth baseline, :mod:`data` bundles as training
samples with sphere-respecting augmentation, :mod:`loop` the training run,
:mod:`export` the ONNX export with popup's contract in its metadata.
"""


def require_torch():
    """Import torch or raise popup's clear error about the missing extra."""
    try:
        import torch
    except ImportError:
        from popup_cli.errors import MissingDependencyError
        raise MissingDependencyError(
            "training needs PyTorch: pip install torch==2.13.0 (CPU) and "
            "pip install 'popup-cli[train]'") from None
    return torch
