"""The one exception type for a user's mistake (bad file, prim, attribute or flag)."""

from __future__ import annotations

import re


class UsdClothError(Exception):
    """A problem with the user's input, reported as one line and a non-zero exit.

    ``where`` names the file, prim and attribute (as far as known); the message
    says what is wrong and, where it helps, what to do.
    """

    def __init__(self, message: str, *, file: str | None = None, prim: str | None = None,
                 attribute: str | None = None):
        self.message = message
        self.file = file
        self.prim = prim
        self.attribute = attribute
        super().__init__(str(self))

    @property
    def where(self) -> str:
        place = ""
        if self.prim:
            place = f"<{self.prim}>"
            if self.attribute:
                place += f".{self.attribute}"
        elif self.attribute:
            place = self.attribute
        return ": ".join(part for part in (self.file, place) if part)

    def __str__(self) -> str:
        return f"{self.where}: {self.message}" if self.where else self.message


BLOW_UP_DISTANCE = 1e5  # [m] a point this far from the origin has left any scene


def blow_up_error(stage_path: str, frame: int, prim: str) -> UsdClothError:
    """The one line for a run stopped at ``frame`` by NaN, infinite or runaway points of ``prim``."""
    return UsdClothError(f"simulation blew up at frame {frame} (NaN, infinite or runaway points); "
                         "try more substeps or larger compliance", file=stage_path, prim=prim)


_TF_ERROR = re.compile(r"Error in '[^']*' at line \d+ in file [^:]* : '(.*?)'\s*(?=\n\s*Error in |\Z)", re.S)
_USD_NAMESPACE = re.compile(r"pxrInternal_v\w+?__pxrReserved__::")


def tf_error_detail(exc: Exception) -> str:
    """The first (root-cause) message of a USD ``Tf.ErrorException`` on one line, without
    USD's source file and namespace: ``"/a.usda:4:1: parse error ..."`` rather than
    the last, outermost ``"Failed to open layer"``. Other text is kept as its last line."""
    text = str(exc).strip()
    messages = _TF_ERROR.findall(text)
    detail = messages[0] if messages else (text.splitlines()[-1] if text else "unknown error")
    return " ".join(_USD_NAMESPACE.sub("", detail).split())
