"""``ctrnn-lab serve``: the lab in the browser (FastAPI + a viser 3-D scene + a worker process).

The HTTP server (uvicorn) listens on 127.0.0.1:PORT; the viser scene on its own port (if that
one is taken, viser takes the next free one, which the page reads back from ``/api/scene``).
Saved genomes and evolution runs live in the data folder (``--data-dir``).
Ctrl-C or SIGTERM shuts the servers and the worker down in order.

The lab answers only requests that name it and changes state only for its own page
(``app.security``). Bound to anything but loopback (``--host 0.0.0.0``), it requires a token,
printed with the page's address (``http://HOST:PORT/?token=T``) like Jupyter's; ``--token``
sets one (on loopback too).
"""

from __future__ import annotations

import re
import signal
from pathlib import Path

from app.commands import CommandError, UsageError
from app.security import WILDCARD_HOSTS, is_loopback


def register(sub) -> None:
    """Add the ``serve`` command to the command line's sub-parsers."""
    p = sub.add_parser("serve", help="the lab: watch the robot, click the maps, cut a level live")
    p.add_argument("--port", type=int, default=8000, help="HTTP port (default 8000)")
    p.add_argument("--viser-port", type=int, default=8080,
                   help="port of the 3-D scene (default 8080; the next free one if taken)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1); any other than loopback "
                        "requires a token (printed at start), and the 3-D scene's port is "
                        "then open to anyone who can reach it (it shows the scene only)")
    p.add_argument("--token", metavar="TOKEN",
                   help="the token every API request must carry (X-Lab-Token header or "
                        "?token=); default: none on loopback, a fresh one otherwise")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="another name the lab is reached by (its Host header); repeatable")
    p.add_argument("--genome", metavar="PATH_OR_NAME",
                   help="genome to open with: a genome file, or a name in the genome folder "
                        "(default: bottleneck-best, else the folder's first usable genome)")
    p.add_argument("--genome-dir", metavar="DIR",
                   help="folder of selectable genomes (default: the project's genomes/); "
                        "a study's folder (ctrnn-lab experiment's) offers its runs' "
                        "champions, named by run (bottleneck-01, ...)")
    p.add_argument("--data-dir", metavar="DIR",
                   help="the user's data: saved genomes in DIR/genomes, evolution runs in "
                        "DIR/runs (default: $XDG_DATA_HOME/ctrnn-lab or "
                        "~/.local/share/ctrnn-lab)")
    p.add_argument("--worker-threads", type=int, metavar="N",
                   help="numba threads of the worker process (default: cores - 1)")
    p.set_defaults(func=run_serve)


_TOKEN_RE = re.compile(r"^[A-Za-z0-9_-]{16,200}\Z")


def _page_url(host: str, port: int, token: str | None) -> str:
    shown = "127.0.0.1" if host in WILDCARD_HOSTS else host
    shown = f"[{shown}]" if ":" in shown else shown
    return f"http://{shown}:{port}/" + (f"?token={token}" if token else "")


def _subfolder_hint(folder: Path) -> str:
    """Where a folder without genome files has sub-folders that hold some (the studies'
    parent folder, say): the first of them to give as --genome-dir, else nothing."""
    from app.library import is_study_folder

    try:
        holders = sorted((d for d in folder.iterdir()
                          if d.is_dir() and (is_study_folder(d) or any(d.glob("*.json")))),
                         key=lambda d: (d.name != "default", d.name))
    except OSError:
        return ""
    if not holders:
        return ""
    more = f" (or one of its {len(holders) - 1} other sub-folders)" if len(holders) > 1 else ""
    return f"; its sub-folders hold some: try --genome-dir {holders[0]}{more}"


def _check_port(value: int, what: str) -> None:
    if not 0 <= value <= 65535:
        raise UsageError(f"{what} must be 0-65535, got {value}")


def run_serve(args) -> int:
    """Serve the lab until Ctrl-C or SIGTERM; the exit status (1 if it never started)."""
    import uvicorn

    from app.errors import LabError
    from app.lab.lab import kernels_cached
    from app.library import default_data_dir
    from app.routes.tools import default_maps
    from app.server import DEFAULT_GENOME, DEFAULT_GENOME_DIR, LabConfig, create_app
    from engine.genome_file import GenomeFileError, load_genome

    _check_port(args.port, "--port")
    _check_port(args.viser_port, "--viser-port")
    genome_dir = Path(args.genome_dir) if args.genome_dir else DEFAULT_GENOME_DIR
    if args.genome_dir and not genome_dir.is_dir():
        raise CommandError(f"--genome-dir {genome_dir} is not a folder")
    from app.library import GenomeLibrary, is_study_folder

    # a study's folder has no bottleneck-best: it opens on its first champion, unremarked
    genome, extra = (None if is_study_folder(genome_dir) else DEFAULT_GENOME), ()
    if args.genome:
        path = Path(args.genome)
        if path.suffix == ".json" or path.exists():
            try:
                load_genome(path)
            except GenomeFileError as e:
                raise CommandError(str(e)) from None
            genome, extra = path.stem, (path.resolve(),)
        else:
            genome = args.genome
            if genome not in GenomeLibrary(genome_dir).names():
                raise CommandError(f"no genome {genome!r} in {genome_dir} (give a file path or "
                                   "a name from that folder)")
    data_dir = Path(args.data_dir) if args.data_dir else default_data_dir()
    if data_dir.exists() and not data_dir.is_dir():
        raise CommandError(f"--data-dir {data_dir} is not a folder")
    try:
        (data_dir / "genomes").mkdir(parents=True, exist_ok=True)
        (data_dir / "runs").mkdir(exist_ok=True)
    except OSError as e:
        raise CommandError(f"cannot create the data folder {data_dir}: {e.strerror or e}") from None
    if args.token is not None and not _TOKEN_RE.match(args.token):
        raise UsageError("--token must be 16-200 letters, digits, '-' or '_'")
    config = LabConfig(genome_dir=genome_dir, genome=genome, extra_genomes=extra,
                       host=args.host, viser_port=args.viser_port,
                       worker_threads=args.worker_threads, data_dir=data_dir,
                       token=args.token, allow_hosts=tuple(args.allow_host))
    app = create_app(config)
    if not kernels_cached():  # the lab's start (its lifespan) compiles them: say so first
        print("ctrnn-lab: compiling the simulation kernels (first start only: later starts "
              "load them from numba's cache)...", flush=True)

    class Server(uvicorn.Server):
        def handle_exit(self, sig, frame):
            app.state.stopping.set()  # event streams end now, not after the grace period
            super().handle_exit(sig, frame)

        async def startup(self, sockets=None):
            await super().startup(sockets)
            if self.started:
                lab = app.state.lab
                k = lab.kernels
                if k["seconds"] is not None:
                    print(f"ctrnn-lab: kernels {'loaded' if k['cached'] else 'compiled'} in "
                          f"{k['seconds']:.1f} s", flush=True)
                if lab.genome is not None and app.state.worker is not None:
                    try:
                        default_maps(lab, app.state.worker)  # ready when the page opens
                    except LabError as e:  # the page asks again when it opens
                        print(f"ctrnn-lab: the genome's maps were not asked for: {e.message}",
                              flush=True)
                port = self.servers[0].sockets[0].getsockname()[1] if self.servers else args.port
                name = lab.genome_name or (f"none (no genome file in {genome_dir}"
                                           f"{_subfolder_hint(genome_dir)})")
                print(f"ctrnn-lab: the lab is at {_page_url(args.host, port, config.token)}  "
                      f"(3-D scene on port {app.state.viser.get_port()}, genome {name}; "
                      "Ctrl-C stops)", flush=True)
                if config.token is not None:
                    print("ctrnn-lab: the lab requires this token: open the address above "
                          "(the page keeps the token for its tab), or send it as the "
                          "X-Lab-Token header from scripts", flush=True)
                if not is_loopback(args.host):
                    print(f"ctrnn-lab: listening on {args.host}, not only this machine: the "
                          f"3-D scene on port {app.state.viser.get_port()} is not covered by "
                          "the token (it shows the maze and the robot and takes no command; "
                          "anyone who can reach that port can watch it)", flush=True)

    server = Server(uvicorn.Config(app, host=args.host, port=args.port, log_level="warning",
                                   timeout_graceful_shutdown=1))
    # uvicorn shuts down gracefully on SIGINT / SIGTERM, then raises the signal again under the
    # handlers it found: make those a plain exit, so Python's own clean-up still runs (the
    # default SIGTERM action would kill the process before it).
    previous = signal.signal(signal.SIGTERM, _stop_requested)
    try:
        server.run()
    except (KeyboardInterrupt, _StopRequested):
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
    if not server.started:
        return 1
    print("ctrnn-lab: stopped", flush=True)
    return 0


class _StopRequested(Exception):
    pass


def _stop_requested(signum, frame):
    raise _StopRequested()
