"""The compiled form of the field's kernels, built once per process on import (which imports numba).

Importing it is the lock: a second thread that imports it while the first builds waits for the first
(Python's per-module import lock), so the dispatchers exist once.  services/planner/kernels.py chooses.
"""

from __future__ import annotations

from services.planner import _kernels
from services.planner._jit import compile_module

#: numba dispatchers, one per kernel and helper of ``_kernels`` (compiled or cache-loaded on first call)
K = compile_module(_kernels)
