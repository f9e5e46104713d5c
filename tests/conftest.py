import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
# and the same for every subprocess a test starts (``sys.executable -m app.cli ...``, ``-c``
# scripts): they import this checkout too, whatever their working folder and whatever else is
# installed (tests/test_install.py checks it)
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture
def screenshot_dir(tmp_path) -> Path:
    """Where the browser tests put the README's screenshots: a temporary folder, so a test run
    leaves the checkout as it was, or the folder CTRNN_LAB_SCREENSHOTS names (``docs`` to
    refresh the README's pictures)."""
    d = os.environ.get("CTRNN_LAB_SCREENSHOTS")
    if not d:
        return tmp_path
    path = Path(d) if Path(d).is_absolute() else ROOT / d
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="module")
def browser():
    """Debian's headless Chromium (tests/lab_browser.py), one per test module."""
    from playwright.sync_api import sync_playwright

    from lab_browser import launch

    with sync_playwright() as p:
        b = launch(p)
        yield b
        b.close()


@pytest.fixture(scope="module")
def champion(root):
    """The shipped bottleneck champion (genomes/bottleneck-best.json): part of the project."""
    from engine.genome_file import load_genome

    path = root / "genomes" / "bottleneck-best.json"
    if not path.exists():
        pytest.fail(f"{path} is missing: the project ships it (ctrnn-lab experiment --ship)")
    return load_genome(path)
