"""Stable-Baselines3 integration: a callback that samples each episode's task and makes the
sampler's weights act on training (TD3/SAC/DDPG through a replay buffer; PPO/A2C tasks only).

    from stable_baselines3 import TD3
    from pdts.integrations.sb3 import TaskReplayBuffer, TaskSamplingCallback, make_task_vec_env

    venv = make_task_vec_env(lambda: gymnasium.make("pdts/PusherDR-v0"), n_envs=10)
    model = TD3("MlpPolicy", venv, replay_buffer_class=TaskReplayBuffer, learning_starts=0)
    callback = TaskSamplingCallback(pdts.PDTS(space, 100), learning_starts=1000)
    model.learn(200_000, callback=callback)

How a task reaches the right episode (the one-step delay). SB3's `DummyVecEnv`/`SubprocVecEnv`
reset a sub-env *inside* `step()`, in the same call that reports `done`; a callback only runs
after that call. Setting the next task when the callback sees `done` (with `env_method
("set_task")` or `set_options`) is therefore one episode late: the episode that has just begun
already runs the old task, and a task applied at once would switch physics mid-episode. Here every
sub-env is wrapped in `TaskSlotWrapper`, whose deck always holds the *next* episode's task: the
auto-reset inside `step()` takes it, and the callback, seeing `done`, puts the following task on
deck (`env_method("pdts_swap_deck", ..., indices=[i])`, which also returns the ticket of the
episode now running, so a mismatch is caught). The first episodes need tasks before `learn`
starts, so on training start the callback fills every deck and resets the vector env itself (and
refreshes the model's `_last_obs`). Returns come from the wrapper's own accounting
(`info["pdts_return"]`, the undiscounted sum of the env's rewards; no `Monitor` needed).

How the weights act (off-policy, with `replay_buffer_class=TaskReplayBuffer`):

- The buffer sees every transition with its episode's ticket (from `infos`). For a sampler that
  can return weights other than 1 (DRM, GDRM, custom samplers; not ERM, MPTS, PDTS) it *holds*
  each episode's transitions aside until the episode's batch is judged by `sampler.update`; then
  episodes with weight 0 are dropped (DRM: the better half is never learned from) and the others
  enter the buffer with their weight. ERM/MPTS/PDTS transitions enter at once.
- Weighted transitions are sampled with probability proportional to their weight (exact
  rejection sampling), which in expectation equals a weight-scaled loss, for the critic *and* the
  actor. (The authors' GDRM scaled only the actor loss, per minibatch, with softmax(+eta*return)
  over the minibatch; ours is the per-task softmax(eta * risk) of the paper, risk = -return.)
- Updates follow the transitions that entered training: before `learning_starts` transitions
  are in the buffer the model makes no gradient step, then `updates_per_transition` gradient
  steps per entered transition (default `gradient_steps / (train_freq * n_envs)`, i.e. exactly
  SB3's own schedule when every transition enters at once). DRM's kept episodes enter in bursts
  when a batch is judged, and get their share of updates then, as in the authors' DRM block.
  The callback sets `model.gradient_steps` before each training phase for this. The model's own
  `learning_starts` is left alone; it still decides SB3's uniform-random warm-up actions (set it
  to 0 for TD3 to explore with policy + noise from the start, like the authors).

Step accounting: `env_steps_total` counts every environment transition; `env_steps_trained` counts
transitions that entered the replay buffer (DRM: about half of the total). On-policy algorithms
(PPO) get tasks and feed the sampler, but weights do not act on their rollout buffer (a warning is
issued for DRM/GDRM).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from pdts.errors import InputDataError, MissingDependencyError
from pdts.integrations.gymnasium import (
    DONE_KEY,
    LENGTH_KEY,
    RETURN_KEY,
    TICKET_KEY,
    UNTRACKED,
    CompletedBatch,
    TaskFeeder,
    check_task_slots,
    task_env_fns,
)
from pdts.samplers.base import TaskSampler
from pdts.samplers.baselines import ERM
from pdts.samplers.model_based import ModelBasedSampler
from pdts.seeding import SeedLike

try:
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
except ImportError as exc:  # pragma: no cover
    raise MissingDependencyError(
        "pdts.integrations.sb3 needs stable-baselines3>=2.3: pip install 'pdts[gym]'"
    ) from exc

__all__ = ["TaskReplayBuffer", "TaskSamplingCallback", "make_task_vec_env", "sampler_weights_act"]


def sampler_weights_act(sampler: TaskSampler) -> bool:
    """Whether `sampler.update` may return weights other than 1 (then episodes are held until
    judged). ERM and the model-based samplers always return ones."""
    return not isinstance(sampler, (ERM, ModelBasedSampler))


def make_task_vec_env(make_env: Callable[[], Any], n_envs: int,
                      vec_env_cls: type[VecEnv] = DummyVecEnv, **vec_env_kwargs: Any) -> VecEnv:
    """An SB3 VecEnv of `n_envs` sub-envs `TaskSlotWrapper(make_env())`."""
    return vec_env_cls(task_env_fns(make_env, n_envs), **vec_env_kwargs)


class TaskReplayBuffer(ReplayBuffer):
    """An SB3 `ReplayBuffer` that learns only from judged episodes, with per-transition weights.

    Pass it as `replay_buffer_class=TaskReplayBuffer`; the callback configures it. Storage is
    flat (one row per transition, whatever `n_envs`), so held episodes can be committed later.

    Attributes:
        hold: hold tracked episodes until `judge` (set by the callback).
        num_seen / num_committed / num_dropped: transitions given to `add` / that entered the
            buffer / that were dropped (weight 0 or discarded).
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space,
                 action_space: spaces.Space, device: torch.device | str = "auto",
                 n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, hold: bool = False) -> None:
        if optimize_memory_usage:
            raise InputDataError("TaskReplayBuffer does not support optimize_memory_usage=True")
        super().__init__(buffer_size, observation_space, action_space, device, n_envs=1,
                         optimize_memory_usage=False,
                         handle_timeout_termination=handle_timeout_termination)
        self.source_envs = int(n_envs)
        self.hold = bool(hold)
        self.weights = np.zeros(self.buffer_size, dtype=np.float64)
        self._held: dict[int, list[tuple[Any, ...]]] = {}
        self._verdicts: dict[int, float] = {}  # judged tickets whose last row is still to come
        self._weighted = False
        self._wmax = 1.0
        self.num_seen = 0
        self.num_committed = 0
        self.num_dropped = 0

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
        """Indices drawn with probability proportional to their weight (uniform if all are 1);
        uses NumPy's global RNG, like SB3's own buffers."""
        upper = self.buffer_size if self.full else self.pos
        if upper == 0:
            raise InputDataError(
                "the replay buffer holds no transitions yet (episodes are held until their batch "
                "is judged); gate training with TaskSamplingCallback(learning_starts=...)"
            )
        if not self._weighted:
            return np.random.randint(0, upper, size=batch_size)
        valid = self.weights[:upper]
        if not (valid > 0).any():
            raise InputDataError("every stored transition has weight 0")
        wmax = max(self._wmax, 1e-300)
        out: list[np.ndarray] = []
        need = batch_size
        while need > 0:
            cand = np.random.randint(0, upper, size=max(2 * need, 16))
            accepted = cand[np.random.random(cand.shape[0]) * wmax < valid[cand]]
            out.append(accepted[:need])
            need -= out[-1].shape[0]
        return np.concatenate(out)

    def sample(self, batch_size: int, env: Any = None) -> Any:
        return self._get_samples(self.sample_indices(batch_size), env=env)


class TaskSamplingCallback(BaseCallback):
    """Drive an SB3 model's episodes with a pdts sampler (see the module docstring).

    Args:
        sampler: a `TaskSampler` or a prepared `TaskFeeder`.
        learning_starts: no gradient step before this many transitions are in the replay buffer
            (default: the model's `learning_starts`). Off-policy only.
        updates_per_transition: gradient steps per transition entering the buffer (default
            `gradient_steps / (train_freq * n_envs)`; `gradient_steps=-1` means 1).
        hold: hold episodes until judged (default: `sampler_weights_act(sampler)`).
        warmup_steps, seed: for the `TaskFeeder` built from `sampler` (uniform tasks for the first
            `warmup_steps` transitions).
        env_seed: seed the vector env (`venv.seed(env_seed)`) before the callback's first reset.

    Attributes:
        feeder: the `TaskFeeder`; `feeder.last_batch` is the last judged batch.
        env_steps_total, env_steps_trained: see the module docstring.
        episode_returns: returns of finished tracked episodes, in order (cleared by the user).
    """

    def __init__(self, sampler: TaskSampler | TaskFeeder, *, learning_starts: int | None = None,
                 updates_per_transition: float | None = None, hold: bool | None = None,
                 warmup_steps: int = 0, seed: SeedLike = None, env_seed: int | None = None,
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        if isinstance(sampler, TaskFeeder):
            self.feeder = sampler
        else:
            self.feeder = TaskFeeder(sampler, warmup_steps=warmup_steps, seed=seed)
        if learning_starts is not None and (isinstance(learning_starts, bool) or int(
                learning_starts) != learning_starts or learning_starts < 0):
            raise InputDataError(f"`learning_starts` must be an integer >= 0; got "
                                 f"{learning_starts!r}")
        if updates_per_transition is not None and not updates_per_transition >= 0:
            raise InputDataError(f"`updates_per_transition` must be >= 0; got "
                                 f"{updates_per_transition!r}")
        self.learning_starts = learning_starts
        self.updates_per_transition = updates_per_transition
        self.hold = sampler_weights_act(self.feeder.sampler) if hold is None else bool(hold)
        self.env_seed = env_seed
        self.env_steps_total = 0
        self.episode_returns: list[float] = []
        self._primed = False
        self._current: list[int] = []
        self._deck: list[int] = []
        self._owed = 0.0
        self._last_committed = 0
        self._trained_other = 0  # env_steps_trained without a TaskReplayBuffer
        self._discard_on_start: list[int] = []
        self.feeder.add_listener(self._on_batch)

    # ---------------------------------------------------------------- accounting
    @property
    def sampler(self) -> TaskSampler:
        return self.feeder.sampler

    @property
    def task_buffer(self) -> TaskReplayBuffer | None:
        model = getattr(self, "model", None)  # set by init_callback (learn, or the user)
        buffer = getattr(model, "replay_buffer", None)
        return buffer if isinstance(buffer, TaskReplayBuffer) else None

    @property
    def env_steps_trained(self) -> int:
        buffer = self.task_buffer
        return int(buffer.num_committed) if buffer is not None else self._trained_other

    # ---------------------------------------------------------------- SB3 hooks
    def _on_training_start(self) -> None:
        venv = self.training_env
        buffer = getattr(self.model, "replay_buffer", None)
        if buffer is not None:
            if isinstance(buffer, TaskReplayBuffer):
                buffer.hold = self.hold
                if self._discard_on_start:
                    buffer.discard(self._discard_on_start)
            elif self.hold:
                raise InputDataError(
                    f"sampler {self.sampler.name!r} returns training weights: build the model "
                    "with replay_buffer_class=pdts.integrations.sb3.TaskReplayBuffer so they act"
                )
        elif self.hold:
            algo = type(self.model).__name__
            warnings.warn(
                f"sampler {self.sampler.name!r} returns training weights, but {algo} has no "
                "replay buffer: tasks are sampled and the sampler is updated, but the weights do "
                "not act on on-policy training", stacklevel=2)
        self._discard_on_start = []
        if buffer is not None:
            if not hasattr(self, "_base_gradient_steps"):
                self._base_gradient_steps = int(self.model.gradient_steps)
            if self.learning_starts is None:
                self.learning_starts = int(self.model.learning_starts)
        if self._primed and list(venv.env_method("pdts_current_ticket")) != self._current:
            # the env was reset behind the callback's back (e.g. learn(reset_num_timesteps=True)):
            # the cut episodes and the consumed decks go back to the queue, then prime again
            cut = [t for t in self._current + self._deck if t != UNTRACKED]
            self.feeder.abandon(cut)
            if isinstance(buffer, TaskReplayBuffer):
                buffer.discard(cut)
            self._primed = False
        if not self._primed:
            self._prime(venv)

    def _prime(self, venv: VecEnv) -> None:
        check_task_slots(venv.get_attr)
        n = venv.num_envs
        self._current = [UNTRACKED] * n
        self._deck = [UNTRACKED] * n
        for i in range(n):
            self._put_on_deck(venv, i)
        if self.env_seed is not None:
            venv.seed(int(self.env_seed))
        obs = venv.reset()
        for i in range(n):
            self._begin(i)
            self._put_on_deck(venv, i, expect=self._current[i])
        model = self.model
        model._last_obs = obs
        model._last_episode_starts = np.ones((n,), dtype=bool)
        normalizer = getattr(model, "_vec_normalize_env", None)
        if normalizer is not None:
            model._last_original_obs = normalizer.get_original_obs()
        noise = getattr(model, "action_noise", None)
        if noise is not None:
            noise.reset()
        self._primed = True

    def _begin(self, i: int) -> None:
        ticket = self._deck[i]
        self.feeder.start(ticket)
        self._current[i] = ticket
        self._deck[i] = UNTRACKED

    def _put_on_deck(self, venv: VecEnv, i: int, expect: int | None = None) -> None:
        ticket, task = self.feeder.issue()
        running = venv.env_method("pdts_swap_deck", ticket, task, indices=[i])[0]
        self._deck[i] = ticket
        if expect is not None and running != expect:
            raise RuntimeError(
                f"sub-env {i} runs ticket {running} but the callback expected {expect}: a reset "
                "happened outside the callback's knowledge (tasks would arrive one episode late)"
            )

    def _on_step(self) -> bool:
        dones = np.asarray(self.locals["dones"])
        infos = self.locals["infos"]
        n = dones.shape[0]
        self.env_steps_total += n
        if self.task_buffer is None:
            self._trained_other += n
        self.feeder.count_steps(n)
        venv = self.training_env
        for i in np.flatnonzero(dones):
            info = infos[i]
            ticket = int(info.get(DONE_KEY, UNTRACKED))
            if ticket != self._current[i]:
                raise RuntimeError(
                    f"sub-env {i} ended ticket {ticket} but the callback expected "
                    f"{self._current[i]}; is every sub-env wrapped in TaskSlotWrapper?"
                )
            if ticket != UNTRACKED:
                self.episode_returns.append(float(info[RETURN_KEY]))
                self.feeder.finish(ticket, float(info[RETURN_KEY]), int(info[LENGTH_KEY]))
            # SB3 already reset sub-env i inside step(): its new episode runs the deck task
            self._begin(int(i))
            self._put_on_deck(venv, int(i), expect=self._current[i])
        return True

    def _on_batch(self, batch: CompletedBatch) -> None:
        buffer = self.task_buffer
        if buffer is not None and self.hold:
            buffer.judge(batch.tickets, batch.weights)
        if getattr(self, "model", None) is not None and getattr(self.model, "_logger", None):
            self.logger.record("pdts/batch_return_mean", float(batch.returns.mean()))
            if "pearson" in self.sampler.stats:
                self.logger.record("pdts/pearson", float(self.sampler.stats["pearson"]))

    def _on_rollout_end(self) -> None:
        buffer = getattr(self.model, "replay_buffer", None)
        if buffer is None:
            return
        committed = (buffer.num_committed if isinstance(buffer, TaskReplayBuffer)
                     else self.env_steps_total)
        new = committed - self._last_committed
        self._last_committed = committed
        if buffer.size() < (self.learning_starts or 0) or buffer.size() == 0:
            self.model.gradient_steps = 0
            return
        rate = self.updates_per_transition
        if rate is None:
            base = self._base_gradient_steps
            if base < 0:
                rate = 1.0
            else:
                freq = self.model.train_freq
                per = freq.frequency * self.training_env.num_envs if freq.unit.value == "step" \
                    else None
                if per is None:  # episode-based train_freq: keep SB3's own schedule
                    self.model.gradient_steps = base
                    return
                rate = base / per
        self._owed += new * rate
        steps = math.floor(self._owed + 1e-9)
        self._owed -= steps
        self.model.gradient_steps = steps
        self.logger.record("pdts/env_steps_total", self.env_steps_total)
        self.logger.record("pdts/env_steps_trained", self.env_steps_trained)

    # ---------------------------------------------------------------- resume
    def state_dict(self) -> dict[str, Any]:
        """The feeder (with the sampler) and the counters; restore with `load_state_dict` on a
        fresh callback, then `learn` on the restored model (the envs are reset on start)."""
        return {
            "feeder": self.feeder.state_dict(), "env_steps_total": self.env_steps_total,
            "owed": self._owed, "last_committed": self._last_committed,
            "trained_other": self._trained_other,
            "base_gradient_steps": getattr(self, "_base_gradient_steps", None),
            "learning_starts": self.learning_starts,
        }

    def load_state_dict(self, state: dict[str, Any]) -> list[int]:
        """Restore; episodes that were running (or on deck) are run again from the start, and
        their held transitions are dropped from the `TaskReplayBuffer` at training start."""
        requeued = self.feeder.load_state_dict(state["feeder"])
        self.env_steps_total = int(state["env_steps_total"])
        self._owed = float(state["owed"])
        self._last_committed = int(state["last_committed"])
        self._trained_other = int(state["trained_other"])
        if state.get("base_gradient_steps") is not None:
            self._base_gradient_steps = int(state["base_gradient_steps"])
        self.learning_starts = state.get("learning_starts", self.learning_starts)
        self._discard_on_start = list(requeued)
        self._primed = False
        return requeued
