"""Where the lab finds the files it ships: the page with its scripts, and the champions.

In the source tree they stay at the top, ``static/`` and ``genomes/``; ``pyproject.toml`` maps
them into the ``app`` package as the data packages ``app.static`` and ``app.genomes``, so that a
wheel carries them (``genomes/*.json`` only: the replication studies stay in the source tree)
and an editable install (``pip install -e .``) reads the checkout's folders in place. Both are
found through ``importlib.resources``, never from a module's ``__file__``, so an installed
``ctrnn-lab serve`` works from any folder. Each folder holds an ``__init__.py`` for that reason
alone: setuptools' editable install finds a package mapped to another folder only then.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

STATIC_PACKAGE = "app.static"
GENOMES_PACKAGE = "app.genomes"


def _package_folder(package: str) -> Path:
    found = resources.files(package)
    if not isinstance(found, Path):
        # a zipped install: the web server and the genome library need real folders
        raise RuntimeError(f"{package} is not installed as a folder ({found!r}): install "
                           "ctrnn-lab with pip into a normal environment")
    return found


def static_dir() -> Path:
    """The folder of the browser side: ``index.html``, its scripts and style sheet."""
    return _package_folder(STATIC_PACKAGE)


def shipped_genomes_dir() -> Path:
    """The folder of the shipped genome files (read-only for the lab: saved ones go elsewhere)."""
    return _package_folder(GENOMES_PACKAGE)
