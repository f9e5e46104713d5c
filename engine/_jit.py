"""The one place that sets the JIT flags of every kernel.

``cache=True`` so later processes load compiled code from numba's cache; ``nogil=True`` so
long kernels run from threads (the lab's worker) do not hold the GIL. No fastmath: kernels
must equal their plain-Python versions and be identical on any thread count.
"""

from __future__ import annotations

import numba

JIT_FLAGS = dict(cache=True, nogil=True, error_model="numpy")

njit = numba.njit(**JIT_FLAGS)
njit_parallel = numba.njit(parallel=True, **JIT_FLAGS)
