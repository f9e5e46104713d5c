"""The CTRNN topologies and their decoded parameters (paper Eqs. 1-3, MODEL.md sections 3, 10).

    tau_i d(gamma_i)/dt = -gamma_i + sum_j w_ij A_j + sum_k ws_ik I_k
    A_j = sigma(gamma_j - theta_j),  sigma(x) = 1 / (1 + exp(-x))

integrated by forward Euler with dt = 1 control step (tau is counted in steps):
``gamma <- gamma + (-gamma + W A + Ws I) / tau``. For the leak term Euler is stable for
tau >= 0.5 and free of overshoot for tau >= 1 (the paper's lower bound); tau = 1 makes a neuron
memoryless, gamma(t+1) = W A(t) + Ws I(t). The kernel is ``engine.kernels.network_step``.

Neuron indices (0-based) and roles:

============ ========== =========== ======== ============ ======== ============ ========
network      motor L, R other lower BN1, BN2 middle       BN3, BN4 upper hidden TN1, TN2
============ ========== =========== ======== ============ ======== ============ ========
bottleneck   0, 1       2, 3, 4     5, 6     --           --       7, 8         9, 10
full         0, 1       2-6 hidden  --       --           --       --           7, 8
full11       0, 1       2-8 hidden  --       --           --       --           9, 10
masked       0, 1       2, 3, 4     5, 6     --           --       7, 8         9, 10
three-level  0, 1       2, 3, 4     5, 6     7, 8         9, 10    11, 12       13, 14
bottleneck15 0, 1       2, 3, 4     5, 6     --           --       7-12         13, 14
============ ========== =========== ======== ============ ======== ============ ========

Bottleneck: the lower block {0..6} and the upper block {5..10} are each fully connected
(self-connections included); they share the BN-BN weights; no weight joins lower and upper
directly: 49 + 36 - 4 = 81 weights. Fully connected: all 81; full11: all 121. ``masked``: all
121 pairs in the genome, each with an enable bit (``engine.genome``); its roles are nominal
(the bottleneck network's), its levels are those that emerge in a genome's enabled
connections (``engine.graph``, ``NetworkParams.topology``). ``three-level``: the lower block
{0..6}, the middle block {5..10} and the top block {9..14}, each fully connected, the middle
sharing BN1, BN2 with the lower and BN3, BN4 with the top: 49 + 36 + 36 - 4 - 4 = 113 weights.
``bottleneck15``: the two-level network of as many neurons, lower {0..6} and upper {5..14}:
49 + 100 - 4 = 145 weights. Sensors feed neurons 0-4 in every network.

A network's *bottlenecks* (``Bottleneck``, lowest first) say what the level cuts cut: each is
a neuron pair with the other neurons of the level below it and of the level above it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .constants import N_MOTOR_INPUT_NEURONS, N_SENSORS


@dataclass(frozen=True)
class Bottleneck:
    """A neuron pair that joins two levels: the pair, and the other neurons of each level.

    Cutting the pair from ``below`` zeroes every weight between the pair and ``below`` (both
    directions); from ``above`` likewise with ``above`` (MODEL.md sections 7, 10).
    """
    neurons: tuple[int, int]
    below: tuple[int, ...]  # the level below it, the pair excepted (the motors' side)
    above: tuple[int, ...]  # the level above it, the pair excepted (the TNs' side)


#: The sides a bottleneck can be cut from (``Lesion.cut_bottlenecks`` in ``engine.trial``).
BOTTLENECK_SIDES = ("below", "above")


@dataclass(frozen=True)
class Topology:
    """A network kind: its neurons' roles, the allowed (receiving, sending) pairs, its levels.

    ``bottlenecks`` lists the fixed bottlenecks, lowest (nearest the motors) first; ``masked``
    says that every allowed pair has an enable bit in the genome, so that a genome's levels
    come from its enabled connections (``NetworkParams.topology``), not from the kind.
    """
    kind: str
    n_neurons: int
    roles: tuple[str, ...]  # role of each neuron
    allowed: tuple[tuple[int, int], ...]  # allowed (receiving i, sending j) pairs, row-major
    bottlenecks: tuple[Bottleneck, ...] = ()
    masked: bool = False

    @cached_property
    def weight_mask(self) -> np.ndarray:
        """(N, N) bool: True where w_ij may be non-zero."""
        m = np.zeros((self.n_neurons, self.n_neurons), dtype=bool)
        for i, j in self.allowed:
            m[i, j] = True
        return m

    def neurons(self, role: str) -> tuple[int, ...]:
        """Indices of the neurons with ``role``, ascending."""
        return tuple(i for i, r in enumerate(self.roles) if r == role)

    @property
    def motor(self) -> tuple[int, int]:
        """The motor neurons (left, right)."""
        return self.neurons("motor")  # type: ignore[return-value]

    @property
    def task(self) -> tuple[int, int]:
        """The task neurons (TN1, TN2)."""
        return self.neurons("task")  # type: ignore[return-value]

    @property
    def bottleneck(self) -> tuple[int, ...]:
        """The bottleneck neurons (none in a network without levels)."""
        return self.neurons("bottleneck")

    @property
    def has_levels(self) -> bool:
        """True when the network has bottlenecks, hence levels to cut and BNs to clamp."""
        return bool(self.bottlenecks)

    @property
    def lower(self) -> tuple[int, ...]:
        """Lower-level neurons other than the BNs (motor and other lower)."""
        return self.neurons("motor") + self.neurons("lower")

    @property
    def upper(self) -> tuple[int, ...]:
        """Upper-level neurons other than the BNs (upper hidden and task)."""
        return self.neurons("upper") + self.neurons("task")

    def bottleneck_label(self, b: int) -> str:
        """A readable name of bottleneck ``b`` (lowest first): its pair, ``BN1-BN2``."""
        i, j = self.bottlenecks[b].neurons
        return f"{self.neuron_label(i)}-{self.neuron_label(j)}"

    def neuron_label(self, i: int) -> str:
        """A readable name of neuron ``i``: ``motor L``, ``BN1``, ``TN2``, ``lower 3``, ..."""
        role = self.roles[i]
        same = self.neurons(role)
        names = {"motor": ("motor L", "motor R"), "task": ("TN1", "TN2"),
                 "bottleneck": ("BN1", "BN2"), "bottleneck2": ("BN3", "BN4")}
        if role in names:
            return names[role][same.index(i)]
        return f"{role} {same.index(i) + 1}"


def _blocks(*blocks: range) -> tuple[tuple[int, int], ...]:
    """The pairs (i, j) of every fully connected block, sorted (row-major, i outer)."""
    return tuple(sorted({(i, j) for b in blocks for i in b for j in b}))


def _bottleneck() -> Topology:
    roles = ("motor",) * 2 + ("lower",) * 3 + ("bottleneck",) * 2 + ("upper",) * 2 + ("task",) * 2
    levels = (Bottleneck((5, 6), (0, 1, 2, 3, 4), (7, 8, 9, 10)),)
    return Topology("bottleneck", 11, roles, _blocks(range(0, 7), range(5, 11)), levels)


def _full(kind: str = "full", n: int = 9) -> Topology:
    """Every pair connected (self-connections included): motors 0-1, TNs the last two."""
    allowed = [(i, j) for i in range(n) for j in range(n)]
    roles = ("motor",) * 2 + ("hidden",) * (n - 4) + ("task",) * 2
    return Topology(kind, n, roles, tuple(allowed))


def _masked() -> Topology:
    """The bottleneck network's 11 neurons and roles, every one of the 121 pairs maskable."""
    top = _bottleneck()
    allowed = tuple((i, j) for i in range(11) for j in range(11))
    return Topology("masked", 11, top.roles, allowed, (), masked=True)


def _three_level() -> Topology:
    """Lower {0..6}, middle {5..10}, top {9..14}: BN1, BN2 (5, 6) join lower and middle,
    BN3, BN4 (9, 10) join middle and top (MODEL.md section 10)."""
    roles = (("motor",) * 2 + ("lower",) * 3 + ("bottleneck",) * 2 + ("middle",) * 2
             + ("bottleneck2",) * 2 + ("upper",) * 2 + ("task",) * 2)
    levels = (Bottleneck((5, 6), (0, 1, 2, 3, 4), (7, 8, 9, 10)),
              Bottleneck((9, 10), (5, 6, 7, 8), (11, 12, 13, 14)))
    allowed = _blocks(range(0, 7), range(5, 11), range(9, 15))
    return Topology("three-level", 15, roles, allowed, levels)


def _bottleneck15() -> Topology:
    """The two-level bottleneck network with three-level's 15 neurons: lower {0..6}, upper
    {5..14}, BN1, BN2 (5, 6) shared."""
    roles = ("motor",) * 2 + ("lower",) * 3 + ("bottleneck",) * 2 + ("upper",) * 6 + ("task",) * 2
    levels = (Bottleneck((5, 6), (0, 1, 2, 3, 4), tuple(range(7, 15))),)
    return Topology("bottleneck15", 15, roles, _blocks(range(0, 7), range(5, 15)), levels)


#: ``full11`` is the paper's third network (Fig. 7, "similar results"): as many neurons as the
#: bottleneck network, fully connected (121 weights); TNs 9-10, the rest hidden. ``masked``,
#: ``three-level`` and ``bottleneck15`` are MODEL.md section 10's (``full11`` is also the fully
#: connected network of the nearest weight count to three-level's, and of its genome length).
TOPOLOGIES = {"bottleneck": _bottleneck(), "full": _full(), "full11": _full("full11", 11),
              "masked": _masked(), "three-level": _three_level(),
              "bottleneck15": _bottleneck15()}
NETWORK_KINDS = tuple(TOPOLOGIES)
#: Each kind in a few words, for menus (MODEL.md sections 3 and 10 define them).
NETWORK_LABELS = {
    "bottleneck": "bottleneck (11 neurons, two levels)",
    "full": "fully connected (9 neurons)",
    "full11": "fully connected, 11 neurons",
    "masked": "masked (11 neurons, evolvable connections)",
    "three-level": "three levels (15 neurons, two bottleneck pairs)",
    "bottleneck15": "bottleneck, 15 neurons (two levels)",
}
assert set(NETWORK_LABELS) == set(NETWORK_KINDS)
#: The most bottlenecks a network of any kind has (a masked genome's levels emerge as one at
#: most): the bound of a bottleneck index (``Lesion.cut_bottlenecks``, a BN clamp's pair).
MAX_BOTTLENECKS = max(len(t.bottlenecks) for t in TOPOLOGIES.values())


class NetworkKindError(ValueError):
    """A network kind that does not exist."""
    pass


def topology(kind: str) -> Topology:
    """The Topology of network ``kind``; NetworkKindError if there is none."""
    try:
        return TOPOLOGIES[kind]
    except KeyError:
        raise NetworkKindError(
            f"unknown network kind {kind!r}; choose one of {', '.join(NETWORK_KINDS)}") from None


@dataclass(frozen=True)
class NetworkParams:
    """Decoded parameters of one genome, shapes checked once here.

    ``enabled`` is the (N, N) mask of the connections that are on: a masked genome's enable
    bits (given, or else read as ``w != 0``); None for the other kinds, whose connections are
    their topology's. Off connections have weight 0.
    """

    kind: str
    tau: np.ndarray  # (N,) in steps
    theta: np.ndarray  # (N,)
    w: np.ndarray  # (N, N), w[i, j] from j into i; structurally zero outside the topology
    ws: np.ndarray  # (5, 8) sensor k into neuron i
    tn0: np.ndarray  # (12, 2) evolved TN initial states per session
    enabled: np.ndarray | None = None  # (N, N) bool, masked networks only

    def __post_init__(self) -> None:
        top = topology(self.kind)
        n = top.n_neurons
        for name, shape in (("tau", (n,)), ("theta", (n,)), ("w", (n, n)),
                            ("ws", (N_MOTOR_INPUT_NEURONS, N_SENSORS))):
            a = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if a.shape != shape:
                raise ValueError(f"{name} has shape {a.shape}, expected {shape}")
            object.__setattr__(self, name, a)
        tn0 = np.ascontiguousarray(self.tn0, dtype=np.float64)
        if tn0.ndim != 2 or tn0.shape[1] != 2:
            raise ValueError(f"tn0 has shape {tn0.shape}, expected (sessions, 2)")
        object.__setattr__(self, "tn0", tn0)
        if np.any(self.w[~top.weight_mask] != 0):
            raise ValueError(f"w has weights outside the {self.kind} topology")
        if np.any(self.tau < 0.5):
            raise ValueError("tau below 0.5 steps makes forward Euler unstable")
        if self.enabled is None and top.masked:
            object.__setattr__(self, "enabled", self.w != 0)
        if self.enabled is not None:
            if not top.masked:
                raise ValueError(f"the {self.kind} network has no enable bits")
            e = np.ascontiguousarray(self.enabled, dtype=np.bool_)
            if e.shape != (n, n):
                raise ValueError(f"enabled has shape {e.shape}, expected {(n, n)}")
            if np.any(self.w[~e] != 0):
                raise ValueError("w has weights on connections that are off")
            object.__setattr__(self, "enabled", e)

    @property
    def connections(self) -> np.ndarray:
        """(N, N) bool: the connections that are on (for a fixed kind, its topology's)."""
        return self.enabled if self.enabled is not None else topology(self.kind).weight_mask

    @cached_property
    def topology(self) -> Topology:
        """The Topology of the network's kind; for a masked genome, with the levels that
        emerged in its enabled connections (``engine.graph.genome_topology``)."""
        top = topology(self.kind)
        if not top.masked:
            return top
        from .graph import genome_topology
        return genome_topology(top, self.connections)
