"""`TaskReplayBuffer`: an SB3 replay buffer in which a task sampler's weights act on training.

The buffer sees every transition with its episode's ticket (from `infos`, see
`pdts.integrations.gymnasium.TaskSlotWrapper`). For a sampler that returns weights other than 1
(`sampler.returns_weights`: DRM, GDRM) it *holds* each episode's transitions aside until the
episode's batch is judged by `sampler.update`; then episodes with weight 0 are dropped (DRM: the
better half is never learned from) and the others enter the buffer with their weight. ERM, MPTS
and PDTS transitions enter at once.

Weighted transitions are sampled with probability proportional to their weight (exact rejection
sampling), which in expectation equals a weight-scaled loss, for the critic *and* the actor. (The
authors' GDRM scaled only the actor loss, per minibatch, with softmax(+eta*return) over the
minibatch; ours is the per-task softmax(eta * risk) of the paper, risk = -return.)

Minibatch indices come from the buffer's own generator (`seed=`, or seeded by
`TaskSamplingCallback` from the model's seed), never from NumPy's global RNG as in SB3's own
buffers; it is pickled with the buffer, so `save_replay_buffer`/`load_replay_buffer` continue the
same stream.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer

from pdts.errors import InputDataError
from pdts.feeding import TICKET_KEY, UNTRACKED
from pdts.seeding import SeedLike, numpy_rng, seed_sequence

__all__ = ["TaskReplayBuffer"]


class TaskReplayBuffer(ReplayBuffer):
    """An SB3 `ReplayBuffer` that learns only from judged episodes, with per-transition weights.

    Pass it as `replay_buffer_class=TaskReplayBuffer`; the callback configures it. Storage is
    flat (one row per transition, whatever `n_envs`), so held episodes can be committed later.

    Attributes:
        hold: hold tracked episodes until `judge` (set by the callback).
        seeded: whether the sampling generator was seeded (`seed=` or `seed()`); otherwise it
            draws from fresh OS entropy until the callback seeds it.
        num_seen / num_committed / num_dropped: transitions given to `add` / that entered the
            buffer / that were dropped (weight 0 or discarded).
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space,
                 action_space: spaces.Space, device: torch.device | str = "auto",
                 n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, hold: bool = False,
                 seed: SeedLike = None, sb3_global_rng: bool = False) -> None:
        if optimize_memory_usage:
            raise InputDataError("TaskReplayBuffer does not support optimize_memory_usage=True")
        super().__init__(buffer_size, observation_space, action_space, device, n_envs=1,
                         optimize_memory_usage=False,
                         handle_timeout_termination=handle_timeout_termination)
        self.source_envs = int(n_envs)
        self.hold = bool(hold)
        self.sb3_global_rng = bool(sb3_global_rng)
        self.seed(seed)
        self.weights = np.zeros(self.buffer_size, dtype=np.float64)
        self._held: dict[int, list[tuple[Any, ...]]] = {}
        self._verdicts: dict[int, float] = {}  # judged tickets whose last row is still to come
        self._weighted = False
        self._wmax = 1.0
        self.num_seen = 0
        self.num_committed = 0
        self.num_dropped = 0

    def seed(self, seed: SeedLike) -> None:
        """Restart the minibatch sampling stream from `seed` (None: fresh OS entropy)."""
        if self.sb3_global_rng:
            self._rng, self.seeded = _GlobalStream(), True
            return
        self._rng = numpy_rng(seed_sequence(seed))
        self.seeded = seed is not None

    def __setstate__(self, state: dict[str, Any]) -> None:
        state.setdefault("sb3_global_rng", False)
        self.__dict__.update(state)
        if "_rng" not in state:  # pickled before the buffer had its own generator
            self.seed(None)
            self.seeded = False

    @property
    def num_held(self) -> int:
        return sum(len(rows) for rows in self._held.values())

    @property
    def held_tickets(self) -> list[int]:
        return sorted(self._held)

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        n = len(infos)
        obs = np.asarray(obs).reshape((n, *self.obs_shape))
        next_obs = np.asarray(next_obs).reshape((n, *self.obs_shape))
        action = np.asarray(action).reshape((n, self.action_dim))
        reward = np.asarray(reward).reshape(n)
        done = np.asarray(done).reshape(n)
        for i in range(n):
            info = infos[i]
            row = (obs[i].copy(), next_obs[i].copy(), action[i].copy(), float(reward[i]),
                   float(done[i]), float(bool(info.get("TimeLimit.truncated", False))))
            self.num_seen += 1
            ticket = int(info.get(TICKET_KEY, UNTRACKED))
            if ticket in self._verdicts:
                weight = self._verdicts[ticket]
                if done[i]:
                    del self._verdicts[ticket]
                self._resolve([row], weight)
            elif self.hold and ticket != UNTRACKED:
                self._held.setdefault(ticket, []).append(row)
            else:
                self._commit(row, 1.0)

    def judge(self, tickets: Iterable[int], weights: Iterable[float]) -> None:
        """Commit the held episodes of `tickets` with `weights` (weight 0: drop them)."""
        for ticket, weight in zip(tickets, weights):
            ticket, weight = int(ticket), float(weight)
            if not math.isfinite(weight) or weight < 0:
                raise InputDataError(f"weights must be finite and >= 0; got {weight!r}")
            rows = self._held.pop(ticket, [])
            if not rows or not rows[-1][4]:
                # the episode's last transition is stored after the callback runs: apply later
                self._verdicts[ticket] = weight
            self._resolve(rows, weight)

    def discard(self, tickets: Iterable[int]) -> int:
        """Drop everything held for `tickets` (episodes cut short); returns the rows dropped."""
        dropped = 0
        for ticket in tickets:
            dropped += len(self._held.pop(int(ticket), []))
            self._verdicts.pop(int(ticket), None)
        self.num_dropped += dropped
        return dropped

    def _resolve(self, rows: list[tuple[Any, ...]], weight: float) -> None:
        if weight > 0:
            for row in rows:
                self._commit(row, weight)
        else:
            self.num_dropped += len(rows)

    def _commit(self, row: tuple[Any, ...], weight: float) -> None:
        obs, next_obs, action, reward, done, timeout = row
        p = self.pos
        self.observations[p, 0] = obs
        self.next_observations[p, 0] = next_obs
        self.actions[p, 0] = action
        self.rewards[p, 0] = reward
        self.dones[p, 0] = done
        if self.handle_timeout_termination:
            self.timeouts[p, 0] = timeout
        self.weights[p] = weight
        if weight != 1.0:
            self._weighted = True
        self._wmax = max(self._wmax, weight)
        self.num_committed += 1
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0
            self._wmax = float(self.weights.max())  # tighten the rejection bound once per lap

    def sample_indices(self, batch_size: int) -> np.ndarray:
        """Indices drawn with probability proportional to their weight (uniform if all are 1),
        from the buffer's own generator."""
        upper = self.buffer_size if self.full else self.pos
        if upper == 0:
            raise InputDataError(
                "the replay buffer holds no transitions yet (episodes are held until their batch "
                "is judged); gate training with TaskSamplingCallback(learning_starts=...)"
            )
        if not self._weighted:
            return self._rng.integers(0, upper, size=batch_size)
        valid = self.weights[:upper]
        if not (valid > 0).any():
            raise InputDataError("every stored transition has weight 0")
        wmax = max(self._wmax, 1e-300)
        out: list[np.ndarray] = []
        need = batch_size
        while need > 0:
            cand = self._rng.integers(0, upper, size=max(2 * need, 16))
            accepted = cand[self._rng.random(cand.shape[0]) * wmax < valid[cand]]
            out.append(accepted[:need])
            need -= out[-1].shape[0]
        return np.concatenate(out)

    def sample(self, batch_size: int, env: Any = None) -> Any:
        return self._get_samples(self.sample_indices(batch_size), env=env)


class _GlobalStream:
    """NumPy's global stream behind the Generator methods the buffer uses.

    The one deliberate use of global `np.random` in pdts: SB3's own buffers and TD3's action
    noise draw from it in turn (SB3 seeds it), so `sb3_global_rng=True` reproduces results
    published with SB3-style buffers exactly (the DR paper presets; tested in
    tests/integrations/sb3/test_sb3_buffer.py).
    """

    @staticmethod
    def integers(low: int, high: int, size: int) -> np.ndarray:
        return np.random.randint(low, high, size=size)

    @staticmethod
    def random(size: int) -> np.ndarray:
        return np.random.random(size)
