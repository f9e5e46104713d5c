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

#: For the per-step leaf kernels, which never allocate and only borrow the arrays they are
#: given: compiled without numba's reference counting. With it, a call to ``sense``,
#: ``robot_step`` or ``motor_noise`` increments and decrements the refcount of each array
#: argument (numba's pruning pass cannot remove them there): ~19 atomic increments and as many
#: decrements per control step, on refcounts that every thread shares (walls, culling grid,
#: goals, ...). That was ~17 % of a step on one thread (384 -> 321 ns of CPU per step) and made
#: two threads contend for the same cache lines. ``_nrt`` is numba's own, underscored, option
#: for this; results are bit-identical either way (tests/test_kernels.py).
njit_leaf = numba.njit(_nrt=False, **JIT_FLAGS)
