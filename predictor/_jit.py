"""The one way ``predictor`` compiles kernels: numba's ``njit`` with an on-disk cache.

Kernels are plain Python functions over numpy arrays and scalars, compiled to machine
code on first call with ``cache=True`` (the compiled code is stored beside the module in
``__pycache__`` and reused by later processes, so only the first run on a machine pays
the compile time; ``scripts/bench_stack.py`` reports it). There is one implementation of
each kernel, no pure-Python fallback copy.

A kernel calls compiled helpers of its own module only: numba's cache checks the source of
the module a kernel lives in, so a cached kernel would keep an old copy of a helper that
changed in another module.

:func:`njit` keeps the decorated function's type for mypy (numba ships no type hints).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def njit(func: F) -> F:
    """Compile ``func`` with ``numba.njit(cache=True, fastmath=False)``."""
    return cast(F, numba.njit(cache=True, fastmath=False, nogil=True)(func))
