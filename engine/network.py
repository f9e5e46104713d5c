"""The CTRNN topologies and their decoded parameters (paper Eqs. 1-3, MODEL.md section 3).

    tau_i d(gamma_i)/dt = -gamma_i + sum_j w_ij A_j + sum_k ws_ik I_k
    A_j = sigma(gamma_j - theta_j),  sigma(x) = 1 / (1 + exp(-x))

integrated by forward Euler with dt = 1 control step (tau is counted in steps):
``gamma <- gamma + (-gamma + W A + Ws I) / tau``. For the leak term Euler is stable for
tau >= 0.5 and free of overshoot for tau >= 1 (the paper's lower bound); tau = 1 makes a neuron
memoryless, gamma(t+1) = W A(t) + Ws I(t). The kernel is ``engine.kernels.network_step``.

Neuron indices (0-based) and roles:

========== ============ =========== ======== ============ ========
network    motor L, R   other lower  BN1, BN2 upper hidden TN1, TN2
========== ============ =========== ======== ============ ========
bottleneck 0, 1         2, 3, 4      5, 6     7, 8         9, 10
full       0, 1         2-6 hidden   --       --           7, 8
full11     0, 1         2-8 hidden   --       --           9, 10
========== ============ =========== ======== ============ ========

Bottleneck: the lower block {0..6} and the upper block {5..10} are each fully connected
(self-connections included); they share the BN-BN weights; no weight joins lower and upper
directly: 49 + 36 - 4 = 81 weights. Fully connected: all 81; full11: all 121. Sensors feed
neurons 0-4 in every network.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .constants import N_MOTOR_INPUT_NEURONS, N_SENSORS


@dataclass(frozen=True)
class Topology:
    """A network kind: its neurons' roles and the allowed (receiving, sending) pairs."""
    kind: str
    n_neurons: int
    roles: tuple[str, ...]  # role of each neuron
    allowed: tuple[tuple[int, int], ...]  # allowed (receiving i, sending j) pairs, row-major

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
        """True when the network has bottleneck neurons, hence levels to cut."""
        return bool(self.bottleneck)

    @property
    def lower(self) -> tuple[int, ...]:
        """Lower-level neurons other than the BNs (motor and other lower)."""
        return self.neurons("motor") + self.neurons("lower")

    @property
    def upper(self) -> tuple[int, ...]:
        """Upper-level neurons other than the BNs (upper hidden and task)."""
        return self.neurons("upper") + self.neurons("task")

    def neuron_label(self, i: int) -> str:
        """A readable name of neuron ``i``: ``motor L``, ``BN1``, ``TN2``, ``lower 3``, ..."""
        role = self.roles[i]
        same = self.neurons(role)
        names = {"motor": ("motor L", "motor R"), "task": ("TN1", "TN2"),
                 "bottleneck": ("BN1", "BN2")}
        if role in names:
            return names[role][same.index(i)]
        return f"{role} {same.index(i) + 1}"


def _bottleneck() -> Topology:
    lower = range(0, 7)
    upper = range(5, 11)
    allowed = sorted({(i, j) for i in lower for j in lower} | {(i, j) for i in upper for j in upper})
    roles = ("motor",) * 2 + ("lower",) * 3 + ("bottleneck",) * 2 + ("upper",) * 2 + ("task",) * 2
    return Topology("bottleneck", 11, roles, tuple(allowed))


def _full(kind: str = "full", n: int = 9) -> Topology:
    """Every pair connected (self-connections included): motors 0-1, TNs the last two."""
    allowed = [(i, j) for i in range(n) for j in range(n)]
    roles = ("motor",) * 2 + ("hidden",) * (n - 4) + ("task",) * 2
    return Topology(kind, n, roles, tuple(allowed))


#: ``full11`` is the paper's third network (Fig. 7, "similar results"): as many neurons as the
#: bottleneck network, fully connected (121 weights); TNs 9-10, the rest hidden.
TOPOLOGIES = {"bottleneck": _bottleneck(), "full": _full(), "full11": _full("full11", 11)}
NETWORK_KINDS = tuple(TOPOLOGIES)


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
    """Decoded parameters of one genome, shapes checked once here."""

    kind: str
    tau: np.ndarray  # (N,) in steps
    theta: np.ndarray  # (N,)
    w: np.ndarray  # (N, N), w[i, j] from j into i; structurally zero outside the topology
    ws: np.ndarray  # (5, 8) sensor k into neuron i
    tn0: np.ndarray  # (12, 2) evolved TN initial states per session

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

    @property
    def topology(self) -> Topology:
        """The Topology of the network's kind."""
        return topology(self.kind)
