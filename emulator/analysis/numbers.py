"""Numbers as the reports print them."""

from __future__ import annotations

import math
from typing import Any


def sig(v: Any, digits: int = 4) -> str:
    """A number with ``digits`` significant digits (–: none or not finite); a string as it is."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, str):
        return v
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"
