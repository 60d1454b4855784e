"""`TaskSamplingCallback`: an SB3 callback that samples each episode's task and feeds back -return.

    from stable_baselines3 import TD3
    from pdts.integrations.sb3 import TaskReplayBuffer, TaskSamplingCallback, make_task_vec_env

    venv = make_task_vec_env(lambda: gymnasium.make("pdts/PusherDR-v0"), n_envs=10)
    model = TD3("MlpPolicy", venv, replay_buffer_class=TaskReplayBuffer, learning_starts=0)
    callback = TaskSamplingCallback(pdts.PDTS(space, 100), learning_starts=1000)
    model.learn(200_000, callback=callback)

How a task reaches the right episode (the one-step delay). SB3's `DummyVecEnv`/`SubprocVecEnv`
reset a sub-env *inside* `step()`, in the same call that reports `done`; a callback only runs
after that call. Setting the next task when the callback sees `done` is therefore one episode
late. Here every sub-env is wrapped in `TaskSlotWrapper`, whose deck always holds the *next*
episode's task: the auto-reset inside `step()` takes it, and the callback, seeing `done`, puts the
following task on deck (`env_method("pdts_swap_deck", ..., indices=[i])`, which also returns the
ticket of the episode now running, so a mismatch is caught). A `pdts.feeding.SlotTracker` keeps
the books. Returns come from the wrapper's own accounting (`info["pdts_return"]`, the undiscounted
sum of the env's rewards; no `Monitor` needed).

The first episodes. The callback deals the first tasks onto the decks when it is initialised.
Called as `callback.init_callback(model)` before `learn`, SB3's own first reset in `learn` starts
them. Otherwise SB3 has already reset the envs when it initialises the callback, so at training
start the callback resets them once more (seeded with `env_seed`) and hands SB3 the new
observations; so does a `learn(reset_num_timesteps=True)` that resets the envs mid-run.

Updates (off-policy, see `pdts.integrations.sb3.schedule`): the callback runs the gradient steps
itself at the end of each rollout, through the model's public `train(gradient_steps,
batch_size)`, so they follow the transitions that entered the replay buffer; the model's own
`gradient_steps` is 0 while `learn` runs with the callback and restored at its end. The model's
`learning_starts` still gates training and decides SB3's uniform-random warm-up actions (set it to
0 for TD3 to explore with policy + noise from the start, like the authors).

Minibatches: a `TaskReplayBuffer` not seeded by the user is seeded at training start from the
model's `seed` (its own stream, not NumPy's global RNG).

Step accounting: `env_steps_total` counts every environment transition; `env_steps_trained` counts
transitions that entered the replay buffer (DRM: about half of the total); `gradient_updates`
counts the gradient steps the callback ran. On-policy algorithms (PPO) get tasks and feed the
sampler, but weights do not act on their rollout buffer (a warning is issued for DRM/GDRM).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from pdts.errors import InputDataError
from pdts.feeding import (
    DONE_KEY,
    LENGTH_KEY,
    RETURN_KEY,
    UNTRACKED,
    CompletedBatch,
    SlotTracker,
    TaskFeeder,
)
from pdts.integrations.gymnasium.wrappers import check_task_slots, task_env_fns
from pdts.integrations.sb3.buffer import TaskReplayBuffer
from pdts.integrations.sb3.schedule import UpdateSchedule
from pdts.samplers.base import TaskSampler
from pdts.seeding import SeedLike, spawn

__all__ = ["TaskSamplingCallback", "make_task_vec_env", "sampler_weights_act"]


def sampler_weights_act(sampler: TaskSampler) -> bool:
    """Whether `sampler.update` may return weights other than 1 (then episodes are held until
    judged): the sampler class's `returns_weights` flag (DRM, GDRM)."""
    return bool(getattr(sampler, "returns_weights", False))


def make_task_vec_env(make_env: Callable[[], Any], n_envs: int,
                      vec_env_cls: type[VecEnv] = DummyVecEnv, **vec_env_kwargs: Any) -> VecEnv:
    """An SB3 VecEnv of `n_envs` sub-envs `TaskSlotWrapper(make_env())`."""
    return vec_env_cls(task_env_fns(make_env, n_envs), **vec_env_kwargs)


def _with(schedule: UpdateSchedule, **settings: Any) -> UpdateSchedule:
    """`schedule` with new constructor settings (validated) and the same progress."""
    fresh = UpdateSchedule(**{"learning_starts": schedule.learning_starts,
                              "updates_per_transition": schedule.updates_per_transition,
                              **settings})
    fresh.load_state_dict({**schedule.state_dict(), "learning_starts": fresh.learning_starts})
    fresh.steps_per_rollout = schedule.steps_per_rollout
    return fresh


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
        env_seed: seed the vector env (`venv.seed(env_seed)`) before its first tracked reset.

    Attributes:
        feeder: the `TaskFeeder`; `feeder.last_batch` is the last judged batch.
        slots: the `SlotTracker` of the sub-envs (None until the first tasks are dealt).
        schedule: the `UpdateSchedule`.
        env_steps_total, env_steps_trained, gradient_updates: see the module docstring.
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
        self.schedule = UpdateSchedule(learning_starts, updates_per_transition)
        self.hold = sampler_weights_act(self.feeder.sampler) if hold is None else bool(hold)
        self.env_seed = env_seed
        self.env_steps_total = 0
        self.gradient_updates = 0
        self.episode_returns: list[float] = []
        self.slots: SlotTracker | None = None
        self._trained_other = 0  # env_steps_trained without a TaskReplayBuffer
        self._discard_on_start: list[int] = []
        self._model_gradient_steps: int | None = None  # restored at training end
        self.feeder.add_listener(self._on_batch)

    # ---------------------------------------------------------------- accounting
    @property
    def sampler(self) -> TaskSampler:
        return self.feeder.sampler

    @property
    def learning_starts(self) -> int | None:
        return self.schedule.learning_starts

    @learning_starts.setter
    def learning_starts(self, value: int | None) -> None:
        self.schedule = _with(self.schedule, learning_starts=value)

    @property
    def updates_per_transition(self) -> float | None:
        return self.schedule.updates_per_transition

    @updates_per_transition.setter
    def updates_per_transition(self, value: float | None) -> None:
        self.schedule = _with(self.schedule, updates_per_transition=value)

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
    def _init_callback(self) -> None:
        # SB3 calls this from every learn (after its own reset) and the user may call it before
        if self.slots is None:
            self._deal(self.training_env)

    def _on_training_start(self) -> None:
        venv, model = self.training_env, self.model
        buffer = getattr(model, "replay_buffer", None)
        if buffer is not None:
            if isinstance(buffer, TaskReplayBuffer):
                buffer.hold = self.hold
                if not buffer.seeded and model.seed is not None:
                    buffer.seed(spawn(int(model.seed), 1)[0])  # a stream of the run's seed
                if self._discard_on_start:
                    buffer.discard(self._discard_on_start)
            elif self.hold:
                raise InputDataError(
                    f"sampler {self.sampler.name!r} returns training weights: build the model "
                    "with replay_buffer_class=pdts.integrations.sb3.TaskReplayBuffer so they act"
                )
            freq = model.train_freq
            self.schedule.configure(
                gradient_steps=model.gradient_steps, learning_starts=model.learning_starts,
                steps_per_rollout=(freq.frequency * venv.num_envs if freq.unit.value == "step"
                                   else None))
            # SB3 has no hook to change the number of updates per rollout: it trains nothing
            # itself while the callback runs the schedule (`gradient_steps=0`, its documented
            # "no update" setting), and gets its own setting back at training end
            if self._model_gradient_steps is None:  # else an earlier learn did not end
                self._model_gradient_steps = int(model.gradient_steps)
            model.gradient_steps = 0
        elif self.hold:
            algo = type(model).__name__
            warnings.warn(
                f"sampler {self.sampler.name!r} returns training weights, but {algo} has no "
                "replay buffer: tasks are sampled and the sampler is updated, but the weights do "
                "not act on on-policy training", stacklevel=2)
        self._discard_on_start = []
        if self.slots is None:
            self._deal(venv)
        slots = self.slots
        running = [int(t) for t in venv.env_method("pdts_current_ticket")]
        if all(slots.running) and running == slots.current:
            return  # the episodes go on (learn(..., reset_num_timesteps=False))
        if not any(slots.running) and running == slots.deck:
            # the tasks were dealt before SB3's own reset in learn, which started them
            for i in range(slots.num_slots):
                slots.start(i, running[i])
                self._put_on_deck(venv, i, expect=running[i])
            return
        # the envs were reset before the first tasks were dealt (the callback was initialised
        # inside learn) or behind the callback's back (learn(reset_num_timesteps=True)): the cut
        # episodes and the dealt decks go back to the queue, then the envs are reset once more
        back = slots.release()
        if isinstance(buffer, TaskReplayBuffer):
            buffer.discard(back)
        self._deal(venv)
        self._restart(venv)

    def _on_training_end(self) -> None:
        if self._model_gradient_steps is not None:
            self.model.gradient_steps = self._model_gradient_steps
            self._model_gradient_steps = None

    def _deal(self, venv: VecEnv) -> None:
        """Put the first tasks on every sub-env's deck; the next reset starts them."""
        check_task_slots(venv.get_attr)
        self.slots = SlotTracker(self.feeder, venv.num_envs)
        for i in range(venv.num_envs):
            self._put_on_deck(venv, i)
        if self.env_seed is not None:
            venv.seed(int(self.env_seed))

    def _restart(self, venv: VecEnv) -> None:
        slots = self.slots
        obs = venv.reset()
        for i in range(slots.num_slots):
            slots.start(i, slots.deck[i])
            self._put_on_deck(venv, i, expect=slots.current[i])
        # SB3 reset the envs inside learn before any callback hook, and offers no public way to
        # give the model the observations of a later reset: set its rollout state as
        # `_setup_learn` does. The SB3 range is pinned in pyproject's `gym` extra and
        # tests/integrations/sb3/test_sb3_internals.py checks these attributes still exist.
        model = self.model
        model._last_obs = obs
        model._last_episode_starts = np.ones((venv.num_envs,), dtype=bool)
        normalizer = model.get_vec_normalize_env()
        if normalizer is not None:
            model._last_original_obs = normalizer.get_original_obs()
        noise = getattr(model, "action_noise", None)
        if noise is not None:
            noise.reset()

    def _put_on_deck(self, venv: VecEnv, i: int, expect: int | None = None) -> None:
        ticket, task = self.slots.fill([i])[i]
        running = venv.env_method("pdts_swap_deck", ticket, task, indices=[i])[0]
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
        venv, slots = self.training_env, self.slots
        for i in (int(k) for k in np.flatnonzero(dones)):
            info = infos[i]
            ticket = int(info.get(DONE_KEY, UNTRACKED))
            if ticket != UNTRACKED:
                self.episode_returns.append(float(info[RETURN_KEY]))
            slots.end(i, ticket, float(info.get(RETURN_KEY, 0.0)), int(info.get(LENGTH_KEY, 0)))
            # SB3 already reset sub-env i inside step(): its new episode runs the deck task
            slots.start(i, slots.deck[i])
            self._put_on_deck(venv, i, expect=slots.current[i])
        return True

    def _on_batch(self, batch: CompletedBatch) -> None:
        buffer = self.task_buffer
        if buffer is not None and self.hold:
            buffer.judge(batch.tickets, batch.weights)
        try:
            logger = self.logger
        except AttributeError:  # no model or no logger yet: nothing to log to
            return
        logger.record("pdts/batch_return_mean", float(batch.returns.mean()))
        if "pearson" in self.sampler.stats:
            logger.record("pdts/pearson", float(self.sampler.stats["pearson"]))

    def _on_rollout_end(self) -> None:
        model = self.model
        buffer = getattr(model, "replay_buffer", None)
        if buffer is None:
            return
        committed = (buffer.num_committed if isinstance(buffer, TaskReplayBuffer)
                     else self.env_steps_total)
        steps = self.schedule.due(committed, buffer.size())
        # the gate SB3's learn applies to its own updates
        if steps > 0 and model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
            model.train(gradient_steps=steps, batch_size=model.batch_size)
            self.gradient_updates += steps
        self.logger.record("pdts/env_steps_total", self.env_steps_total)
        self.logger.record("pdts/env_steps_trained", self.env_steps_trained)

    # ---------------------------------------------------------------- resume
    def state_dict(self) -> dict[str, Any]:
        """The feeder (with the sampler), the schedule and the counters; restore with
        `load_state_dict` on a fresh callback, then `learn` on the restored model (the envs are
        reset on start)."""
        return {
            "feeder": self.feeder.state_dict(), "env_steps_total": self.env_steps_total,
            "trained_other": self._trained_other, "gradient_updates": self.gradient_updates,
            **self.schedule.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> list[int]:
        """Restore; episodes that were running (or on deck) are run again from the start, and
        their held transitions are dropped from the `TaskReplayBuffer` at training start."""
        requeued = self.feeder.load_state_dict(state["feeder"])
        self.env_steps_total = int(state["env_steps_total"])
        self._trained_other = int(state["trained_other"])
        self.gradient_updates = int(state.get("gradient_updates", 0))
        self.schedule.load_state_dict(state)
        self._discard_on_start = list(requeued)
        self.slots = None  # the envs are fresh: deal again
        return requeued
