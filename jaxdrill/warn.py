"""`warn`: a warning that points at the user's line, not at the package's inside (a leaf
module: it imports nothing of jaxdrill)."""

from __future__ import annotations

import os
import sys
import warnings

import equinox

__all__ = ["warn"]

# Frames in these folders (and generated code, "<string>") are the package's inside: the
# equinox ones are a `DrillString(...)` construction's own __init__ machinery.
_INSIDE = (os.path.dirname(os.path.abspath(__file__)), os.path.dirname(os.path.abspath(equinox.__file__)))


def warn(message: str, category: type[Warning]) -> None:
    """`warnings.warn(message, category)` attributed to the first caller outside jaxdrill
    (Python 3.11 has no `skip_file_prefixes`), so the filter's once-per-line rule and the
    shown line are the user's."""
    frame, level = sys._getframe(1), 1
    while frame is not None and (frame.f_code.co_filename.startswith(_INSIDE)
                                 or frame.f_code.co_filename.startswith("<")):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level + 1)
