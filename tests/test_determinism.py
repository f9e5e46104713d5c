"""Exact-seed determinism: same seed, identical results on 1 and 2 threads, in any order."""

import json
import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from engine.conditions import Conditions
from engine.evaluate import evaluate_population
from engine.genome import decode, decode_population, random_population
from engine.trial import run_trial, run_trials

KIND = "bottleneck"


def population(n=24, seed=11):
    return random_population(KIND, n, np.random.default_rng(seed))


def _fields(ev):
    return (ev.fitness, ev.f_oa, ev.f_goal, ev.trial_goals, ev.trial_steps, ev.batch.exits,
            ev.batch.n_exits, ev.batch.p_first, ev.batch.f_oa_sum)


_TWO_THREADS = r"""
import json, sys
import numpy as np
from engine.evaluate import evaluate_population
from engine.genome import random_population
bits = random_population("bottleneck", 24, np.random.default_rng(11))
out = [evaluate_population("bottleneck", bits, run_seed=5, generation=3, threads=t).fitness.tolist()
       for t in (1, 2)]
print(json.dumps(out))
"""


def test_same_seed_same_fitness_on_one_and_two_threads(root):
    bits = population()
    if numba.config.NUMBA_NUM_THREADS < 2:
        # a one-core machine: ask numba for two threads in a fresh process
        env = dict(os.environ, NUMBA_NUM_THREADS="2")
        res = subprocess.run([sys.executable, "-c", _TWO_THREADS], cwd=root, env=env,
                             capture_output=True, text=True, check=True, timeout=300)
        one, two = json.loads(res.stdout.strip().splitlines()[-1])
        assert one == two
        return
    a = evaluate_population(KIND, bits, run_seed=5, generation=3, threads=1)
    b = evaluate_population(KIND, bits, run_seed=5, generation=3, threads=2)
    c = evaluate_population(KIND, bits, run_seed=5, generation=3, threads=2)
    for x, y, z in zip(_fields(a), _fields(b), _fields(c)):
        assert np.array_equal(x, y) and np.array_equal(y, z)
    # the noise is on and does matter: another generation gives other results
    d = evaluate_population(KIND, bits, run_seed=5, generation=4, threads=1)
    assert not np.array_equal(a.fitness, d.fitness)
    assert a.total_steps > 10_000


def test_permuted_population_gives_permuted_results_without_noise():
    bits = population()
    perm = np.random.default_rng(3).permutation(len(bits))
    a = evaluate_population(KIND, bits, motor_noise=False, sensor_noise=False, threads=1)
    b = evaluate_population(KIND, bits[perm], motor_noise=False, sensor_noise=False)
    assert np.array_equal(a.fitness[perm], b.fitness)
    assert np.array_equal(a.trial_steps[perm], b.trial_steps)
    assert np.array_equal(a.trial_goals[perm], b.trial_goals)


def test_permuted_trials_keep_their_seeds_and_results():
    """With noise on, a trial's result follows its (genome, seed), not its batch position."""
    bits = population(8)
    d = decode_population(KIND, bits)
    k = 40
    rng = np.random.default_rng(4)
    genome_of = rng.integers(0, len(bits), k)
    session = rng.integers(0, 12, k)
    gamma0 = np.zeros((k, 11))
    gamma0[:, 9:] = d["tn0"][genome_of, session]
    seeds = rng.integers(0, 2**63, k).astype(np.uint64)
    args = (d["tau"], d["theta"], d["w"], d["ws"])
    kw = dict(sensor_noise=True, motor_noise=True)
    a = run_trials(*args, genome_of, gamma0, seeds, Conditions(), threads=1, **kw)
    perm = rng.permutation(k)
    b = run_trials(*args, genome_of[perm], gamma0[perm], seeds[perm], Conditions(), **kw)
    for name in ("outcome", "steps", "p_first", "f_oa_sum", "n_exits", "exits"):
        assert np.array_equal(getattr(a, name)[perm], getattr(b, name)), name
    # and each equals the same trial run alone
    for q in range(0, k, 7):
        p = decode(KIND, bits[genome_of[q]])
        one = run_trial(p, session=int(session[q]) + 1, seed=int(seeds[q]), **kw)
        assert (one.outcome, one.steps) == (int(a.outcome[q]), int(a.steps[q]))
        assert one.f_oa_sum == a.f_oa_sum[q]


def test_run_trial_is_repeatable_and_seed_dependent():
    p = decode(KIND, population(1)[0])
    kw = dict(session=4, sensor_noise=True, motor_noise=True, trace=True)
    a = run_trial(p, seed=1, **kw)
    b = run_trial(p, seed=1, **kw)
    assert a.to_dict() == b.to_dict()
    c = run_trial(p, seed=2, **kw)
    n = min(a.steps, c.steps)
    assert not np.array_equal(a.trace.inputs[:n], c.trace.inputs[:n])


@pytest.mark.parametrize("threads", [1, 2])
def test_thread_count_is_restored(threads):
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("needs two numba threads")
    before = numba.get_num_threads()
    evaluate_population(KIND, population(2), threads=threads)
    assert numba.get_num_threads() == before
