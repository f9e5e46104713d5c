"""The engine never loads the web stack (STYLE.md: layering)."""

import json
import subprocess
import sys

import pytest


@pytest.mark.parametrize("modules, forbidden", [
    ("engine, engine.trial, engine.evaluate, engine.genome_file, engine.evolution, "
     "engine.experiment", ("fastapi", "viser", "plotly", "uvicorn", "starlette")),
    ("engine.analysis, engine.claims", ("fastapi", "viser", "plotly", "tqdm")),
])
def test_import_engine_loads_no_web_stack(root, modules, forbidden):
    code = (f"import sys, json, {modules};"
            f"print(json.dumps([m for m in {forbidden!r} if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
