"""The replay loop: a thread that advances the lab's running trial and draws it.

Every frame period (60 frames / s by default) it asks the lab to advance the playing trial to
the wall clock (``Lab.tick``) and hands the frame to the scene (``LabScene.update``). When the
trial is paused or over it sleeps until something changes (``Lab.changed``). The trial advances
here, in the server, never in the browser: any number of tabs see the same robot.
"""

from __future__ import annotations

import threading
import time
import traceback

from engine.maze import build_maze


class ReplayLoop:
    """Advances the lab's playing trial to its clock and draws each frame in the scene."""
    def __init__(self, lab, scene, fps: float = 60.0):
        self.lab = lab
        self.scene = scene
        self.period_s = 1.0 / fps
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.errors = 0

    def start(self) -> None:
        """Start the loop's thread."""
        self._thread = threading.Thread(target=self._run, name="lab-replay", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the loop (and wait for its thread up to ``timeout`` seconds)."""
        self._stop.set()
        self.lab.changed.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def _run(self) -> None:
        shown_version = -1
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                lab = self.lab
                if lab.genome is not None:
                    self.scene.build(build_maze(lab.genome.conditions))
                frame = lab.tick()
                playing = frame is not None and frame.playing
                if frame is not None and frame.version != shown_version:
                    shown_version = frame.version
                    self.scene.update(frame)
            except Exception:  # keep the lab alive; the error is printed, not hidden
                self.errors += 1
                traceback.print_exc()
                playing = False
            if playing:
                next_t += self.period_s
                delay = next_t - time.monotonic()
                if delay < -self.period_s:  # fell behind (a long GC, a busy CPU): resync
                    next_t = time.monotonic()
                    delay = 0.0
                if delay > 0:
                    self.lab.changed.wait(delay)
            else:
                self.lab.changed.wait(0.5)
                next_t = time.monotonic()
            self.lab.changed.clear()
