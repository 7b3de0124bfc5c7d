"""The random streams of a (seed, model): one place for how they derive from the seed.

Every stream is a ``numpy.random.Generator`` on its own ``SeedSequence(seed, spawn_key)``
(docs/decisions.md D15), so streams never overlap and each depends only on what it
names.  The experiment lanes and the public :class:`terl.TERL` agent draw from the same
streams: an agent built with the same seed and model as a lane starts from the same
weights and makes the same noise draws.
"""

from __future__ import annotations

import numpy as np

from .config import LANE_MODELS


def env_generator(seed: int) -> np.random.Generator:
    """Learning-trial start postures (and nothing else): shared by every model of a seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))


def agent_generator(seed: int, model: str) -> np.random.Generator:
    """The agent's initialisation and exploration noise (eqs. 23, docs/spec.md §3)."""
    if model not in LANE_MODELS:
        raise ValueError(f"model {model!r} is not allowed: choose one of {', '.join(LANE_MODELS)}")
    return np.random.default_rng(
        np.random.SeedSequence(seed, spawn_key=(1, LANE_MODELS.index(model)))
    )


def schedule_generator(seed: int) -> np.random.Generator:
    """The task of each interleaved trial: shared by every model of a seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))


def forgetting_test_generators(seed: int, task: int):
    """(env, agent) generators of a forgetting test of ``task``: the same for every test of
    that task in the lane (and for every model), so the before and after tests replay the
    same start postures and noise draws and differ only by what the agent has learned."""
    env = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(3, task)))
    agent = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(4, task)))
    return env, agent


def restore_generators(generators, states) -> None:
    """Set each generator of ``generators`` to its state in ``states`` (``bit_generator.state``
    dicts, a checkpoint's), in place: whatever holds a generator keeps drawing from it."""
    for generator, state in zip(generators, states, strict=True):
        generator.bit_generator.state = state


def generator_states(generators) -> list[dict]:
    """The ``bit_generator.state`` of each generator (JSON-able: names and integers)."""
    return [generator.bit_generator.state for generator in generators]
