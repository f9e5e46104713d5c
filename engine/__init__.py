"""ctrnn-lab engine: the model of Paine & Tani (2005) as numpy + numba kernels.

Maze, Khepera II robot, the bottleneck and fully connected CTRNNs, the genome, trials,
population evaluation, fitness, the GA and the analyses. This package never imports the app's
web stack (fastapi, viser, plotly): ``tests/test_layering.py`` checks it.
"""

from __future__ import annotations

import os as _os
from importlib import metadata as _metadata


def _default_cache_dir() -> None:
    # numba caches next to the source by default; where the package folder is read-only
    # (a system install) use a per-user cache instead.
    if "NUMBA_CACHE_DIR" in _os.environ:
        return
    here = _os.path.dirname(_os.path.abspath(__file__))
    if not _os.access(here, _os.W_OK):
        _os.environ["NUMBA_CACHE_DIR"] = _os.path.join(
            _os.path.expanduser("~"), ".cache", "ctrnn-lab", "numba")


_default_cache_dir()

from .conditions import ConditionError, Conditions  # noqa: E402
from .constants import MODEL_VERSION  # noqa: E402

try:  # the one copy of the version is pyproject.toml's, read from the installed metadata
    __version__ = _metadata.version("ctrnn-lab")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "(not installed)"
__all__ = ["Conditions", "ConditionError", "MODEL_VERSION", "__version__"]
