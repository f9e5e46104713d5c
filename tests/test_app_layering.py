"""The app sits on the engine's public layer: it never imports ``engine.kernels`` and never
reads a running trial's raw arrays (``engine.live`` and ``LiveTrial`` give it a view)."""

import ast
from pathlib import Path

APP = Path(__file__).resolve().parent.parent / "app"
RAW = {"tr_gamma", "tr_act", "tr_inputs", "tr_cmd", "tr_pose", "ist", "fs", "rng",
       "clamp_mask", "clamp_val", "_trial"}


def _sources():
    return {p: ast.parse(p.read_text(), str(p)) for p in sorted(APP.rglob("*.py"))}


def kernel_imports(tree) -> list[str]:
    hits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            hits += [a.name for a in node.names if a.name.startswith("engine.kernels")]
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.startswith("engine.kernels"):
                hits.append(node.module)
            elif node.module == "engine":
                hits += [f"engine.{a.name}" for a in node.names if a.name == "kernels"]
    return hits


def raw_reads(tree) -> list[str]:
    return sorted({n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                   and n.attr in RAW})


def test_the_app_never_imports_the_kernels():
    hits = {str(p.relative_to(APP.parent)): h for p, t in _sources().items()
            if (h := kernel_imports(t))}
    assert hits == {}


def test_the_app_reads_no_raw_trial_arrays():
    hits = {str(p.relative_to(APP.parent)): h for p, t in _sources().items()
            if (h := raw_reads(t))}
    assert hits == {}


def test_the_checks_see_what_they_look_for():
    bad = ast.parse("from engine import kernels as K\nimport engine.kernels\n"
                    "from engine.kernels import sense\nx = t.tr_pose[:3]; y = t.ist[0]")
    assert kernel_imports(bad) == ["engine.kernels", "engine.kernels", "engine.kernels"]
    assert raw_reads(bad) == ["ist", "tr_pose"]
