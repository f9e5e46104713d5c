"""The finished maps of the lab, kept per genome for the server's lifetime.

Per genome and kind ("tn", "bn") the cache keeps every map computed (each with the settings
it was computed with: grid, window, noise, seed, session) and which of them the lab shows:
the one asked for last (``want``), so that a map asked for earlier and finishing later (a
zoom still computing when *zoom out* showed a kept map) is kept but does not replace it.
Loading another genome and coming back shows its maps again; a genome replaced under the same
name (deleted and uploaded again) is recognised by its fingerprint and its old maps dropped.

Results that are not maps (the TN map's boundary dimension) are kept the same way, per genome,
kind and settings, but never shown: the page asks for them (``keep_result``, ``find_result``).
"""

from __future__ import annotations

import hashlib
import json

from app.errors import NotFound

MAPS_PER_GENOME = 24  # maps kept per genome and kind (zoomed windows add up)
SETTINGS = ("grid", "window", "sensor_noise", "motor_noise", "seed", "session")


def fingerprint(genome) -> str:
    """What identifies a genome's behaviour: its bits, network and conditions."""
    h = hashlib.sha1(genome.network.encode())
    h.update(genome.bits.tobytes())
    h.update(json.dumps(genome.conditions.to_dict(), sort_keys=True).encode())
    return h.hexdigest()


def _settings(entry: dict) -> tuple:
    return tuple(tuple(entry.get(k)) if k == "window" else entry.get(k) for k in SETTINGS)


class MapCache:
    """Maps per genome and kind, and the one shown of each (not thread-safe: the lab's lock
    guards it)."""

    def __init__(self):
        self._maps: dict[tuple[str, str], list[dict]] = {}
        self._shown: dict[tuple[str, str], dict] = {}
        self._wanted: dict[tuple[str, str], tuple] = {}  # the settings asked for last
        self._prints: dict[str, str] = {}

    def select(self, genome: str, g=None) -> None:
        """``genome`` (the ``Genome`` ``g``) is loaded: forget its maps if it is another
        genome than the one they were computed for."""
        if g is None:
            return
        fp = fingerprint(g)
        if self._prints.get(genome, fp) != fp:
            self.forget(genome)
        self._prints[genome] = fp

    def forget(self, genome: str) -> None:
        """Drop every map of ``genome``."""
        for key in [k for k in self._maps if k[0] == genome]:
            del self._maps[key]
            self._shown.pop(key, None)
            self._wanted.pop(key, None)

    def want(self, genome: str, kind: str, settings: dict) -> None:
        """The ``kind`` map of ``genome`` with ``settings`` (grid, window, noise, seed,
        session) is the one asked for last: shown when it is stored, and no other then."""
        self._wanted[(genome, kind)] = _settings(settings)

    def store(self, genome: str, kind: str, entry: dict, g=None) -> bool:
        """Keep ``entry`` (job, grid, genome, map, figure and its settings) as a ``kind`` map
        of ``genome``, and show it if it is the one asked for last (``want``; or nothing was
        asked); False (dropped) when ``g``, the genome it was computed for, is not the genome
        now known by that name."""
        if g is not None:
            fp = fingerprint(g)
            if self._prints.setdefault(genome, fp) != fp:
                return False
        maps = self._maps.setdefault((genome, kind), [])
        maps[:] = [m for m in maps if _settings(m) != _settings(entry)]
        maps.append(entry)
        del maps[:-MAPS_PER_GENOME]
        if self._wanted.get((genome, kind), _settings(entry)) == _settings(entry):
            self._shown[(genome, kind)] = entry
        return True

    def find(self, genome: str, kind: str, grid, window, sensor_noise=False, motor_noise=False,
             seed=0, session=1) -> dict | None:
        """The map of ``genome`` computed with these settings, if kept."""
        want = _settings({"grid": grid, "window": window, "sensor_noise": sensor_noise,
                          "motor_noise": motor_noise, "seed": seed, "session": session})
        for m in self._maps.get((genome, kind), []):
            if _settings(m) == want:
                return m
        return None

    def keep_result(self, genome: str, kind: str, settings: tuple, entry: dict,
                    g=None) -> bool:
        """Keep ``entry``, a finished result of ``kind`` (not a map) computed for ``genome``
        with ``settings``, in place of one of the same settings.

        Args:
            genome: the genome's name.
            kind: what the result is (e.g. "tn_dimension"; never "tn" or "bn").
            settings: everything the result depends on besides the genome (hashable).
            entry: the result with its job id.
            g: the ``Genome`` it was computed for.

        Returns:
            False (dropped) when ``g`` is not the genome now known by that name, else True.
        """
        if g is not None:
            fp = fingerprint(g)
            if self._prints.setdefault(genome, fp) != fp:
                return False
        kept = self._maps.setdefault((genome, kind), [])
        kept[:] = [e for e in kept if e["settings"] != settings]
        kept.append({**entry, "settings": settings})
        del kept[:-MAPS_PER_GENOME]
        return True

    def find_result(self, genome: str, kind: str, settings: tuple) -> dict | None:
        """The ``kind`` result of ``genome`` kept for ``settings`` (``keep_result``), if any."""
        for e in self._maps.get((genome, kind), []):
            if e["settings"] == settings:
                return e
        return None

    def show(self, genome: str, kind: str, entry: dict) -> None:
        """Show ``entry`` (one of the kept maps) as the ``kind`` map of ``genome``, the one
        asked for last."""
        self._shown[(genome, kind)] = entry
        self._wanted[(genome, kind)] = _settings(entry)

    def latest(self, genome: str, kind: str) -> dict:
        """The map shown, or ``NotFound`` that says how to compute one."""
        entry = self._shown.get((genome, kind))
        if entry is None:
            raise NotFound(f"no {kind.upper()} map yet for genome {genome!r}: "
                           f"POST /api/maps/{kind} computes one")
        return entry

    def summary(self, genome: str) -> dict:
        """Kind -> {job, grid, genome, window} of the maps shown for ``genome`` (what
        ``/api/state`` lists)."""
        return {kind: {key: (list(v[key]) if key == "window" else v[key])
                       for key in ("job", "grid", "genome", "window") if key in v}
                for (g, kind), v in self._shown.items() if g == genome}

    def clear(self) -> None:
        """Forget every map."""
        self._maps, self._shown, self._wanted, self._prints = {}, {}, {}, {}

    def copy(self) -> "MapCache":
        """A copy (to roll back a refused genome switch)."""
        other = MapCache()
        other._maps = {k: list(v) for k, v in self._maps.items()}
        other._shown = dict(self._shown)
        other._wanted = dict(self._wanted)
        other._prints = dict(self._prints)
        return other
