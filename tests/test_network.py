"""The network step against hand-computed values (a 2-neuron network) and its properties."""

import math

import numpy as np
import pytest

from engine import kernels as K
from engine.network import NetworkParams, topology


def sigma(x):
    return 1.0 / (1.0 + math.exp(-x))


def two_neurons(tau, theta, w, ws, gamma):
    gamma = np.array(gamma, dtype=float)
    theta = np.array(theta, dtype=float)
    act = 1.0 / (1.0 + np.exp(-(gamma - theta)))
    return (gamma, act, 1.0 / np.array(tau, dtype=float), theta, np.array(w, dtype=float),
            np.array(ws, dtype=float))


NO_CLAMP = (np.zeros(2, np.bool_), np.zeros(2))


def test_first_step_by_hand():
    # gamma = 0, theta = 0: A = (0.5, 0.5). Neuron 0 (tau 1) takes sensor 0 with weight 2.
    # gamma0' = 0 + (-0 + 1*0.5 - 2*0.5 + 2*0.25) / 1 = 0
    # gamma1' = 0 + (-0 + 0.5*0.5 + 0*0.5) / 2 = 0.125   (neuron 1 has no sensor input)
    gamma, act, tau_inv, theta, w, ws = two_neurons(
        [1.0, 2.0], [0.0, 0.0], [[1.0, -2.0], [0.5, 0.0]], [[2.0, 0.0, 0.0]], [0.0, 0.0])
    inputs = np.array([0.25, 0.9, 0.9])
    K.network_step(gamma, act, tau_inv, theta, w, ws, inputs, *NO_CLAMP)
    assert gamma[0] == 0.0
    assert gamma[1] == 0.125
    assert act[0] == 0.5
    assert act[1] == pytest.approx(1.0 / (1.0 + math.exp(-0.125)), abs=1e-15)
    # second step: A = (0.5, 0.531209...)
    a1 = 1.0 / (1.0 + math.exp(-0.125))
    K.network_step(gamma, act, tau_inv, theta, w, ws, inputs, *NO_CLAMP)
    assert gamma[0] == pytest.approx(0.5 - 2.0 * a1 + 0.5, abs=1e-15)
    assert gamma[1] == pytest.approx(0.125 + (-0.125 + 0.25) / 2.0, abs=1e-15)


def test_ten_steps_against_the_explicit_formula():
    tau = [1.0, 5.0]
    theta = [0.3, -0.2]
    w = [[0.7, -1.3], [2.1, 0.4]]
    ws = [[1.5, -0.5], [0.0, 2.0]]  # both neurons take both inputs
    gamma, act, tau_inv, th, wa, wsa = two_neurons(tau, theta, w, ws, [0.5, -1.0])
    g = [0.5, -1.0]
    for t in range(10):
        inputs = np.array([0.1 * t, 1.0 - 0.05 * t])
        a = [sigma(g[0] - theta[0]), sigma(g[1] - theta[1])]
        g = [g[i] + (-g[i] + w[i][0] * a[0] + w[i][1] * a[1] + ws[i][0] * inputs[0]
                     + ws[i][1] * inputs[1]) / tau[i] for i in range(2)]
        K.network_step(gamma, act, tau_inv, th, wa, wsa, inputs, *NO_CLAMP)
        assert gamma == pytest.approx(g, rel=1e-13, abs=1e-13)
        assert act == pytest.approx([sigma(g[0] - theta[0]), sigma(g[1] - theta[1])],
                                    rel=1e-13)


def test_tau_one_is_memoryless():
    # Neuron 0 has tau = 1 and no self-connection: its next gamma is W A + Ws I of the
    # current activities and inputs, whatever its own gamma was. Neuron 1 (tau = 8) keeps
    # part of its past.
    w = [[0.0, 1.7], [0.9, -0.4]]
    ws = [[0.8, -2.0, 0.0]]
    inputs = np.array([0.6, 0.3, 0.0])
    act = np.array([0.35, 0.8])
    results = []
    for own_past in (-7.0, 0.0, 3.5):
        gamma, _, tau_inv, theta, wa, wsa = two_neurons([1.0, 8.0], [0.0, 0.0], w, ws,
                                                        [own_past, own_past])
        a = act.copy()
        K.network_step(gamma, a, tau_inv, theta, wa, wsa, inputs, *NO_CLAMP)
        results.append(gamma.copy())
    results = np.array(results)
    expected0 = 1.7 * 0.8 + 0.8 * 0.6 - 2.0 * 0.3
    assert results[:, 0] == pytest.approx([expected0] * 3, abs=1e-12)
    # the slow neuron remembers: gamma1' = g + (-g + 0.9*0.35 - 0.4*0.8) / 8
    for past, g1 in zip((-7.0, 0.0, 3.5), results[:, 1]):
        assert g1 == pytest.approx(past + (-past + 0.9 * 0.35 - 0.4 * 0.8) / 8.0, abs=1e-12)
    assert np.ptp(results[:, 1]) > 1.0


def test_clamped_neurons_hold_their_value():
    gamma, act, tau_inv, theta, w, ws = two_neurons(
        [1.0, 3.0], [0.1, -0.1], [[1.0, -1.0], [2.0, 1.0]], [[1.0]], [0.0, 0.0])
    mask = np.array([False, True])
    val = np.array([0.0, 4.0])
    for _ in range(5):
        K.network_step(gamma, act, tau_inv, theta, w, ws, np.array([0.5]), mask, val)
        assert gamma[1] == 4.0
        assert act[1] == sigma(4.0 - -0.1)
    assert gamma[0] != 0.0


def test_euler_is_free_of_overshoot_for_tau_at_least_one():
    # a lone neuron with a constant drive x relaxes to x monotonically for tau >= 1
    for tau in (1.0, 1.5, 10.0, 70.0):
        gamma = np.array([-5.0])
        theta = np.zeros(1)
        act = 1.0 / (1.0 + np.exp(-gamma))
        x = 2.0
        traj = []
        for _ in range(400):
            K.network_step(gamma, act, np.array([1.0 / tau]), theta, np.zeros((1, 1)),
                           np.array([[x]]), np.array([1.0]), np.zeros(1, np.bool_), np.zeros(1))
            traj.append(gamma[0])
        traj = np.array(traj)
        assert np.all(np.diff(traj) >= 0) and np.all(traj <= x + 1e-12)


def test_network_params_check_topology_and_tau():
    top = topology("bottleneck")
    n = top.n_neurons
    good = dict(kind="bottleneck", tau=np.ones(n), theta=np.zeros(n), w=np.zeros((n, n)),
                ws=np.zeros((5, 8)), tn0=np.zeros((12, 2)))
    NetworkParams(**good)
    w = np.zeros((n, n))
    w[2, 8] = 1.0  # lower -> upper hidden: not a bottleneck weight
    with pytest.raises(ValueError, match="outside the bottleneck topology"):
        NetworkParams(**{**good, "w": w})
    with pytest.raises(ValueError, match="tau below 0.5"):
        NetworkParams(**{**good, "tau": np.full(n, 0.4)})
    with pytest.raises(ValueError, match="shape"):
        NetworkParams(**{**good, "ws": np.zeros((4, 8))})
