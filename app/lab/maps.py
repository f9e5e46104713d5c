"""The finished maps of the lab: per genome and kind ("tn", "bn"), the latest one computed."""

from __future__ import annotations

from app.errors import NotFound


class MapCache:
    """The latest finished map of each kind, per genome (not thread-safe: the lab's lock
    guards it)."""

    def __init__(self):
        self._maps: dict[tuple[str, str], dict] = {}

    def store(self, genome: str, kind: str, entry: dict) -> None:
        """Keep ``entry`` (job, grid, genome, map, figure) as the latest ``kind`` map of
        ``genome``."""
        self._maps[(genome, kind)] = entry

    def latest(self, genome: str, kind: str) -> dict:
        """The latest map, or ``NotFound`` that says how to compute one."""
        entry = self._maps.get((genome, kind))
        if entry is None:
            raise NotFound(f"no {kind.upper()} map yet for genome {genome!r}: "
                           f"POST /api/maps/{kind} computes one")
        return entry

    def summary(self, genome: str) -> dict:
        """Kind -> {job, grid, genome} of the maps of ``genome`` (what ``/api/state`` lists)."""
        return {kind: {key: v[key] for key in ("job", "grid", "genome")}
                for (g, kind), v in self._maps.items() if g == genome}

    def clear(self) -> None:
        """Forget every map (a genome was loaded: the lab shows only maps computed since)."""
        self._maps = {}

    def copy(self) -> "MapCache":
        """A copy (to roll back a refused genome switch)."""
        other = MapCache()
        other._maps = dict(self._maps)
        return other
