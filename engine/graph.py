"""Graph measures of a network's enabled connections (MODEL.md section 10).

The graph of a genome has one node per neuron and a directed edge j -> i for each enabled
connection w_ij (a masked genome's enable bits; for a fixed kind, its topology's pairs).
Measured per genome:

- **connections**: the number of enabled connections, self-connections included (what
  ``connection_cost`` charges for);
- **modularity Q**: Newman's Q of the undirected enabled graph (an edge between i != j when
  w_ij or w_ji is on; self-connections link no two neurons and are left out), maximised over
  every split of the neurons into two groups, exhaustively (2^(N-1) splits with neuron 0 in
  the first group; the split that leaves one group empty has Q = 0, so Q >= 0). A graph
  without edges has Q = 0. Ties go to the first split in the order of the bit mask of the
  second group (bit k - 1 for neuron k);
- **separator**: the smallest set of neurons other than the motors and the TNs whose removal
  leaves no path between the TNs and the motors over enabled connections taken in either
  direction (the undirected enabled graph). Searched exhaustively over the subsets of the
  candidates, smallest first, each size in ``itertools.combinations`` order of the ascending
  candidates; every minimum separator is reported, the first one is *the* separator. Size 0:
  none needed (already apart); no separator at all when a TN and a motor are joined
  directly. The *directed* separator (no directed path from a TN to a motor nor from a motor
  to a TN) is reported beside it; it can only be smaller or equal.

A masked genome whose separator has exactly two neurons has an **emerged bottleneck**: its
``NetworkParams.topology`` (``genome_topology``) names the pair BN1, BN2 (ascending index),
the neurons the pair's removal leaves joined to a motor its lower level, those joined to a
TN its upper level, any other neuron ``hidden`` (joined to neither: the level cuts leave its
weights alone), and gives it that one ``Bottleneck``, so that "cut lower", "cut upper" and
the BN clamp work on it as on the bottleneck network.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np

from .network import Bottleneck, NetworkParams, Topology, topology


@dataclass(frozen=True)
class Separators:
    """The minimum separators between the TNs and the motors of one graph.

    ``size`` is None when no set of candidates separates them (a direct TN-motor
    connection); 0 when none is needed. ``sets`` lists every minimum separator, in the search
    order (``itertools.combinations`` of the ascending candidates).
    """
    candidates: tuple[int, ...]
    size: int | None
    sets: tuple[tuple[int, ...], ...]

    @property
    def first(self) -> tuple[int, ...] | None:
        """The separator: the first minimum one in the search order (None if none exists)."""
        return self.sets[0] if self.sets else None

    @property
    def none_needed(self) -> bool:
        """True when the TNs and the motors are apart already."""
        return self.size == 0

    @property
    def is_bottleneck(self) -> bool:
        """True when the separator has exactly two neurons (an emerged bottleneck)."""
        return self.size == 2

    def to_dict(self) -> dict:
        """JSON: size (None: no separator), the minimum sets, the first, none_needed."""
        return {"size": self.size, "sets": [list(s) for s in self.sets],
                "first": None if self.first is None else list(self.first),
                "none_needed": self.none_needed, "bottleneck": self.is_bottleneck}


def undirected(adj: np.ndarray) -> np.ndarray:
    """(N, N) bool symmetric adjacency without self-loops: i ~ j when i -> j or j -> i."""
    a = np.asarray(adj, dtype=bool)
    u = a | a.T
    np.fill_diagonal(u, False)
    return u


def modularity(adj: np.ndarray) -> tuple[float, tuple[tuple[int, ...], tuple[int, ...]]]:
    """Newman's Q of the undirected graph of ``adj``, maximised over all two-group splits.

    Returns (Q, (group with neuron 0, the other group)). For a split s in {+1, -1}^N,
    Q = s^T B s / (4 m), B = A - k k^T / (2 m), m the number of edges, k the degrees.
    """
    a = undirected(adj).astype(np.float64)
    n = a.shape[0]
    m = a.sum() / 2.0
    everyone = (tuple(range(n)), ())
    if m == 0:
        return 0.0, everyone
    k = a.sum(axis=1)
    b = a - np.outer(k, k) / (2.0 * m)
    masks = np.arange(1 << (n - 1), dtype=np.int64)
    second = ((masks[:, None] >> np.arange(n - 1)) & 1).astype(bool)  # neurons 1..n-1
    s = np.ones((masks.size, n))
    s[:, 1:][second] = -1.0
    q = np.einsum("pi,ij,pj->p", s, b, s) / (4.0 * m)
    best = int(np.argmax(q))
    if best == 0 or q[best] <= 1e-12:  # mask 0 (one group) is Q = 0 up to rounding
        return 0.0, everyone
    g2 = tuple(int(i) for i in np.nonzero(s[best] < 0)[0])
    g1 = tuple(i for i in range(n) if i not in g2)
    return float(q[best]), (g1, g2)


def _reach(adj: np.ndarray, start, removed: set) -> set:
    """Neurons reachable from ``start`` along ``adj`` (i -> j where adj[j, i]) avoiding
    ``removed``."""
    seen = {s for s in start if s not in removed}
    stack = list(seen)
    while stack:
        j = stack.pop()
        for i in np.nonzero(adj[:, j])[0]:
            i = int(i)
            if i not in seen and i not in removed:
                seen.add(i)
                stack.append(i)
    return seen


def _apart(adj: np.ndarray, tns, motors, removed: set, directed: bool) -> bool:
    if directed:
        # adj[i, j]: an edge j -> i (w_ij on)
        if _reach(adj, tns, removed) & set(motors):
            return False
        return not (_reach(adj, motors, removed) & set(tns))
    return not (_reach(undirected(adj), tns, removed) & set(motors))


def separators(adj: np.ndarray, tns, motors, candidates, *,
               directed: bool = False) -> Separators:
    """Every minimum set of ``candidates`` whose removal leaves no path between ``tns`` and
    ``motors`` (undirected; ``directed``: no directed path either way), smallest first."""
    adj = np.asarray(adj, dtype=bool)
    cands = tuple(sorted(int(c) for c in candidates))
    # removing more neurons only cuts more paths: if all the candidates together do not part
    # them (a direct TN-motor connection), no subset does, and the search can stop here
    if not _apart(adj, tns, motors, set(cands), directed):
        return Separators(cands, None, ())
    for size in range(len(cands) + 1):
        found = tuple(c for c in itertools.combinations(cands, size)
                      if _apart(adj, tns, motors, set(c), directed))
        if found:
            return Separators(cands, size, found)
    return Separators(cands, None, ())


def separator_candidates(top: Topology) -> tuple[int, ...]:
    """The neurons a separator may hold: all but the motors and the TNs."""
    return tuple(i for i in range(top.n_neurons) if i not in top.motor + top.task)


def network_separators(top: Topology, adj: np.ndarray, *, directed: bool = False) -> Separators:
    """The minimum separators between ``top``'s TNs and motors in the graph ``adj``."""
    return separators(adj, top.task, top.motor, separator_candidates(top), directed=directed)


def genome_topology(top: Topology, adj: np.ndarray) -> Topology:
    """``top`` (a masked kind) with the levels that emerged in ``adj``: unchanged without a
    two-neuron separator; otherwise the separator as BN1, BN2 and one ``Bottleneck``."""
    sep = network_separators(top, adj)
    if not sep.is_bottleneck:
        return top
    pair = sep.first
    u = undirected(adj)
    removed = set(pair)
    motor_side = _reach(u, top.motor, removed)
    tn_side = _reach(u, top.task, removed)
    roles = []
    for i in range(top.n_neurons):
        if i in top.motor:
            roles.append("motor")
        elif i in top.task:
            roles.append("task")
        elif i in pair:
            roles.append("bottleneck")
        elif i in motor_side:
            roles.append("lower")
        elif i in tn_side:
            roles.append("upper")
        else:
            roles.append("hidden")
    below = tuple(i for i in range(top.n_neurons) if i in motor_side)
    above = tuple(i for i in range(top.n_neurons) if i in tn_side)
    return replace(top, roles=tuple(roles), bottlenecks=(Bottleneck(pair, below, above),))


def graph_measures(params: NetworkParams) -> dict:
    """The graph measures of one genome (module docstring): connections, Q with its split,
    the separator (undirected) and the directed separator, as JSON."""
    return adjacency_measures(topology(params.kind), params.connections)  # the nominal roles


def adjacency_measures(top: Topology, adj: np.ndarray) -> dict:
    """``graph_measures`` of the enabled connections ``adj`` of a network with ``top``'s
    roles."""
    adj = np.asarray(adj, dtype=bool)
    q, groups = modularity(adj)
    sep = network_separators(top, adj)
    directed = network_separators(top, adj, directed=True)
    return {"connections": int(np.count_nonzero(adj)), "modularity": q,
            "modularity_split": [list(groups[0]), list(groups[1])],
            "separator": sep.to_dict(), "separator_directed": directed.to_dict(),
            "two_neuron_separator": sep.is_bottleneck}


#: Random graphs drawn per champion for the null of its Q and of an emerged bottleneck.
NULL_SAMPLES = 200


def random_graph_null(kind: str, connections: int, seed: int,
                      samples: int = NULL_SAMPLES) -> dict:
    """The null of a champion's graph measures: ``samples`` random graphs of ``kind`` with
    exactly ``connections`` of its allowed pairs enabled (uniform over such subsets, drawn from
    the ``TAG_GRAPH_NULL`` stream of ``seed``), measured as the champion is.

    Returns ``modularity`` (each sample's Q) and ``two_neuron`` (each sample's separator is a
    2-neuron one), as lists, with ``samples`` and ``connections``.
    """
    from .seeds import TAG_GRAPH_NULL, numpy_rng

    top = topology(kind)
    pairs = np.array(top.allowed, dtype=np.int64)
    if not 0 <= connections <= len(pairs):
        raise ValueError(f"{kind} has {len(pairs)} connections; cannot enable {connections}")
    rng = numpy_rng(TAG_GRAPH_NULL, int(seed))
    qs, two = [], []
    for _ in range(samples):
        on = pairs[rng.choice(len(pairs), size=connections, replace=False)]
        adj = np.zeros((top.n_neurons, top.n_neurons), dtype=bool)
        adj[on[:, 0], on[:, 1]] = True
        qs.append(modularity(adj)[0])
        two.append(network_separators(top, adj).is_bottleneck)
    return {"connections": int(connections), "samples": int(samples), "modularity": qs,
            "two_neuron": two}


def against_null(kind: str, measures: dict, seed: int, samples: int = NULL_SAMPLES) -> dict:
    """One genome's graph measures (``graph_measures``) against ``random_graph_null`` of its
    size: the null's mean Q, the one-sided empirical p of its Q, (1 + #{null Q >= Q}) /
    (1 + samples), and the null's rate of a 2-neuron separator."""
    null = random_graph_null(kind, measures["connections"], seed, samples)
    qn = np.asarray(null["modularity"])
    # the same tolerance as modularity's own Q = 0 (the one-group split's rounding)
    above = int(np.sum(qn >= measures["modularity"] - 1e-12))
    return {"samples": int(samples), "seed": int(seed),
            "modularity_mean": float(qn.mean()) if qn.size else float("nan"),
            "modularity_p": (1 + above) / (1 + qn.size),
            "two_neuron_rate": float(np.mean(null["two_neuron"])) if qn.size else float("nan")}
