"""The compiled forms of the kernels' bit helpers (``_jit.twin``): numba intrinsics, one instruction each
(``lzcnt`` / ``tzcnt``) where the plain forms in ``services.planner._kernels`` take a dozen.  Imported only
when the compiled form is built (it imports numba); docs/planner.md, "The search's queue".  numba's cache
of a kernel is keyed on ``_kernels.py``'s source alone: a change here needs that cache cleared."""

from __future__ import annotations

from numba.cpython.unsafe.numbers import leading_zeros, trailing_zeros


def bitlen(x):  # type: ignore[no-untyped-def]
    """Number of significant bits of an integer 0 <= x < 2**63 (0 for 0)."""
    return 64 - leading_zeros(x)


def lowbit(b):  # type: ignore[no-untyped-def]
    """Index of the single set bit of a power of two 0 < b < 2**32."""
    return trailing_zeros(b)
