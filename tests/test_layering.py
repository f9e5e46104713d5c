"""The engine never loads the web stack (STYLE.md: layering)."""

import json
import subprocess
import sys


def test_import_engine_loads_no_web_stack(root):
    code = ("import sys, json, engine, engine.trial, engine.evaluate, engine.genome_file;"
            "print(json.dumps([m for m in ('fastapi', 'viser', 'plotly', 'uvicorn', 'starlette')"
            " if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
