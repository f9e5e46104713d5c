"""The repository documents its own model and its public names.

- No tracked text file points outside the repository: the model is ``docs/MODEL.md`` and is
  cited as "MODEL.md section N" (issue 11, item 2).
- Every such citation names a section that ``docs/MODEL.md`` has, and the README's first
  paragraph points at it.
- Public functions, classes and methods of ``engine`` have docstrings (at least 70 %).

Each checker is a plain function over text, tested here on a small planted bad case as well as
on the repository, so that a checker that could not fail would be caught.
"""

from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "docs" / "MODEL.md"

# Spelled in pieces so that this file does not match itself.
SPEC = "SPEC"
OUTSIDE_REFERENCES = ("../" + "shared", SPEC + ".md", SPEC + " section")
MODEL_MD = "MODEL" + ".md"

MODEL_SECTIONS = 11
DOCSTRING_TARGETS = {"engine": 0.70}  # package -> least share of public names with a docstring
DOCSTRING_PACKAGES = ("engine", "app")


# --- checkers --------------------------------------------------------------------------------

_DOC_NAME = re.compile(r"(?<![\w/.-])[\w-]+\.md\b", re.IGNORECASE)


def _repository_documents() -> set[str]:
    """The names (lower case) of the Markdown files the repository tracks, anywhere in it."""
    out = subprocess.run(["git", "ls-files", "*.md"], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout
    return {Path(line).name.lower() for line in out.splitlines()}


def outside_references(text: str, documents: set[str] | None = None) -> list[str]:
    """The lines of ``text`` that point at the model spec outside the repository, or name a
    Markdown document the repository does not have (``documents``: its tracked ones)."""
    needles = [n.lower() for n in OUTSIDE_REFERENCES]
    documents = _repository_documents() if documents is None else documents
    return [line.strip() for line in text.splitlines()
            if any(n in line.lower() for n in needles)
            or any(m.lower() not in documents for m in _DOC_NAME.findall(line))]


_HEADING = re.compile(r"^#{2,3}[ \t]+(\d+(?:\.\d+)*)\.?[ \t]+\S", re.MULTILINE)
_NUMBER = r"\d+(?:\.\d+)*"
_CITATION = re.compile(
    rf"MODEL\.md\s+sections?\s+({_NUMBER}(?:\s*(?:-|,|and|or)\s*{_NUMBER})*)")
_BARE_NUMBER = re.compile(rf"MODEL\.md\s+({_NUMBER})\b")


def model_sections(model_text: str) -> list[str]:
    """Section numbers of ``## N. Title`` / ``### N.M Title`` headings, in order."""
    return _HEADING.findall(model_text)


def top_level_sections(model_text: str) -> list[int]:
    """The numbers of the ``## N. Title`` headings, in order."""
    return [int(n) for n in re.findall(r"^##[ \t]+(\d+)\.[ \t]+\S", model_text, re.MULTILINE)]


def cited_sections(text: str) -> list[str]:
    """Every section number cited as "MODEL.md section N" (or "sections N, M", "N-M")."""
    out = []
    for m in _CITATION.finditer(text):
        for part in re.split(r"\s*(?:,|and|or)\s*", m.group(1)):
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-"))
                out += [str(k) for k in range(lo, hi + 1)]
            else:
                out.append(part.strip())
    return out


def bad_citations(text: str, sections) -> list[str]:
    """Citations of ``text`` that name no section in ``sections``.

    Also every citation of the form "MODEL.md N", without the word section.
    """
    known = set(sections)
    bad = [f"section {n}" for n in cited_sections(text) if n not in known]
    bad += [f"'MODEL.md {n}' (say 'MODEL.md section {n}')"
            for n in _BARE_NUMBER.findall(text)]
    return bad


def first_paragraph(markdown: str) -> str:
    """The first block of text after the title that is not a heading."""
    blocks = [b.strip() for b in re.split(r"\n[ \t]*\n", markdown) if b.strip()]
    for b in blocks:
        if not b.startswith("#"):
            return b
    return ""


def public_docstrings(source: str) -> tuple[int, int, list[str]]:
    """(public names with a docstring, public names, names without one) of a module's source.

    Public: module-level functions and classes, and the methods (properties included) and
    nested classes of public classes, whose names do not start with an underscore.
    """
    documented, total, missing = 0, 0, []

    def visit(body, prefix: str) -> None:
        nonlocal documented, total
        for node in body:
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            if node.name.startswith("_"):
                continue
            total += 1
            if ast.get_docstring(node):
                documented += 1
            else:
                missing.append(prefix + node.name)
            if isinstance(node, ast.ClassDef):
                visit(node.body, f"{prefix}{node.name}.")

    visit(ast.parse(source).body, "")
    return documented, total, missing


def package_docstrings(package: Path) -> tuple[int, int, list[str]]:
    """``public_docstrings`` summed over the public modules of a package and its sub-packages.

    Public modules: file names that do not start with an underscore.
    """
    documented, total, missing = 0, 0, []
    for path in sorted(package.rglob("*.py")):
        if path.name.startswith("_"):
            continue
        d, t, m = public_docstrings(path.read_text(encoding="utf-8"))
        documented += d
        total += t
        rel = path.relative_to(package.parent).with_suffix("")
        missing += [f"{'.'.join(rel.parts)}.{name}" for name in m]
    return documented, total, missing


# --- the checkers catch planted cases --------------------------------------------------------

def test_outside_references_are_caught():
    planted = ("see " + OUTSIDE_REFERENCES[0] + "/" + SPEC + ".md\n"
               "fine line\n"
               "(" + SPEC + " section 4)\n"
               "lower case: spec" + ".md\n")
    assert outside_references(planted) == [
        "see " + OUTSIDE_REFERENCES[0] + "/" + SPEC + ".md", "(" + SPEC + " section 4)",
        "lower case: spec" + ".md"]
    assert outside_references("MODEL.md section 4; class MazeSpec; spec-1") == []
    # any Markdown document the repository does not have is outside it
    other = "(house " + "STYLE" + ".md: layering)"
    assert outside_references("\n".join([other, "summary.md, docs/MODEL.md"])) == [other]


def test_citations_are_parsed_and_bad_ones_caught():
    sections = model_sections("# T\n\n## 1. Maze\n\n## 2. Robot\n\n### 2.1 Sensors\n\n"
                              "## 3. Networks (paper Eqs. 1-3)\n")
    assert sections == ["1", "2", "2.1", "3"]
    # The planted citations are spelled with a placeholder, so that this file itself cites
    # only sections that exist.
    text = ("(@ section 2) (@ sections 1, 3) (@ sections 1-3)\n"
            "@\n  section 2.1, and (@ sections 2 and 3)").replace("@", MODEL_MD)
    assert cited_sections(text) == ["2", "1", "3", "1", "2", "3", "2.1", "2", "3"]
    assert bad_citations(text, sections) == []
    assert bad_citations(f"({MODEL_MD} section 12)", sections) == ["section 12"]
    assert bad_citations(f"({MODEL_MD} sections 2-4)", sections) == ["section 4"]
    assert bad_citations(f"({MODEL_MD} section 2.2)", sections) == ["section 2.2"]
    assert len(bad_citations(f"statistics ({MODEL_MD} 5, 6)", sections)) == 1


def test_first_paragraph_is_found():
    text = "# title\n\nFirst paragraph,\non two lines.\n\n## Next\n\nSecond.\n"
    assert first_paragraph(text) == "First paragraph,\non two lines."
    assert first_paragraph("# only a title\n") == ""


def test_docstring_counter_counts_public_names_only():
    source = '''
def documented():
    """Yes."""

def bare():
    pass

def _private():
    pass

class Public:
    """A class."""

    def method(self):
        pass

    @property
    def prop(self):
        """A property."""

    def _helper(self):
        pass

    def __init__(self):
        pass

class _Private:
    def method(self):
        pass
'''
    documented, total, missing = public_docstrings(source)
    assert (documented, total) == (3, 5)
    assert missing == ["bare", "Public.method"]


# --- the repository ----------------------------------------------------------------------

def tracked_text_files() -> list[Path]:
    """Every file git tracks outside ``genomes/`` that is UTF-8 text (no NUL byte)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True,
                             capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    files = []
    for name in out.decode().split("\0"):
        if not name or name.startswith("genomes/"):
            continue
        path = ROOT / name
        if not path.is_file():
            continue  # deleted in the working tree
        data = path.read_bytes()
        if b"\0" in data:
            continue
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            continue
        files.append(path)
    return files


def test_nothing_points_outside_the_repository():
    files = tracked_text_files()
    assert any(p.name == "README.md" for p in files) and len(files) > 20
    documents = _repository_documents()
    bad = {str(p.relative_to(ROOT)): lines for p in files
           if (lines := outside_references(p.read_text(encoding="utf-8"), documents))}
    assert not bad, f"cite docs/MODEL.md instead: {bad}"


def test_model_has_the_numbered_sections():
    text = MODEL.read_text(encoding="utf-8")
    assert top_level_sections(text) == list(range(1, MODEL_SECTIONS + 1))


def test_every_citation_names_a_section_of_the_model():
    sections = model_sections(MODEL.read_text(encoding="utf-8"))
    cited, bad = 0, {}
    for p in tracked_text_files():
        text = p.read_text(encoding="utf-8")
        cited += len(cited_sections(text))
        if problems := bad_citations(text, sections):
            bad[str(p.relative_to(ROOT))] = problems
    assert cited >= 20  # code, README and docs do cite it
    assert not bad, f"citations of sections docs/MODEL.md does not have: {bad}"


def marked_block(text: str, name: str) -> str:
    """The text between the lines ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``."""
    m = re.search(rf"^<!-- {re.escape(name)}:begin -->\n(.*?)^<!-- {re.escape(name)}:end -->$",
                  text, re.MULTILINE | re.DOTALL)
    if m is None:
        raise AssertionError(f"no block {name!r} between its two marker lines")
    return m.group(1)


def test_marked_block_is_found():
    text = "a\n<!-- t:begin -->\n| x |\n<!-- t:end -->\nb\n"
    assert marked_block(text, "t") == "| x |\n"
    with pytest.raises(AssertionError):
        marked_block("<!-- t:begin -->\nno end\n", "t")


def test_the_model_holds_the_conditions_table_of_the_code():
    from engine.conditions import CONDITION_TABLE, conditions_markdown

    text = MODEL.read_text(encoding="utf-8")
    assert marked_block(text, "conditions-table") == conditions_markdown()
    sections = set(model_sections(text))
    assert {f.section for f in CONDITION_TABLE} <= sections


def test_readme_first_paragraph_points_at_the_model():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/MODEL.md" in first_paragraph(readme)


def test_public_docstrings(capsys):
    figures = {package: package_docstrings(ROOT / package) for package in DOCSTRING_PACKAGES}
    with capsys.disabled():
        for package, (documented, total, _) in figures.items():
            print(f"\npublic docstrings, {package}: {documented} of {total} "
                  f"({100 * documented / max(total, 1):.0f} %)")
    for package, target in DOCSTRING_TARGETS.items():
        documented, total, missing = figures[package]
        assert total > 0
        share = documented / total
        assert share >= target, (f"{package}: {100 * share:.0f} % of public names have a "
                                 f"docstring, below {100 * target:.0f} %; missing: {missing}")
