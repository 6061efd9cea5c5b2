"""Build the Blender extension zip: ``python plugins/blender/build_extension.py [OUT.zip]``.

Install it in Blender (4.2+) with Edit > Preferences > Get Extensions > Install from Disk,
then set the usdcloth executable in the add-on's preferences.
"""

import sys
import zipfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parent / "usdcloth_blender"


def build(out: Path) -> Path:
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(SOURCE.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                archive.write(path, path.relative_to(SOURCE))
    return out


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("usdcloth_blender-0.1.0.zip")
    print(build(target))
