"""Batched trajectory sampling: all tasks x trajectories step in lock-step in `mujoco.batch`.

`BatchedSampler` keeps one `MjModel` per task slot (only families whose task changes the model
need their own; the others share one) and a `mujoco.batch.Batch` of `K x N` simulations (one
thread: a run gets one core). Per env step it makes ONE batched policy forward for all
trajectories, writes their controls into the batch, and steps all of them in one call
(`FRAME_SKIP` `mj_step`s each, in C: MuJoCo documents the batch as bit-identical to a loop over
one `MjData` per simulation, and it is what this sampler did before, minus the Python loop over
trajectories); observations and rewards are computed for all trajectories at once by the family
(the same code as the Gymnasium env). Speed against a gymnasium vector env of the same envs:
`benchmarks/metarl_speed.py` (docs/results/metarl.md).
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np
import torch

from pdts.envs.metarl._family import TaskFamily
from pdts.errors import InputDataError
from pdts.metarl.episodes import Episodes
from pdts.metarl.policy import Params, batched_forward, forward


class BatchedSampler:
    """Samples `N` trajectories for each of `K` tasks with per-task (or shared) policy params.

    Args:
        family: the env family (`pdts.envs.metarl.FAMILIES[env_id]()`).
        horizon: steps per trajectory (the family's `HORIZON` by default).

    Attributes:
        env_steps: environment steps taken so far (all calls).
    """

    def __init__(self, family: TaskFamily, horizon: int | None = None) -> None:
        self.family = family
        self.horizon = family.HORIZON if horizon is None else horizon
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise InputDataError(f"`horizon` must be an integer >= 1; got {horizon!r}")
        self._models: list[mujoco.MjModel] = []
        self._batches: dict[int, tuple[mujoco.batch.Batch, dict[str, np.ndarray]]] = {}
        self.env_steps = 0

    def _model(self, k: int) -> mujoco.MjModel:
        if not self.family.has_mass:
            return self.family.model
        while len(self._models) <= k:
            self._models.append(self.family.new_model())
        return self._models[k]

    def _batch(self, m: int) -> tuple[mujoco.batch.Batch, dict[str, np.ndarray]]:
        """The batch of `m` simulations and its bound fields (bound once: binding registers an
        output the batch then copies after every call)."""
        if m not in self._batches:
            batch = mujoco.batch.Batch(self.family.model, m, nthread=1)
            fields = {name: batch.bind(name) for name in ("ctrl", *self.family.BATCH_FIELDS)}
            self._batches[m] = batch, fields
        return self._batches[m]

    def sample(self, tasks: np.ndarray, params: Params, n_traj: int, *,
               rng: np.random.Generator, generator: torch.Generator,
               batched_params: bool) -> Episodes:
        """Trajectories `(K, T, N)` of the Gaussian policy.

        Args:
            tasks: `(K, d)` tasks (in the family's task space).
            params: policy parameters, stacked `(K, ...)` if `batched_params` else shared.
            n_traj: trajectories per task `N`.
            rng: reset-noise stream; generator: action-noise stream.
            batched_params: whether `params` has a leading task dimension.
        """
        tasks = self.family.task_space.check(tasks, "tasks")
        if not isinstance(n_traj, int) or n_traj < 1:
            raise InputDataError(f"`n_traj` must be an integer >= 1; got {n_traj!r}")
        fam, k_tasks, n, horizon = self.family, tasks.shape[0], n_traj, self.horizon
        m = k_tasks * n
        dtype = next(iter(params.values())).dtype
        models = [self._model(k) for k in range(k_tasks)]
        for k, model in enumerate(models):
            fam.apply_task(model, tasks[k])
        batch, fields = self._batch(m)
        if fam.has_mass:
            batch.set_models([models[i // n] for i in range(m)])  # again: apply_task edited them
        slot_task = np.repeat(tasks, n, axis=0)                       # (M, d)
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)  # mj_resetData of every simulation
        qpos, qvel = fields["qpos"], fields["qvel"]
        for i in range(m):  # one at a time: the reset noise keeps its order of draws
            qpos[i], qvel[i] = fam.initial_state(tasks[i // n], rng)
        batch.forward()
        before, after = np.zeros((m, fam.state_dim)), np.zeros((m, fam.state_dim))
        fam.read_batch(fields, before)
        obs = fam.observe(before, slot_task)
        out_obs = np.zeros((horizon, m, fam.OBS_DIM))
        out_act = np.zeros((horizon, m, fam.act_dim))
        rewards, task_rewards = np.zeros((horizon, m)), np.zeros((horizon, m))
        mask = np.zeros((horizon, m))
        alive = np.ones(m, dtype=bool)
        policy = batched_forward if batched_params else forward
        ctrl = fields["ctrl"]
        for t in range(horizon):
            with torch.no_grad():
                mean, std = policy(params, torch.as_tensor(obs.reshape(k_tasks, n, -1),
                                                           dtype=dtype))
                noise = torch.randn(mean.shape, generator=generator, dtype=dtype)
                std = std.reshape(-1, 1, mean.shape[-1])  # (K or 1, 1, a)
                actions = (mean + std * noise).double().numpy()
            actions = actions.reshape(m, -1)
            out_obs[t], out_act[t] = obs, actions
            clipped = np.clip(actions, -1.0, 1.0)
            live = np.flatnonzero(alive)
            ctrl[:] = clipped
            batch.step(None if live.size == m else live, nstep=fam.FRAME_SKIP)
            fam.read_batch(fields, after)
            r, tr, done = fam.reward(before, after, clipped, slot_task)
            rewards[t, live], task_rewards[t, live], mask[t, live] = r[live], tr[live], 1.0
            self.env_steps += live.size
            alive[live[done[live]]] = False
            obs = fam.observe(after, slot_task)
            before, after = after, before
            if not alive.any():
                break

        def as_tensor(x: np.ndarray) -> torch.Tensor:  # (T, M, ...) -> (K, T, N, ...)
            x = x.reshape(horizon, k_tasks, n, *x.shape[2:])
            return torch.as_tensor(np.ascontiguousarray(np.moveaxis(x, 1, 0)), dtype=dtype)

        return Episodes(as_tensor(out_obs), as_tensor(out_act), as_tensor(rewards),
                        as_tensor(task_rewards), as_tensor(mask))
