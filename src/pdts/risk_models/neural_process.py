"""The authors' risk learner: a latent neural process trained by streaming variational inference.

Paper Sec. 3.1 and App. B. An encoder maps each observed pair `[tau_i, risk_i]` to `r_i`; the
mean `r` of a batch gives `q(z | H) = N(mu(r), diag sigma(r)^2)`, `sigma in (min_sigma, 1)`. A
deterministic decoder `f(tau, z)` predicts the risk of any task; the spread of `f(tau, z)` over
draws of `z` is the epistemic uncertainty. Each gradient step minimises
`recon + beta * KL(q || p)` where `p` is the posterior of the previous step (`N(0, I)` at
first), so the KL is the model's only memory of earlier batches unless `replay_window > 0`
trains it on the most recent evaluations as well. Candidates are scored under `q(z | context)`
re-encoded with the current weights, as in the authors' code.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn.utils import skip_init

from pdts.errors import InputDataError, UnknownNameError, check_choice, check_nonnegative
from pdts.errors import check_positive_int
from pdts.risk_models.base import RiskModel

RECONSTRUCTIONS = ("mc_mean_sum", "mean")
LABEL_NORMS = ("none", "zscore")


@dataclass(frozen=True)
class RiskLearnerConfig:
    """The neural process's settings.

    Defaults are the authors' sinusoid settings; `RiskLearnerConfig.dr()` gives their DR ones.
    `replay_window = 0` (the authors') trains on the latest batch only.

    Attributes:
        hidden: width of every hidden layer (the authors use 10 throughout).
        z_dim: size of the latent `z`.
        encoder_layers: hidden layers of the per-point encoder.
        decoder_layers: hidden ReLU layers of the decoder.
        lr: Adam learning rate.
        beta: weight of the KL term.
        z_samples: reparameterised `z` draws per training step.
        reconstruction: "mc_mean_sum" = sum over points of the squared error of the MC-mean
            prediction (sinusoid); "mean" = mean over points and draws of the squared error (DR).
        steps_per_update: gradient steps on each batch handed to `fit`.
        label_norm: "none" or "zscore" (per-batch z-score of the risks, unbiased std; DR).
        min_sigma: lower bound of the posterior std.
        replay_window: if > 0, each update trains on (and the posterior conditions on) the
            most recent `replay_window` evaluations instead of the latest batch alone.
        replay_half_life: with a replay window, weight each evaluation's reconstruction term by
            `0.5 ** (age / replay_half_life)`, age counted in updates (0 = equal weights).
    """

    hidden: int = 10
    z_dim: int = 10
    encoder_layers: int = 2
    decoder_layers: int = 3
    lr: float = 5e-4
    beta: float = 1.0
    z_samples: int = 20
    reconstruction: str = "mc_mean_sum"
    steps_per_update: int = 1
    label_norm: str = "none"
    min_sigma: float = 0.1
    replay_window: int = 0
    replay_half_life: float = 0.0

    def __post_init__(self) -> None:
        for name in ("hidden", "z_dim", "z_samples", "steps_per_update"):
            check_positive_int(getattr(self, name), name)
        check_positive_int(self.encoder_layers, "encoder_layers", minimum=0)
        check_positive_int(self.decoder_layers, "decoder_layers", minimum=0)
        check_nonnegative(self.beta, "beta")
        if not self.lr > 0:
            raise InputDataError(f"`lr` must be > 0; got {self.lr!r}")
        if not 0 < self.min_sigma < 1:
            raise InputDataError(f"`min_sigma` must be in (0, 1); got {self.min_sigma!r}")
        check_choice(self.reconstruction, "reconstruction", RECONSTRUCTIONS)
        check_choice(self.label_norm, "label_norm", LABEL_NORMS)
        check_positive_int(self.replay_window, "replay_window", minimum=0)
        check_nonnegative(self.replay_half_life, "replay_half_life")

    @classmethod
    def dr(cls, **overrides: Any) -> RiskLearnerConfig:
        """The authors' domain-randomisation settings."""
        base = dict(lr=5e-3, beta=1.0, z_samples=1, reconstruction="mean",
                    steps_per_update=10, label_norm="zscore")
        return cls(**{**base, **overrides})

    @classmethod
    def from_settings(cls, settings: dict[str, Any]) -> RiskLearnerConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(settings) - known)
        if unknown:
            raise UnknownNameError(
                f"`risk_learner` settings must be among {sorted(known)}; got unknown {unknown}"
            )
        return cls(**settings)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _mlp(sizes: list[int], generator: torch.Generator, final_relu: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(_linear(n_in, n_out, generator))
        if i < len(sizes) - 2 or final_relu:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def _linear(n_in: int, n_out: int, generator: torch.Generator) -> nn.Linear:
    # PyTorch's default Linear init, drawn from our own generator instead of the global one
    layer = skip_init(nn.Linear, n_in, n_out)  # no draw from the global RNG
    nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
    bound = 1.0 / math.sqrt(n_in)
    nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
    return layer


class NeuralProcess(nn.Module):
    """Encoder `[tau, risk] -> q(z)` and decoder `(tau, z) -> risk`."""

    def __init__(self, x_dim: int, config: RiskLearnerConfig, generator: torch.Generator) -> None:
        super().__init__()
        h, c = config.hidden, config
        self.min_sigma = c.min_sigma
        self.point_encoder = _mlp([x_dim + 1] + [h] * c.encoder_layers + [h], generator, False)
        self.latent_hidden = nn.Sequential(_linear(h, h, generator), nn.ReLU())
        self.latent_mu = _linear(h, c.z_dim, generator)
        self.latent_sigma = _linear(h, c.z_dim, generator)
        # the decoder's first layer acts on [tau, z]; it is split so that scoring N candidates
        # under M draws costs N + M first-layer products instead of N * M
        self.decoder_x = skip_init(nn.Linear, x_dim, h)
        self.decoder_z = skip_init(nn.Linear, c.z_dim, h, bias=False)
        bound = 1.0 / math.sqrt(x_dim + c.z_dim)  # the init of the unsplit Linear(d + z, h)
        for tensor in (self.decoder_x.weight, self.decoder_x.bias, self.decoder_z.weight):
            nn.init.uniform_(tensor, -bound, bound, generator=generator)
        self.decoder_body = _mlp([h] * c.decoder_layers, generator, True)
        self.decoder_head = _linear(h, 1, generator)

    def encode(self, x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
        """`n x d` tasks and `n` risks -> posterior mean and std, each `z_dim`."""
        r = self.point_encoder(torch.cat([x, y[:, None]], dim=-1)).mean(dim=0)
        hidden = self.latent_hidden(r)
        sigma = self.min_sigma + (1 - self.min_sigma) * torch.sigmoid(self.latent_sigma(hidden))
        return self.latent_mu(hidden), sigma

    def decode(self, x: Tensor, z: Tensor) -> Tensor:
        """`n x d` tasks and `m x z_dim` draws -> `m x n` predicted risks."""
        hidden = torch.relu(self.decoder_x(x)[None, :, :] + self.decoder_z(z)[:, None, :])
        return self.decoder_head(self.decoder_body(hidden)).squeeze(-1)


class RiskLearner(RiskModel):
    """Streaming-VI neural process over task identifiers, with its optimiser and posterior.

    Args:
        x_dim: identifier dimension `d` (already in the coordinates the caller wants the model
            to see: raw or unit cube).
        config: the training settings.
        seed_generator: generator for the weight initialisation.
    """

    def __init__(
        self, x_dim: int, config: RiskLearnerConfig, seed_generator: torch.Generator
    ) -> None:
        super().__init__(check_positive_int(x_dim, "x_dim"))
        self.x_dim, self.config = x_dim, config
        self.net = NeuralProcess(x_dim, config, seed_generator)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, foreach=True)
        self.prior_mu = torch.zeros(config.z_dim)
        self.prior_sigma = torch.ones(config.z_dim)
        self.last_x: Tensor | None = None
        self.last_y: Tensor | None = None
        self.updates_seen = 0
        self.replay_x = torch.zeros(0, x_dim)
        self.replay_y = torch.zeros(0)
        self.replay_t = torch.zeros(0)

    def normalise_labels(self, risks: Tensor) -> Tensor:
        if self.config.label_norm == "zscore" and risks.numel() > 1:
            return (risks - risks.mean()) / (risks.std() + 1e-8)
        if self.config.label_norm == "zscore":
            return risks - risks.mean()
        return risks

    def fit(self, x: np.ndarray, risks: np.ndarray, generator: torch.Generator) -> dict[str, float]:
        """Run `steps_per_update` streaming-ELBO steps on one batch (`n x d`, `n`).

        With a replay window the steps run on the window (this batch included). Returns the last
        step's loss terms, for logging.
        """
        cfg = self.config
        xt = torch.as_tensor(x, dtype=torch.float32)
        raw = torch.as_tensor(risks, dtype=torch.float32)
        weights = None
        if cfg.replay_window:
            xt, raw, weights = self._replay(xt, raw)
        yt = self.normalise_labels(raw)
        self.net.train()
        recon = kl = torch.zeros(())
        for _ in range(cfg.steps_per_update):
            mu, sigma = self.net.encode(xt, yt)
            eps = torch.randn(cfg.z_samples, cfg.z_dim, generator=generator)
            preds = self.net.decode(xt, mu + sigma * eps)  # z_samples x n
            if weights is not None:
                errors = (preds - yt) ** 2 if cfg.reconstruction == "mean" else (
                    (preds.mean(dim=0) - yt) ** 2)
                recon = (errors * weights).mean() if cfg.reconstruction == "mean" else (
                    (errors * weights).sum())
            elif cfg.reconstruction == "mc_mean_sum":
                recon = ((preds.mean(dim=0) - yt) ** 2).sum()
            else:
                recon = ((preds - yt) ** 2).mean()
            kl = _gaussian_kl(mu, sigma, self.prior_mu, self.prior_sigma)
            loss = recon + cfg.beta * kl
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            self.prior_mu, self.prior_sigma = mu.detach(), sigma.detach()
        self.last_x, self.last_y = xt, yt
        return {"recon": float(recon.detach()), "kl": float(kl.detach())}

    def _replay(self, x: Tensor, y: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Append a batch to the replay window; returns the window and its recency weights."""
        cfg = self.config
        self.updates_seen += 1
        ages = torch.full((x.shape[0],), float(self.updates_seen))
        self.replay_x = torch.cat([self.replay_x, x])[-cfg.replay_window:]
        self.replay_y = torch.cat([self.replay_y, y])[-cfg.replay_window:]
        self.replay_t = torch.cat([self.replay_t, ages])[-cfg.replay_window:]
        age = self.updates_seen - self.replay_t
        if cfg.replay_half_life > 0:
            weights = 0.5 ** (age / cfg.replay_half_life)
        else:
            weights = torch.ones_like(age)
        return self.replay_x, self.replay_y, weights / weights.mean()

    @torch.no_grad()
    def posterior(self) -> tuple[Tensor, Tensor]:
        """`q(z | last batch)` under the current weights, or `N(0, I)` before any data."""
        if self.last_x is None or self.last_y is None:
            return torch.zeros(self.config.z_dim), torch.ones(self.config.z_dim)
        return self.net.encode(self.last_x, self.last_y)

    @torch.no_grad()
    def sample_risks(
        self, x: np.ndarray | Tensor, num_samples: int, generator: torch.Generator,
        chunk_size: int | None = None,
    ) -> Tensor:
        """Joint posterior draws of the risk: `num_samples x n`.

        Each row uses one `z` shared by all `n` candidates, i.e. one function draw. Candidates
        are decoded in chunks of `chunk_size` (default: about 2^21 / num_samples) so the
        `num_samples x chunk x hidden` activations stay near 100 MB for any pool size.
        """
        chunk_size = chunk_size or max(1, 2**21 // num_samples)
        mu, sigma = self.posterior()
        z = mu + sigma * torch.randn(num_samples, self.config.z_dim, generator=generator)
        xt = torch.as_tensor(x, dtype=torch.float32)
        # chunks bound the `m x n x hidden` activations for very large pools
        return torch.cat([self.net.decode(part, z) for part in xt.split(chunk_size)], dim=1)

    # ------------------------------------------------------------------ RiskModel interface
    name = "neural_process"

    def update(self, x: np.ndarray, risks: np.ndarray, generator: torch.Generator
               ) -> dict[str, float]:
        self.num_updates += 1
        return self.fit(x, risks, generator)

    def sample(self, x: np.ndarray, num_samples: int, generator: torch.Generator) -> Tensor:
        return self.sample_risks(x, num_samples, generator)

    def settings(self) -> dict[str, Any]:
        return self.config.to_dict()

    def state_dict(self) -> dict[str, Any]:
        return {
            "model": self.name, "settings": self.settings(), "num_updates": self.num_updates,
            "net": {k: v.clone() for k, v in self.net.state_dict().items()},
            # torch returns live references to Adam's moment tensors: copy, or a state taken
            # now would change with the next update
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "prior_mu": self.prior_mu.clone(),
            "prior_sigma": self.prior_sigma.clone(),
            "last_x": None if self.last_x is None else self.last_x.clone(),
            "last_y": None if self.last_y is None else self.last_y.clone(),
            "replay": [self.updates_seen, self.replay_x.clone(), self.replay_y.clone(),
                       self.replay_t.clone()],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._check_state(state, ("net", "optimizer", "prior_mu", "prior_sigma", "last_x",
                                  "last_y"))
        own = self.net.state_dict()
        theirs = state["net"]
        if set(own) != set(theirs) or any(
                tuple(own[k].shape) != tuple(getattr(theirs[k], "shape", ())) for k in own):
            raise InputDataError("`state['net']` must hold this network's parameters with the "
                                 "same shapes (same x_dim and settings)")
        for key in ("prior_mu", "prior_sigma"):
            if tuple(getattr(state[key], "shape", ())) != (self.config.z_dim,):
                raise InputDataError(f"`state[{key!r}]` must be a tensor of shape "
                                     f"({self.config.z_dim},)")
        self.num_updates = int(state.get("num_updates", 0))
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
        self.prior_mu, self.prior_sigma = state["prior_mu"].clone(), state["prior_sigma"].clone()
        self.last_x = None if state["last_x"] is None else state["last_x"].clone()
        self.last_y = None if state["last_y"] is None else state["last_y"].clone()
        if "replay" in state:
            seen, rx, ry, rt = state["replay"]
            self.updates_seen = int(seen)
            self.replay_x, self.replay_y, self.replay_t = rx.clone(), ry.clone(), rt.clone()


def _gaussian_kl(mu_q: Tensor, sigma_q: Tensor, mu_p: Tensor, sigma_p: Tensor) -> Tensor:
    """KL(N(mu_q, sigma_q^2) || N(mu_p, sigma_p^2)) summed over dimensions."""
    var_ratio = (sigma_q / sigma_p) ** 2
    return 0.5 * (var_ratio + ((mu_q - mu_p) / sigma_p) ** 2 - 1 - torch.log(var_ratio)).sum()
