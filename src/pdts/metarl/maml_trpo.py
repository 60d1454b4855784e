"""MAML-TRPO (Finn et al. 2017, Sec. 5.3) with `torch.func`, as the authors' Meta-RL learner.

Per meta-iteration and task `k`: fit the linear baseline on the support trajectories, take one
REINFORCE step on them (GAE advantages, normalised per task) from the meta-parameters `theta`,
`theta'_k = theta - fast_lr grad L_in`, and score the query trajectories (sampled with
`theta'_k`) with the PPO-style ratio surrogate `L_k = -mean(ratio A)`. The outer step is TRPO on
`sum_k w_k L_k / sum_k w_k` through the inner step (second order), with the mean KL between the
old and new adapted policies on the query states as the trust region. As in the authors' code the
query advantages use the baseline fitted on the support trajectories of the same task.

Weights `w_k` come from the task sampler: 1 (ERM, MPTS, PDTS), 0/1 (DRM keeps its worst half),
softmax weights (GDRM). Tasks with weight 0 take no part in the step at all. The line search
evaluates the same weighted surrogate as the gradient (the authors' GDRM compared an unweighted
new loss with a weighted old one).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch
from torch.func import grad, grad_and_value, vjp, vmap

from pdts.errors import InputDataError
from pdts.metarl import baseline
from pdts.metarl.advantages import discounted_returns, episode_mean, gae, normalize
from pdts.metarl.episodes import Episodes
from pdts.metarl.policy import (
    Params, flatten, forward, kl_normal, log_density, log_prob, unflatten,
)
from pdts.metarl.trpo import TRPOResult, TRPOSettings, trpo_step


@dataclasses.dataclass(frozen=True)
class MAMLSettings:
    """fast_lr: inner step size; gamma, gae_lambda: discount and GAE lambda (the authors' tau)."""

    fast_lr: float = 0.1
    gamma: float = 0.99
    gae_lambda: float = 1.0


@dataclasses.dataclass
class TaskBatch:
    """What the outer loss needs per task, stacked over `K` tasks (shapes as `Episodes`)."""

    s_obs: torch.Tensor
    s_act: torch.Tensor
    s_adv: torch.Tensor
    s_mask: torch.Tensor
    q_obs: torch.Tensor
    q_act: torch.Tensor
    q_adv: torch.Tensor
    q_mask: torch.Tensor

    def select(self, index: torch.Tensor) -> TaskBatch:
        return TaskBatch(*(getattr(self, f.name)[index] for f in dataclasses.fields(self)))

    def support(self) -> tuple[torch.Tensor, ...]:
        return self.s_obs, self.s_act, self.s_adv, self.s_mask


def inner_loss(params: Params, obs: torch.Tensor, act: torch.Tensor, adv: torch.Tensor,
               mask: torch.Tensor) -> torch.Tensor:
    """REINFORCE loss of one task: `-mean_t,n(log pi(a|s) A)` (per-trajectory time means)."""
    return -episode_mean(log_prob(params, obs, act) * adv, mask)


def adapt(params: Params, obs: torch.Tensor, act: torch.Tensor, adv: torch.Tensor,
          mask: torch.Tensor, lr: float) -> Params:
    """One inner step for one task; differentiable in `params` (second order)."""
    g = grad(inner_loss)(params, obs, act, adv, mask)
    return {key: params[key] - lr * g[key] for key in params}


def support_advantages(support: Episodes, settings: MAMLSettings) -> tuple[torch.Tensor,
                                                                          torch.Tensor]:
    """Baseline weights fitted on the support set `(K, F)` and its normalised GAE `(K, T, N)`."""
    returns = discounted_returns(support.rewards, support.mask, settings.gamma)
    weights = baseline.fit(support.obs, support.mask, returns)
    values = baseline.predict(weights, support.obs, support.mask)
    adv = gae(support.rewards, values, support.mask, settings.gamma, settings.gae_lambda)
    return weights, normalize(adv, support.mask)


def query_advantages(query: Episodes, weights: torch.Tensor, settings: MAMLSettings
                     ) -> torch.Tensor:
    values = baseline.predict(weights, query.obs, query.mask)
    adv = gae(query.rewards, values, query.mask, settings.gamma, settings.gae_lambda)
    return normalize(adv, query.mask)


def adapt_batch(params: Params, support: Episodes, settings: MAMLSettings) -> Params:
    """Adapted parameters of every task, stacked `(K, ...)`, with no meta-gradient."""
    _, adv = support_advantages(support, settings)
    with torch.no_grad():
        return vmap(adapt, in_dims=(None, 0, 0, 0, 0, None))(
            params, support.obs, support.actions, adv, support.mask, settings.fast_lr)


class MAMLTRPO:
    """The meta-learner: meta-parameters `params` and the TRPO outer step.

    Args:
        params: initial policy parameters (`pdts.metarl.policy.init_policy`).
        settings: inner-loop settings.
        trpo: outer-step settings.
    """

    def __init__(self, params: Params, settings: MAMLSettings = MAMLSettings(),
                 trpo: TRPOSettings = TRPOSettings()) -> None:
        self.params = {k: v.detach().clone() for k, v in params.items()}
        self.settings, self.trpo = settings, trpo

    def adapt(self, support: Episodes) -> Params:
        """Adapted parameters per task `(K, ...)` for sampling the query trajectories."""
        return adapt_batch(self.params, support, self.settings)

    def batch(self, support: Episodes, query: Episodes) -> TaskBatch:
        """Advantages of both sets (baseline fitted on the support set of each task)."""
        weights, s_adv = support_advantages(support, self.settings)
        q_adv = query_advantages(query, weights, self.settings)
        return TaskBatch(support.obs, support.actions, s_adv, support.mask, query.obs,
                         query.actions, q_adv, query.mask)

    def objective(self, batch: TaskBatch, weights: torch.Tensor) -> _Objective:
        return _Objective(self.params, batch, weights, self.settings.fast_lr)

    def step(self, support: Episodes, query: Episodes, weights: Any = None) -> TRPOResult:
        """One TRPO meta-update on the tasks of positive weight; updates `self.params`.

        Raises:
            InputDataError: weights of the wrong length, negative, or all zero.
        """
        k = support.shape[0]
        w = torch.ones(k, dtype=torch.float64) if weights is None else torch.as_tensor(
            weights, dtype=torch.float64)
        if w.shape != (k,) or not torch.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
            raise InputDataError(f"`weights` must be {k} finite non-negative numbers, not all "
                                 f"zero; got {weights!r}")
        keep = torch.nonzero(w > 0).squeeze(-1)
        batch = self.batch(support.select(keep), query.select(keep))
        obj = self.objective(batch, w[keep])
        gradient, before = obj.gradient_and_loss()
        result = trpo_step(obj.theta, before, obj.loss_and_kl, gradient, obj.hvp, self.trpo)
        self.params = {k: v.clone() for k, v in unflatten(result.params, self.params).items()}
        return result


class _Objective:
    """The weighted surrogate and KL of a task batch as functions of the flat meta-parameters."""

    def __init__(self, params: Params, batch: TaskBatch, weights: torch.Tensor, lr: float
                 ) -> None:
        self.like, self.batch, self.lr = params, batch, lr
        dtype = next(iter(params.values())).dtype
        self.weights = (weights / weights.sum()).to(dtype)
        self.theta = flatten(params).detach()
        self._kl_vjp: Any = None
        with torch.no_grad():
            adapted = vmap(adapt, in_dims=(None, 0, 0, 0, 0, None))(
                params, *batch.support(), lr)
            self.old_logp = vmap(log_prob)(adapted, batch.q_obs, batch.q_act)
            self.old_mean, self.old_std = vmap(forward)(adapted, batch.q_obs)

    def _adapted(self, params: Params, s_obs, s_act, s_adv, s_mask, q_obs):
        new = adapt(params, s_obs, s_act, s_adv, s_mask, self.lr)
        return forward(new, q_obs)

    def _task_loss(self, params: Params, s_obs, s_act, s_adv, s_mask, q_obs, q_act, q_adv,
                   q_mask, old_logp):
        mean, std = self._adapted(params, s_obs, s_act, s_adv, s_mask, q_obs)
        logp = log_density(mean, std, q_act)
        return -episode_mean(torch.exp(logp - old_logp) * q_adv, q_mask)

    def _task_kl(self, params: Params, s_obs, s_act, s_adv, s_mask, q_obs, q_mask, old_mean,
                 old_std):
        mean, std = self._adapted(params, s_obs, s_act, s_adv, s_mask, q_obs)
        return episode_mean(kl_normal(mean, std, old_mean, old_std), q_mask)

    def _task(self, params: Params, s_obs, s_act, s_adv, s_mask, q_obs, q_act, q_adv, q_mask,
              old_logp, old_mean, old_std):
        mean, std = self._adapted(params, s_obs, s_act, s_adv, s_mask, q_obs)
        logp = log_density(mean, std, q_act)
        loss = -episode_mean(torch.exp(logp - old_logp) * q_adv, q_mask)
        kl = episode_mean(kl_normal(mean, std, old_mean, old_std), q_mask)
        return loss, kl

    # The loss and the KL each get their own per-task function (rather than one returning
    # both) so that the gradient and the Fisher graph do not compute the other's terms.
    def loss(self, theta: torch.Tensor) -> torch.Tensor:
        b = self.batch
        losses = vmap(self._task_loss, in_dims=(None,) + (0,) * 9)(
            unflatten(theta, self.like), b.s_obs, b.s_act, b.s_adv, b.s_mask, b.q_obs, b.q_act,
            b.q_adv, b.q_mask, self.old_logp)
        return (self.weights * losses).sum()

    def kl(self, theta: torch.Tensor) -> torch.Tensor:
        b = self.batch
        return vmap(self._task_kl, in_dims=(None,) + (0,) * 8)(
            unflatten(theta, self.like), b.s_obs, b.s_act, b.s_adv, b.s_mask, b.q_obs, b.q_mask,
            self.old_mean, self.old_std).mean()

    def loss_and_kl(self, theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = self.batch
        with torch.no_grad():
            losses, kls = vmap(self._task, in_dims=(None,) + (0,) * 11)(
                unflatten(theta, self.like), b.s_obs, b.s_act, b.s_adv, b.s_mask, b.q_obs,
                b.q_act, b.q_adv, b.q_mask, self.old_logp, self.old_mean, self.old_std)
        return (self.weights * losses).sum(), kls.mean()

    def gradient_and_loss(self) -> tuple[torch.Tensor, float]:
        """The surrogate's gradient and its value at `theta` (the line search's reference)."""
        gradient, value = grad_and_value(self.loss)(self.theta)
        return gradient, float(value)

    def hvp(self, v: torch.Tensor) -> torch.Tensor:
        # reverse-over-reverse with the graph of grad(kl) built once: the conjugate gradient
        # calls this 11 times (measured 0.19 s per product vs 0.68 s for forward-over-reverse;
        # a Gauss-Newton product J'MJv via linearize + vjp: 0.21 s vs 0.25 s, and 3 s to build)
        if self._kl_vjp is None:
            self._kl_vjp = vjp(grad(self.kl), self.theta)[1]
        return self._kl_vjp(v)[0]
