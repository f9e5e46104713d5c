"""``ctrnn-lab serve`` as a user runs it: a subprocess on free ports, stopped by a signal."""

import signal
import socket
import time

import httpx
import psutil
import pytest

from lab_server import LabServer, make_genomes, port_open


@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    return make_genomes(tmp_path_factory.mktemp("serve-genomes"))


def _gone(pids, timeout=60.0) -> list[int]:
    """The pids still running (not zombies) after waiting up to ``timeout`` seconds."""
    t0 = time.monotonic()
    while True:
        alive = []
        for pid in pids:
            try:
                if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                    alive.append(pid)
            except psutil.NoSuchProcess:
                pass
        if not alive or time.monotonic() - t0 > timeout:
            return alive
        time.sleep(0.1)


@pytest.mark.parametrize("sig", [pytest.param(signal.SIGTERM, id="SIGTERM"),
                                 pytest.param(signal.SIGINT, id="SIGINT", marks=pytest.mark.slow)])
def test_serve_answers_then_stops_with_no_process_left(genome_dir, tmp_path, sig):
    lab = LabServer(genome_dir, log=tmp_path / "serve.log").wait_ready()
    try:
        state = httpx.get(f"{lab.url}/api/state", timeout=5).json()
        assert state["genome"]["name"] == "rand-b"
        assert httpx.get(f"{lab.url}/", timeout=5).status_code == 200
        assert httpx.get(f"http://127.0.0.1:{lab.viser_port}/", timeout=5).is_success
        children = psutil.Process(lab.proc.pid).children(recursive=True)
        assert any("worker" in " ".join(c.cmdline()) or "multiprocessing" in
                   " ".join(c.cmdline()) for c in children), [c.cmdline() for c in children]
        pids = [c.pid for c in children]
        lab.proc.send_signal(sig)
        # a hang detector only: the 3 s bound is tests/test_processes.py's, with its
        # margin for a loaded machine
        rc = lab.proc.wait(60)
    finally:
        lab.stop()
    assert rc == 0, lab.log_text()
    assert _gone(pids) == []
    assert not port_open(lab.port) and not port_open(lab.viser_port)
    assert "the lab is at http://127.0.0.1:" in lab.log_text()


@pytest.mark.slow
def test_a_taken_viser_port_moves_to_the_next_free_one(genome_dir, tmp_path):
    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", 0))
        blocker.listen()
        taken = blocker.getsockname()[1]
        lab = LabServer(genome_dir, viser_port=taken, log=tmp_path / "serve.log")
        try:
            lab.wait_ready()
            scene = httpx.get(f"{lab.url}/api/scene", timeout=5).json()
            assert scene["port"] != taken
            assert httpx.get(f"http://127.0.0.1:{scene['port']}/", timeout=5).is_success
            assert f"3-D scene on port {scene['port']}" in lab.log_text()
        finally:
            assert lab.stop() == 0


@pytest.mark.slow
def test_bad_arguments_are_one_line_errors(genome_dir, tmp_path):
    import subprocess

    from lab_server import ROOT, serve_command

    for args, words in ((["--genome", str(genome_dir / "broken.json")], "not valid JSON"),
                        (["--genome", "no-such"], "no genome 'no-such'"),
                        (["--genome-dir", str(tmp_path / "nowhere")], "is not a folder"),
                        (["--port", "70000"], "--port must be 0-65535")):
        r = subprocess.run([*serve_command(), "serve", "--genome-dir", str(genome_dir), *args],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert words in r.stderr, (args, r.stderr)


@pytest.mark.slow
def test_the_api_answers_while_a_101_grid_map_computes(genome_dir, tmp_path):
    """The lab benchmark's API leg (``ctrnn-lab bench --lab``) on a real server: every answer
    is a 200 and came while the worker computed (no time asserted: a figure, not a test)."""
    from app.bench.bench_lab import api_latency

    lab = LabServer(genome_dir, log=tmp_path / "serve.log").wait_ready()
    try:
        fig = api_latency(lab.url)
    finally:
        assert lab.stop() == 0
    assert fig["api_samples"] == 60 and fig["map_grid"] == 101
    assert fig["map_running_throughout"], fig  # every answer came while the map ran
    assert 0 < fig["api_median_ms"] <= fig["api_max_ms"]
