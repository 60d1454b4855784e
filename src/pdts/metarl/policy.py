"""The Gaussian MLP policy as pure functions of a parameter dict (for `torch.func`).

Parameters are a flat `dict[str, Tensor]`: `w0, b0, w1, b1, ..., mu_w, mu_b, log_std`. Hidden
layers are ReLU; the std is state-independent, `exp(max(log_std, log(min_std)))`. Weights are
Xavier-uniform, biases and `log_std` zero (std 1), as the authors' (pytorch-maml-rl) policy.
Every function takes an optional leading batch of parameters only through `torch.func.vmap`.
"""

from __future__ import annotations

import math

import torch

from pdts.errors import InputDataError

Params = dict[str, torch.Tensor]
MIN_STD = 1e-6
_LOG_2PI = math.log(2.0 * math.pi)


def init_policy(obs_dim: int, act_dim: int, hidden: tuple[int, ...] | list[int] = (64, 64), *,
                generator: torch.Generator, dtype: torch.dtype = torch.float32) -> Params:
    """Fresh policy parameters for `obs_dim` observations and `act_dim` actions."""
    for name, value in (("obs_dim", obs_dim), ("act_dim", act_dim)):
        if not isinstance(value, int) or value < 1:
            raise InputDataError(f"`{name}` must be an integer >= 1; got {value!r}")
    if not hidden or any(not isinstance(h, int) or h < 1 for h in hidden):
        raise InputDataError(f"`hidden` must be a non-empty list of integers >= 1; got {hidden!r}")
    sizes = [obs_dim, *hidden]
    params: Params = {}

    def xavier(n_in: int, n_out: int) -> torch.Tensor:
        bound = math.sqrt(6.0 / (n_in + n_out))
        return (torch.rand(n_out, n_in, generator=generator, dtype=dtype) * 2 - 1) * bound

    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        params[f"w{i}"] = xavier(n_in, n_out)
        params[f"b{i}"] = torch.zeros(n_out, dtype=dtype)
    params["mu_w"] = xavier(sizes[-1], act_dim)
    params["mu_b"] = torch.zeros(act_dim, dtype=dtype)
    params["log_std"] = torch.zeros(act_dim, dtype=dtype)
    return params


def n_hidden(params: Params) -> int:
    return sum(1 for key in params if key.startswith("w"))


def forward(params: Params, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean `(..., act_dim)` and std `(act_dim,)` of the action distribution at `obs (..., o)`."""
    h = obs
    for i in range(n_hidden(params)):
        h = torch.relu(h @ params[f"w{i}"].T + params[f"b{i}"])
    mean = h @ params["mu_w"].T + params["mu_b"]
    std = torch.exp(torch.clamp(params["log_std"], min=math.log(MIN_STD)))
    return mean, std


def batched_forward(params: Params, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """`vmap(forward)` over stacked parameters `(K, ...)` and `obs (K, N, o)`, without vmap.

    The rollouts call the policy once per env step; vmap's per-call dispatch cost about 1 ms
    there, five times the arithmetic. The ops are the ones vmap batches `forward` into (matmul
    on the stacked weights, broadcast bias), so the numbers are identical (tested). Returns the
    mean `(K, N, a)` and the std `(K, a)`.
    """
    h = obs
    for i in range(n_hidden(params)):
        h = torch.relu(torch.matmul(h, params[f"w{i}"].transpose(-1, -2))
                       + params[f"b{i}"].unsqueeze(-2))
    mean = torch.matmul(h, params["mu_w"].transpose(-1, -2)) + params["mu_b"].unsqueeze(-2)
    std = torch.exp(torch.clamp(params["log_std"], min=math.log(MIN_STD)))
    return mean, std


def log_density(mean: torch.Tensor, std: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Log-density of `actions (..., a)` under `N(mean, std)`, summed over action dims."""
    z = (actions - mean) / std
    return (-0.5 * z * z - torch.log(std) - 0.5 * _LOG_2PI).sum(-1)


def log_prob(params: Params, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Log-density of `actions (..., a)` at `obs (..., o)`, summed over action dims: `(...)`."""
    mean, std = forward(params, obs)
    return log_density(mean, std, actions)


def kl_normal(mean_p: torch.Tensor, std_p: torch.Tensor, mean_q: torch.Tensor,
              std_q: torch.Tensor) -> torch.Tensor:
    """KL(N(mean_p, std_p) || N(mean_q, std_q)) summed over the last (action) dim."""
    var_p, var_q = std_p * std_p, std_q * std_q
    kl = torch.log(std_q / std_p) + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return kl.sum(-1)


def flatten(params: Params) -> torch.Tensor:
    """All parameters as one vector (dict order)."""
    return torch.cat([v.reshape(-1) for v in params.values()])


def unflatten(vector: torch.Tensor, like: Params) -> Params:
    """The inverse of `flatten` for parameters shaped as `like`."""
    out, i = {}, 0
    for key, value in like.items():
        out[key] = vector[i:i + value.numel()].reshape(value.shape)
        i += value.numel()
    return out
