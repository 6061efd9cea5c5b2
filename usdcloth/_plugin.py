"""Register the usdcloth USD schema plugin with USD's plugin registry."""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent
# Installed wheels carry the plugin inside the package; a source checkout (or an
# editable install) has it at the repository's plugins/usd.
_CANDIDATES = (_PACKAGE_DIR / "usd_plugin", _PACKAGE_DIR.parent / "plugins" / "usd")


def plugin_dir() -> Path:
    """Return the folder holding ``plugInfo.json`` and ``generatedSchema.usda``."""
    for candidate in _CANDIDATES:
        if (candidate / "plugInfo.json").is_file():
            return candidate
    raise RuntimeError("usdcloth: schema plugin not found (looked in %s)" % ", ".join(map(str, _CANDIDATES)))


def register_schema() -> None:
    """Register the schema plugin; idempotent. Must run before a stage is opened."""
    from pxr import Plug

    Plug.Registry().RegisterPlugins(str(plugin_dir()))
