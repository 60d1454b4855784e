"""Per-object random streams.

Every stochastic object in pdts owns its generators, built once from a user `seed`. Independent
sub-streams (candidate pools, model initialisation, posterior draws, ...) are spawned from one
`numpy.random.SeedSequence`, so adding a consumer never shifts the others, and nothing ever touches
the global NumPy or torch RNGs.
"""

from __future__ import annotations

from typing import Union

import numpy as np
import torch

from pdts.errors import InputDataError

SeedLike = Union[int, np.random.SeedSequence, None]


def seed_sequence(seed: SeedLike) -> np.random.SeedSequence:
    """Turn a user seed into a `SeedSequence` (None draws fresh OS entropy)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if seed is None:
        return np.random.SeedSequence()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputDataError(f"`seed` must be a non-negative integer or None; got {seed!r}")
    return np.random.SeedSequence(int(seed))


def spawn(seed: SeedLike, n: int) -> list[np.random.SeedSequence]:
    """`n` independent child sequences of `seed`."""
    return seed_sequence(seed).spawn(n)


def copy_sequence(seq: np.random.SeedSequence) -> np.random.SeedSequence:
    """A `SeedSequence` in the same state as `seq`: spawning from the copy gives the children
    `seq` would give next, and leaves `seq` as it was (spawning mutates a sequence, so models
    handed one shared object would each get a different stream)."""
    return np.random.SeedSequence(seq.entropy, spawn_key=seq.spawn_key,
                                  n_children_spawned=seq.n_children_spawned)


def numpy_rng(seq: np.random.SeedSequence) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(seq))


def torch_generator(seq: np.random.SeedSequence) -> torch.Generator:
    generator = torch.Generator()
    generator.manual_seed(int(seq.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)))
    return generator
