"""SAPIEN 3 backend: importing this package registers ``SapienBackend`` as ``"sapien"``.

The only package of the project that imports sapien.
"""

import warnings

# Physics needs no rendering device; SAPIEN still looks for a system Vulkan loader at import
# and warns when there is none (headless CPU machines). The warning is noise here.
with warnings.catch_warnings():
    warnings.filterwarnings(
        "ignore", message="Failed to find system libvulkan", category=UserWarning
    )
    import sapien  # noqa: F401

from .backend import SapienBackend

__all__ = ["SapienBackend"]
