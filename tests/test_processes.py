"""Processes end (issue 13 item 6): ``ctrnn-lab serve`` and every process it started stop on
SIGTERM and on Ctrl-C, whether idle, computing a 201 x 201 map, evolving or streaming events
to open tabs; the worker exits when its parent dies, whatever it is doing, even blocked
sending a result nobody reads; no port stays bound.

The issue's bounds are requirements, and the only wall-clock bounds in these tests: a stop
within 3 s, a worker's exit within 2 s of its parent's death. They are asserted with a
generous margin (``MARGIN_S``, for a loaded 2-core machine; the issue asks for it), measured
from the signal to the moment no process of the lab is left.
"""

import os
import signal
import subprocess
import threading
import time

import httpx
import psutil
import pytest

from lab_server import ROOT, free_port, make_genomes, port_open, serve_command
from lab_wait import wait_until

STOP_S = 3.0  # the issue: SIGTERM and Ctrl-C stop every process of the lab within 3 s
ORPHAN_S = 2.0  # the issue: the worker exits within 2 s of its parent's death
MARGIN_S = 3.0  # on top of each bound, for a loaded machine

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def genome_dir(tmp_path_factory):
    return make_genomes(tmp_path_factory.mktemp("shipped"))


class Lab:
    """``ctrnn-lab serve`` in a session of its own (so that Ctrl-C can reach its group)."""

    def __init__(self, genome_dir, tmp_path):
        self.port, self.viser = free_port(), free_port()
        self.log = open(tmp_path / "serve.log", "w")
        self.proc = subprocess.Popen(
            [*serve_command(), "serve", "--port", str(self.port), "--viser-port",
             str(self.viser), "--genome-dir", str(genome_dir), "--genome", "rand-b",
             "--data-dir", str(tmp_path / "data"), "--worker-threads", "1"],
            cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        self.url = f"http://127.0.0.1:{self.port}"
        self.api = httpx.Client(base_url=self.url, timeout=30)
        wait_until(self._ready, what="the lab to start", every=0.2)
        state = self.api.get("/api/state").json()
        self.viser = state["scene"]["port"]
        wait_until(lambda: self.api.get("/api/state").json()["worker"]["alive"],
                   what="the worker", every=0.2)
        self.worker_pid = self.api.get("/api/state").json()["worker"]["pid"]

    def _ready(self):
        if self.proc.poll() is not None:
            raise AssertionError(f"serve exited: {self.proc.returncode}")
        if not port_open(self.port):
            return False
        try:
            return self.api.get("/api/scene").is_success
        except httpx.HTTPError:
            return False

    def processes(self) -> list[psutil.Process]:
        """The server and every process it started (worker, resource tracker)."""
        root = psutil.Process(self.proc.pid)
        return [root, *root.children(recursive=True)]

    def close(self):
        self.api.close()
        for p in self.processes_left(getattr(self, "_tree", [])):
            p.kill()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.log.close()

    @staticmethod
    def processes_left(tree) -> list[psutil.Process]:
        left = []
        for p in tree:
            try:
                if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                    left.append(p)
            except psutil.NoSuchProcess:
                pass
        return left

    def stop_and_time(self, how: str) -> float:
        """Send SIGTERM (to the server) or Ctrl-C (SIGINT to its process group); the seconds
        until no process of the lab is left."""
        self._tree = tree = self.processes()
        assert len(tree) >= 2, "the lab runs a worker process"
        t0 = time.monotonic()
        if how == "sigterm":
            self.proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(self.proc.pid, signal.SIGINT)
        wait_until(lambda: not self.processes_left(tree) and self.proc.poll() is not None,
                   timeout=60, what="every process of the lab to end", every=0.02)
        return time.monotonic() - t0

    def assert_ports_free(self):
        for port in (self.port, self.viser):
            assert not port_open(port), port
            import socket
            with socket.socket() as s:  # and it can be bound again at once
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("127.0.0.1", port))


@pytest.fixture
def lab(genome_dir, tmp_path):
    lab = Lab(genome_dir, tmp_path)
    yield lab
    lab.close()


def wait_job_running(lab, job_id):
    wait_until(lambda: lab.api.get(f"/api/jobs/{job_id}").json()["status"] == "running"
               and lab.api.get(f"/api/jobs/{job_id}").json()["done"] > 0,
               what=f"job {job_id} to compute", every=0.1)


# --- SIGTERM and Ctrl-C, in every state --------------------------------------------------------

@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_an_idle_lab_stops_within_3_s(lab, how):
    took = lab.stop_and_time(how)
    print(f"idle, {how}: {took:.2f} s")
    assert took < STOP_S + MARGIN_S, f"{how}: {took:.2f} s"
    assert lab.proc.returncode == 0
    lab.assert_ports_free()


def test_a_lab_computing_a_201_map_stops_within_3_s_on_sigterm(lab):
    job = lab.api.post("/api/maps/tn", json={"grid": 201}).json()
    wait_job_running(lab, job["id"])
    took = lab.stop_and_time("sigterm")
    print(f"201 map, sigterm: {took:.2f} s")
    assert took < STOP_S + MARGIN_S, f"{took:.2f} s"
    lab.assert_ports_free()


def test_an_evolving_lab_stops_within_3_s_on_ctrl_c(lab):
    r = lab.api.post("/api/evolution", json={"network": "bottleneck", "seed": 2,
                                             "generations": 50})
    assert r.status_code == 202, r.text
    wait_until(lambda: lab.api.get("/api/evolution").json()["status"] == "running",
               what="the evolution to run", every=0.1)
    time.sleep(0.5)  # inside a generation's evaluation
    took = lab.stop_and_time("ctrl-c")
    print(f"evolving, ctrl-c: {took:.2f} s")
    assert took < STOP_S + MARGIN_S, f"{took:.2f} s"
    lab.assert_ports_free()


def test_a_lab_streaming_events_to_open_tabs_stops_within_3_s_on_sigterm(lab):
    opened, ended = threading.Barrier(4), []

    def tab():
        try:
            with httpx.Client(timeout=60) as c, c.stream(
                    "GET", f"{lab.url}/api/evolution/events") as r:
                lines = r.iter_lines()
                next(lines)
                opened.wait(30)
                for _ in lines:
                    pass
        except (httpx.HTTPError, threading.BrokenBarrierError):
            pass
        ended.append(True)

    tabs = [threading.Thread(target=tab, daemon=True) for _ in range(3)]
    for t in tabs:
        t.start()
    opened.wait(60)
    took = lab.stop_and_time("sigterm")
    print(f"3 event streams, sigterm: {took:.2f} s")
    assert took < STOP_S + MARGIN_S, f"{took:.2f} s"
    for t in tabs:
        t.join(30)
    assert len(ended) == 3  # every stream was ended by the server
    lab.assert_ports_free()


# --- the worker when its parent dies -----------------------------------------------------------

def time_worker_exit_after_parent_kill(lab) -> float:
    worker = psutil.Process(lab.worker_pid)
    t0 = time.monotonic()
    os.kill(lab.proc.pid, signal.SIGKILL)
    wait_until(lambda: not Lab.processes_left([worker]), timeout=60,
               what="the orphaned worker to exit", every=0.02)
    took = time.monotonic() - t0
    print(f"the worker after its parent's SIGKILL: {took:.2f} s")
    return took


def test_the_worker_exits_within_2_s_of_its_parents_death_when_idle(lab):
    took = time_worker_exit_after_parent_kill(lab)
    assert took < ORPHAN_S + MARGIN_S, f"{took:.2f} s"


def test_the_worker_exits_within_2_s_of_its_parents_death_while_computing(lab):
    job = lab.api.post("/api/maps/tn", json={"grid": 201}).json()
    wait_job_running(lab, job["id"])
    took = time_worker_exit_after_parent_kill(lab)
    assert took < ORPHAN_S + MARGIN_S, f"{took:.2f} s"


def test_the_worker_exits_within_2_s_of_its_parents_death_while_blocked_sending(lab):
    """The parent stops reading (SIGSTOP) while a map computes; the worker finishes it and
    blocks writing its result (far larger than a pipe holds); then the parent is killed."""
    r = lab.api.post("/api/maps/tn", json={"grid": 41})  # its result: about 1 MB of JSON
    assert r.status_code == 202, r.text
    worker = psutil.Process(lab.worker_pid)
    os.kill(lab.proc.pid, signal.SIGSTOP)
    try:
        def idle():  # done computing: the worker only waits now (its sender blocked)
            a = worker.cpu_times()
            time.sleep(1.0)
            b = worker.cpu_times()
            return (b.user + b.system) - (a.user + a.system) < 0.05
        wait_until(idle, what="the worker to finish the map and block", every=0.1)
        took = time_worker_exit_after_parent_kill(lab)
    finally:
        try:
            os.kill(lab.proc.pid, signal.SIGCONT)
        except ProcessLookupError:
            pass
    assert took < ORPHAN_S + MARGIN_S, f"{took:.2f} s"
