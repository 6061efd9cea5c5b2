"""usdcloth: XPBD cloth simulation for USD stages, on the GPU or CPU through NVIDIA Warp.

Importing the package registers the cloth schema (ClothAPI, ClothColliderAPI,
ClothSceneAPI) with USD, so import it before opening any stage.
"""

from ._plugin import plugin_dir, register_schema

register_schema()

__version__ = "0.1.0"

__all__ = ["plugin_dir", "register_schema", "__version__"]
