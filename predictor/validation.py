"""Checks shared by the frozen parameter dataclasses of ``predictor``."""

from __future__ import annotations

import math


def require_positive(owner: object, *names: str) -> None:
    """Raise ValueError naming ``Class.field`` unless each field is a finite number > 0."""
    for name in names:
        value = getattr(owner, name)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not (ok and math.isfinite(value) and value > 0):
            raise ValueError(
                f"{type(owner).__name__}.{name} must be a positive number, got {value!r}"
            )
