"""The genetic algorithm of the paper (section 2.1, MODEL.md section 6), as plain operators.

A population matrix in, fitness in, next population out (evosax style); evaluation lives in
``engine.evaluate``. Population 80 random bit strings; the 20 best are parents (stable sort by
fitness, ties to the lower index); each makes 4 copies with independent per-bit flip
probability 0.02; the best parent's first copy is unmutated (elitism). No crossover.
A masked genome's enable bits (MODEL.md section 10) are bits like any other: drawn with the
rest of the initial population from the run seed's stream, hence 1 with probability 0.5, and
mutated at the same rate.
"""

from __future__ import annotations

import numpy as np

from .genome import n_bits
from .seeds import TAG_MUTATION, TAG_POPULATION, numpy_rng

POPULATION = 80
PARENTS = 20
CHILDREN = 4
MUTATION_RATE = 0.02


def initial_population(kind: str, run_seed: int, size: int = POPULATION) -> np.ndarray:
    """(size, n_bits) uint8 random bits from the run seed's population stream."""
    rng = numpy_rng(TAG_POPULATION, run_seed)
    return rng.integers(0, 2, size=(size, n_bits(kind)), dtype=np.uint8)


def select_parents(fitness: np.ndarray, n_parents: int = PARENTS) -> np.ndarray:
    """Indices of the ``n_parents`` fittest, best first; ties go to the lower index."""
    fitness = np.asarray(fitness, dtype=np.float64)
    if np.any(np.isnan(fitness)):
        raise ValueError("fitness contains NaN")
    return np.argsort(-fitness, kind="stable")[:n_parents]


def mutate(children: np.ndarray, rng: np.random.Generator, rate: float = MUTATION_RATE,
           keep_first: bool = True) -> np.ndarray:
    """Flip each bit with probability ``rate``; row 0 stays unmutated when ``keep_first``."""
    mask = rng.random(children.shape) < rate
    if keep_first:
        mask[0] = False
    return children ^ mask.astype(children.dtype)


def next_population(population: np.ndarray, fitness: np.ndarray, run_seed: int,
                    generation: int, children: int = CHILDREN,
                    rate: float = MUTATION_RATE) -> np.ndarray:
    """The population of generation ``generation + 1``: parent r's copies are rows
    r*children .. r*children + children - 1, parents best first; row 0 is the elite copy."""
    population = np.asarray(population, dtype=np.uint8)
    n_parents = population.shape[0] // children
    parents = select_parents(fitness, n_parents)
    kids = np.repeat(population[parents], children, axis=0)
    return mutate(kids, numpy_rng(TAG_MUTATION, run_seed, generation), rate)
