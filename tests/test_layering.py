"""The engine is the model and nothing else (layering).

It never loads the web stack, pymunk (the benchmark's reference, in ``app.bench``) or an
executor, and starts no process: the command line picks executors and passes them in. Two ways
of looking: a fresh process imports every engine module and lists what got loaded (numba itself
loads ``subprocess``, so that one is looked for in the source instead), and every import
statement in engine/ (function-level ones included) is read from the source.
"""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ENGINE = Path(__file__).resolve().parent.parent / "engine"
WEB_STACK = ("fastapi", "viser", "plotly", "uvicorn", "starlette")
EXECUTORS = ("dask", "distributed", "concurrent.futures", "multiprocessing")
# os functions that start or replace a process
PROCESS_CALLS = {"system", "popen", "fork", "forkpty", "posix_spawn", "posix_spawnp",
                 *(f"exec{s}" for s in ("l", "le", "lp", "lpe", "v", "ve", "vp", "vpe")),
                 *(f"spawn{s}" for s in ("l", "le", "lp", "lpe", "v", "ve", "vp", "vpe"))}

_LOADED = """
import importlib, json, pkgutil, sys
import engine
for info in pkgutil.walk_packages(engine.__path__, "engine."):
    importlib.import_module(info.name)
names = {names!r}
print(json.dumps([m for m in names if m in sys.modules]))
"""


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


def _loaded_by_every_engine_module(root, names) -> list[str]:
    out = subprocess.run([sys.executable, "-c", _LOADED.format(names=tuple(names))], cwd=root,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _engine_imports() -> dict[str, set[str]]:
    """Module file -> every module name its import statements name (at any depth)."""
    found = {}
    for path in sorted(ENGINE.rglob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module)
                names.update(f"{node.module}.{a.name}" for a in node.names)
        found[str(path.relative_to(ENGINE.parent))] = names
    return found


def _importing(prefixes) -> dict[str, list[str]]:
    hits = {}
    for path, names in _engine_imports().items():
        bad = sorted(n for n in names for p in prefixes if n == p or n.startswith(p + "."))
        if bad:
            hits[path] = bad
    return hits


def test_the_source_scan_sees_function_level_imports():
    assert "numba" in _engine_imports()["engine/_jit.py"]
    assert any("scipy" in n for n in _engine_imports()["engine/study_stats.py"])  # lazy import


def test_every_engine_module_loads_no_web_stack_and_no_pymunk(root):
    assert _loaded_by_every_engine_module(root, (*WEB_STACK, "pymunk")) == []
    # the check can see pymunk: the benchmark's reference, outside the engine, loads it
    code = "import sys, app.bench.reference; print('pymunk' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         check=True, timeout=300)
    assert out.stdout.strip().splitlines()[-1] == "True"


def test_no_engine_module_imports_the_web_stack_pymunk_or_subprocess():
    assert _importing((*WEB_STACK, "pymunk", "subprocess")) == {}


def test_no_engine_module_starts_a_process():
    calls = {}
    for path in sorted(ENGINE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if (isinstance(node, ast.Attribute) and node.attr in PROCESS_CALLS
                    and isinstance(node.value, ast.Name) and node.value.id in ("os", "_os")):
                calls.setdefault(path.name, []).append(f"os.{node.attr} (line {node.lineno})")
    assert calls == {}


def test_no_engine_module_imports_an_executor(root):
    """A study's runs go to a process pool or a Dask cluster that the caller passes in."""
    assert _importing(EXECUTORS) == {}
    assert _loaded_by_every_engine_module(root, EXECUTORS) == []
