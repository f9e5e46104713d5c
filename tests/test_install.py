"""The project as a package: what a wheel carries, and a wheel installed elsewhere serves the lab.

The slow test builds the wheel from a copy of the working tree (as a fresh clone would), removes
the copy, installs the wheel with ``--no-deps`` into a new virtual environment that sees the
system's packages (numba, fastapi, ... come from there), and serves from a folder outside the
checkout: the page, a script and the shipped champions must come from the venv's copy.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

import httpx
import pytest

from lab_server import free_port

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ("bottleneck-best", "full-best")


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _package_folders() -> set[str]:
    """Every package of the source tree (a folder with an ``__init__.py``) under app/, engine/."""
    found = set()
    for top in ("app", "engine"):
        for init in (ROOT / top).rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                found.add(".".join(init.parent.relative_to(ROOT).parts))
    return found


def test_every_package_folder_is_in_the_wheel():
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    mapped = _pyproject()["tool"]["setuptools"]["package-dir"]
    assert mapped == {"app.static": "static", "app.genomes": "genomes"}
    missing = _package_folders() - listed
    assert not missing, (f"add {sorted(missing)} to [tool.setuptools] packages in "
                         "pyproject.toml, or the wheel leaves them out")
    gone = listed - _package_folders() - set(mapped)
    assert not gone, f"pyproject.toml lists packages that are not there: {sorted(gone)}"
    assert {"app.static", "app.genomes"} <= listed


def test_resources_are_the_checkouts_folders():
    from app.resources import shipped_genomes_dir, static_dir

    assert static_dir().resolve() == (ROOT / "static").resolve()
    assert (static_dir() / "index.html").is_file()
    assert shipped_genomes_dir().resolve() == (ROOT / "genomes").resolve()
    assert {f"{n}.json" for n in SHIPPED} <= {p.name for p in shipped_genomes_dir().glob("*.json")}


def test_cli_subprocesses_run_the_checkout(tmp_path):
    """Tests run ``sys.executable -m app.cli`` with the checkout first on the path (conftest.py),
    from any folder: a stale ``ctrnn-lab`` installed elsewhere is never the one tested."""
    code = "import json, app, engine; print(json.dumps([app.__file__, engine.__file__]))"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True, timeout=120)
    for path in json.loads(out.stdout.strip().splitlines()[-1]):
        assert Path(path).resolve().is_relative_to(ROOT), path
    r = subprocess.run([sys.executable, "-m", "app.cli", "--version"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"ctrnn-lab {_pyproject()['project']['version']}"


def test_the_version_is_written_once_in_pyproject():
    import engine

    version = _pyproject()["project"]["version"]
    assert engine.__version__ == version, "pyproject.toml's version changed: pip install -e ."
    copies = [str(p.relative_to(ROOT)) for top in ("app", "engine", "static")
              for p in (ROOT / top).rglob("*") if p.suffix in (".py", ".js", ".html")
              and f'"{version}"' in p.read_text()]
    assert copies == []


def _copy_of_the_working_tree(dest: Path) -> Path:
    """The files a clone of this working tree would hold: tracked and not ignored ones."""
    names = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                           cwd=ROOT, capture_output=True, check=True).stdout.split(b"\0")
    for name in filter(None, names):
        src = ROOT / os.fsdecode(name)
        if src.is_file():  # a tracked file deleted in the working tree is not copied
            (dest / os.fsdecode(name)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / os.fsdecode(name))
    return dest


def _environment_without_the_checkout() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def _wait_until_served(proc: subprocess.Popen, url: str, log: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"serve exited with {proc.returncode}: {log.read_text()[-3000:]}")
        try:
            if httpx.get(f"{url}/api/genomes", timeout=2).is_success:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise AssertionError(f"serve did not answer in {timeout_s} s: {log.read_text()[-3000:]}")


@pytest.mark.slow
def test_a_wheel_installed_elsewhere_serves_the_lab(tmp_path):
    import psutil

    env = _environment_without_the_checkout()
    clone = _copy_of_the_working_tree(tmp_path / "clone")
    wheels = tmp_path / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                        str(wheels), str(clone)], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    (wheel,) = wheels.glob("ctrnn_lab-*.whl")
    shutil.rmtree(clone)  # the clone is gone: everything below comes from the wheel

    members = zipfile.ZipFile(wheel).namelist()
    assert "app/static/index.html" in members and "app/resources.py" in members
    assert {f"app/genomes/{n}.json" for n in SHIPPED} <= set(members)
    assert not [m for m in members if "replication" in m or m.startswith("tests/")]
    tops = {m.split("/")[0] for m in members}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"app", "engine"}

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                   env=env, check=True, timeout=300)
    python = venv / "bin" / "python"
    r = subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                        "--ignore-installed", str(wheel)], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = ("import json, app, engine, app.resources as r; print(json.dumps([app.__file__, "
            "engine.__file__, str(r.static_dir()), str(r.shipped_genomes_dir())]))")
    out = subprocess.run([str(python), "-c", code], cwd=elsewhere, env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; "
                                "print(sysconfig.get_paths()['purelib'])"], env=env,
                               capture_output=True, text=True, check=True).stdout.strip())
    for path in json.loads(out.stdout.strip().splitlines()[-1]):
        assert Path(path).resolve().is_relative_to(site.resolve()), (path, site)
        assert not Path(path).resolve().is_relative_to(ROOT), path
    assert (venv / "bin" / "ctrnn-lab").exists()

    port, viser_port = free_port(), free_port()
    log = tmp_path / "serve.log"
    with open(log, "w") as log_file:
        proc = subprocess.Popen([str(python), "-m", "app.cli", "serve", "--port", str(port),
                                 "--viser-port", str(viser_port), "--data-dir",
                                 str(tmp_path / "data"), "--worker-threads", "1"],
                                cwd=elsewhere, env=env, stdout=log_file,
                                stderr=subprocess.STDOUT)
    children: list = []
    try:
        url = f"http://127.0.0.1:{port}"
        _wait_until_served(proc, url, log, timeout_s=300)
        children = psutil.Process(proc.pid).children(recursive=True)
        page = httpx.get(f"{url}/", timeout=30)
        assert page.status_code == 200 and "<html" in page.text.lower()
        script = httpx.get(f"{url}/static/lab.js", timeout=30)
        assert script.status_code == 200 and len(script.content) > 1000
        listing = httpx.get(f"{url}/api/genomes", timeout=30).json()
        shipped = {g["name"] for g in listing["genomes"] if g.get("source") == "shipped"}
        assert set(SHIPPED) <= shipped, listing
        assert listing["current"] == "bottleneck-best"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
        _, alive = psutil.wait_procs(children, timeout=30)
        for p in alive:
            p.kill()
    assert proc.returncode == 0, log.read_text()[-3000:]
    assert not alive, f"left running after SIGTERM: {alive}"
