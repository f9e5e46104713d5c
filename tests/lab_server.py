"""Start ``ctrnn-lab serve`` as a subprocess on free ports (for the serve and browser tests)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np

from lab_wait import wait_until

ROOT = Path(__file__).resolve().parent.parent


def make_genomes(folder: Path) -> Path:
    """A genome folder for tests: two random genomes (one per network kind), a broken file."""
    from engine.genome import random_population
    from engine.genome_file import Genome, save_genome

    rng = np.random.default_rng(3)
    save_genome(Genome("bottleneck", random_population("bottleneck", 1, rng)[0]),
                folder / "rand-b.json")
    save_genome(Genome("full", random_population("full", 1, rng)[0]), folder / "rand-f.json")
    (folder / "broken.json").write_text('{"format": "ctrnn-lab-genome", "format_version": 1')
    return folder


#: The enabled connections of the masked genome with an emerged bottleneck that
#: ``make_level_genomes`` writes: motors <-> 2, 4 <-> 3, 8 <-> TNs (the separator 2, 4; also
#: 3, 8), 5 <-> 6 -> 2 (joined to the pair only: hidden), every self-connection (7 has no
#: other: hidden) (MODEL.md section 10).
LADDER = ([(i, j) for a, b in [(m, x) for m in (0, 1) for x in (2, 4)]
           + [(x, y) for x in (2, 4) for y in (3, 8)] + [(y, t) for y in (3, 8) for t in (9, 10)]
           + [(5, 6), (6, 2)] for i, j in ((a, b), (b, a))] + [(i, i) for i in range(11)])


def masked_bits(enabled, seed: int = 0):
    """A random masked genome's bits with exactly the connections ``enabled`` ((i, j): w_ij)
    switched on."""
    from engine.genome import genome_table, random_population
    from engine.network import topology

    bits = random_population("masked", 1, np.random.default_rng(seed))[0].copy()
    on = set(enabled)
    e = genome_table("masked").field("enable")
    bits[e.bit_offset:e.bit_offset + e.count] = [(i, j) in on
                                                 for i, j in topology("masked").allowed]
    return bits


def make_level_genomes(folder: Path) -> Path:
    """A genome folder of the new kinds (MODEL.md section 10), random genomes: ``three-a``
    (three-level, 16-goal maze), ``masked-bn`` (masked, an emerged bottleneck: ``LADDER``)
    and ``masked-all`` (masked, every connection on: no separator, no levels)."""
    from engine.conditions import Conditions
    from engine.genome import random_population
    from engine.genome_file import Genome, save_genome

    save_genome(Genome("three-level", random_population("three-level", 1,
                                                        np.random.default_rng(0))[0],
                       Conditions(depth=4)), folder / "three-a.json")
    save_genome(Genome("masked", masked_bits(LADDER)), folder / "masked-bn.json")
    every = [(i, j) for i in range(11) for j in range(11)]
    save_genome(Genome("masked", masked_bits(every)), folder / "masked-all.json")
    return folder


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def serve_command() -> list[str]:
    """The checkout's command line (never a ``ctrnn-lab`` found on PATH, which may be stale)."""
    return [sys.executable, "-m", "app.cli"]


class LabServer:
    """``ctrnn-lab serve`` in a subprocess; ``url``, ``viser_port`` once started."""

    def __init__(self, genome_dir, *, port=None, viser_port=None, genome=None, log=None,
                 data_dir=None, env=None):
        self.port = port or free_port()
        self.requested_viser_port = viser_port or free_port()
        # the user's data (saved genomes, runs): a folder of the test's, never the home folder
        self.data_dir = Path(data_dir) if data_dir else Path(genome_dir).parent / (
            Path(genome_dir).name + "-data")
        args = [*serve_command(), "serve", "--port", str(self.port),
                "--viser-port", str(self.requested_viser_port), "--genome-dir", str(genome_dir),
                "--data-dir", str(self.data_dir), "--worker-threads", "1"]
        if genome:
            args += ["--genome", str(genome)]
        self.log_path = log
        self._log = open(log, "w") if log else subprocess.DEVNULL
        self.proc = subprocess.Popen(args, cwd=ROOT, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=None if env is None else {**os.environ, **env})
        self.url = f"http://127.0.0.1:{self.port}"
        self.viser_port = None

    def _ready(self) -> bool:
        if self.proc.poll() is not None:
            raise RuntimeError(f"ctrnn-lab serve exited with {self.proc.returncode}: "
                               f"{self.log_text()}")
        if not port_open(self.port):
            return False
        try:
            scene = httpx.get(f"{self.url}/api/scene", timeout=10).json()
            # an HTTP request, not a bare connect (viser logs those as bad handshakes)
            if httpx.get(f"http://127.0.0.1:{scene['port']}/", timeout=10).is_success:
                self.viser_port = scene["port"]
                return True
        except httpx.HTTPError:
            pass
        return False

    def wait_ready(self) -> "LabServer":
        wait_until(self._ready, what="ctrnn-lab serve to come up", every=0.1,
                   detail=self.log_text)
        return self

    def log_text(self) -> str:
        if self.log_path and Path(self.log_path).exists():
            return Path(self.log_path).read_text()[-3000:]
        return ""

    def stop(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if self._log is not subprocess.DEVNULL:
            self._log.close()
        return self.proc.returncode


@contextmanager
def serving(genome_dir, tmp_path_factory, **kwargs):
    """A ready ``LabServer`` on ``genome_dir`` (its log in a fresh temporary folder), stopped
    cleanly after the block: a module's ``server`` fixture in one line."""
    lab = LabServer(genome_dir, log=tmp_path_factory.mktemp("log") / "serve.log",
                    **kwargs).wait_ready()
    yield lab
    assert lab.stop() == 0, lab.log_text()
