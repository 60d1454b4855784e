"""Functional MAML over any `torch.nn.Module`, batched over the tasks of an iteration.

Every per-task computation (inner SGD steps, query loss, evaluation) is written for one task and
lifted to a batch of `T` tasks with `torch.func.vmap`, so there is no Python loop over tasks; the
only Python loop is over inner steps. Parameters are handled as `{name: tensor}` dicts and fed to
the module with `torch.func.functional_call`, so the module itself is never modified by adaptation.

Shapes follow the botorch convention: `T x K x in` is `T` tasks with `K` points of `in` features.

Two inner-loop modes:

- `first_order=True` (FOMAML, what the authors' sinusoid code does: the inner gradient is taken
  without `create_graph`). The adapted parameters are `theta - lr * stopgrad(g)`, so the Jacobian of
  the adapted parameters w.r.t. `theta` is the identity and the meta-gradient is the sum of the
  query-loss gradients at the adapted parameters.
- `first_order=False` (full second-order MAML): autograd differentiates through the inner steps.

Example (sinusoid, as in the paper):

>>> import torch
>>> net = torch.nn.Sequential(torch.nn.Linear(1, 40), torch.nn.ReLU(), torch.nn.Linear(40, 1))
>>> maml = MAML(net, inner_lr=0.001, inner_steps=1)
>>> opt = torch.optim.Adam(net.parameters(), lr=0.001)
>>> x_s, x_q = torch.rand(16, 10, 1), torch.rand(16, 10, 1)
>>> losses = maml.meta_step(opt, x_s, torch.sin(x_s), x_q, torch.sin(x_q))
>>> losses.shape
torch.Size([16])
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch
from torch import Tensor, nn
from torch.func import functional_call, vmap

from pdts.errors import InputDataError, check_nonnegative, check_positive_int

Params = dict[str, Tensor]
LossFn = Callable[[Tensor, Tensor], Tensor]

__all__ = ["MAML", "Params"]


def _mse(pred: Tensor, target: Tensor) -> Tensor:
    return torch.mean((pred - target) ** 2)


_LOSSES: dict[str, LossFn] = {"mse": _mse}


class MAML:
    """Batched functional MAML (first- or second-order) with a plain-SGD inner loop.

    Args:
        model: any module mapping a `K x in` batch to `K x out` predictions. Its parameters with
            `requires_grad=True` are the meta-parameters; frozen parameters and buffers are used
            as constants. It must be vmap-compatible (no in-place state updates such as batch-norm
            running statistics in training mode, no dropout).
        inner_lr: step size `alpha` of the inner SGD update.
        inner_steps: number of inner SGD steps used in training (`adapt`, `query_losses`,
            `meta_step`); `evaluate` takes its own count.
        first_order: detach the inner gradient (FOMAML, the authors' choice) instead of
            differentiating through the inner steps.
        loss: `"mse"` or a callable `(pred, target) -> scalar` for one task; used for both the
            inner and the query loss.
    """

    def __init__(
        self,
        model: nn.Module,
        inner_lr: float,
        inner_steps: int = 1,
        first_order: bool = True,
        loss: str | LossFn = "mse",
    ) -> None:
        if not isinstance(model, nn.Module):
            raise InputDataError(f"`model` must be a torch.nn.Module; got {type(model).__name__}")
        self.model = model
        self.inner_lr = check_nonnegative(inner_lr, "inner_lr")
        self.inner_steps = check_positive_int(inner_steps, "inner_steps", minimum=0)
        self.first_order = bool(first_order)
        if isinstance(loss, str):
            if loss not in _LOSSES:
                raise InputDataError(
                    f"`loss` must be one of {list(_LOSSES)} or a callable; got {loss!r}"
                )
            self.loss_fn: LossFn = _LOSSES[loss]
        elif callable(loss):
            self.loss_fn = loss
        else:
            raise InputDataError(
                f"`loss` must be a string or a callable; got {type(loss).__name__}"
            )

        # Built once: the wrapper is cheap to call but not free to construct, and `meta_step`
        # runs tens of thousands of times per benchmark run.
        self._loss_batched = vmap(self._task_loss, in_dims=(0, 0, 0))

    # ------------------------------------------------------------------ per-task building block
    def _task_loss(self, params: Params, x: Tensor, y: Tensor) -> Tensor:
        # Keys missing from `params` (frozen parameters, buffers) fall back to the module's own.
        return self.loss_fn(functional_call(self.model, params, (x,)), y)

    # ------------------------------------------------------------------ public API
    def meta_params(self) -> Params:
        """The meta-parameters: the model's parameters that require grad, by name (not copies)."""
        return {n: p for n, p in self.model.named_parameters() if p.requires_grad}

    def adapt(
        self,
        params: Mapping[str, Tensor] | None,
        x_support: Tensor,
        y_support: Tensor,
        *,
        steps: int | None = None,
        lr: float | None = None,
    ) -> Params:
        """Run the inner SGD loop on every task of the batch at once.

        Args:
            params: unbatched starting parameters (`self.meta_params()` if None), e.g. the
                meta-parameters or a detached copy of them.
            x_support: `T x K x in` support inputs.
            y_support: `T x K x out` support targets.
            steps: number of SGD steps (default `inner_steps`); 0 returns `params` broadcast.
            lr: inner step size (default `inner_lr`).

        Returns:
            The adapted parameters, each with a leading task dimension `T`. In second-order mode
            (and with grad enabled) they carry the graph through the inner steps; in first-order
            mode they depend on `params` with identity Jacobian.
        """
        steps = self.inner_steps if steps is None else check_positive_int(steps, "steps", minimum=0)
        lr = self.inner_lr if lr is None else check_nonnegative(lr, "lr")
        current = dict(self.meta_params() if params is None else params)
        n_tasks = _check_pair(x_support, y_support, "support")
        batched = False
        for _ in range(steps):
            g = self._inner_grads(current, batched, x_support, y_support)
            # The first step broadcasts the shared `d`-shaped params against the `T x d` grads.
            current = {k: v - lr * g[k] for k, v in current.items()}
            batched = True
        if not batched:
            current = {k: v.expand(n_tasks, *v.shape) for k, v in current.items()}
        return current

    def query_losses(
        self,
        params: Mapping[str, Tensor] | None,
        x_support: Tensor,
        y_support: Tensor,
        x_query: Tensor,
        y_query: Tensor,
    ) -> Tensor:
        """Per-task query loss after `inner_steps` of adaptation on the support set.

        Args:
            params: unbatched starting parameters (`self.meta_params()` if None).
            x_support, y_support: `T x K x in` and `T x K x out` support data.
            x_query, y_query: `T x Q x in` and `T x Q x out` query data.

        Returns:
            A `T` tensor, differentiable w.r.t. `params` (first- or second-order, per the mode), so
            `losses.sum().backward()` produces the (FO)MAML meta-gradient.
        """
        _check_batch(x_support, y_support, x_query, y_query)
        adapted = self.adapt(params, x_support, y_support)
        return self._loss_batched(adapted, x_query, y_query)

    def meta_step(
        self,
        optimizer: torch.optim.Optimizer,
        x_support: Tensor,
        y_support: Tensor,
        x_query: Tensor,
        y_query: Tensor,
        weights: Tensor | Any | None = None,
    ) -> Tensor:
        """One outer update on `sum_t w_t * L_t` (the authors: Adam on the sum of query MSEs).

        Args:
            optimizer: optimiser over (a superset of) `self.meta_params()`; it is zeroed first.
            x_support, y_support: `T x K x in` and `T x K x out` support data.
            x_query, y_query: `T x Q x in` and `T x Q x out` query data.
            weights: optional `T` per-task weights on the query losses (DRM/GDRM); weight 0 drops
                a task's contribution to the gradient.

        Returns:
            The detached `T` per-task query losses (unweighted), e.g. the risk labels.
        """
        params = self.meta_params()
        n_tasks = x_support.shape[0]
        w = None if weights is None else _as_weights(weights, n_tasks, x_support)
        optimizer.zero_grad()
        losses = self.query_losses(params, x_support, y_support, x_query, y_query)
        objective = losses.sum() if w is None else (w * losses).sum()
        objective.backward()
        losses = losses.detach()
        optimizer.step()
        return losses

    @torch.no_grad()
    def evaluate(
        self,
        x_support: Tensor,
        y_support: Tensor,
        x_eval: Tensor,
        y_eval: Tensor,
        steps: int | None = None,
        lr: float | None = None,
        *,
        chunk_size: int | None = None,
    ) -> Tensor:
        """Per-task loss after `steps` SGD steps from the current meta-parameters.

        Nothing is written to the model or its gradients.

        Args:
            x_support, y_support: `T x K x in` and `T x K x out` support data.
            x_eval: `T x N x in` evaluation inputs, or `N x in` shared by all tasks (a grid).
            y_eval: `T x N x out` evaluation targets.
            steps: inner SGD steps (default `inner_steps`).
            lr: inner step size (default `inner_lr`).
            chunk_size: tasks per vmapped chunk of the evaluation forward pass, to bound the
                `chunk x N x hidden` activations (None: about 2.5e4 evaluation points per chunk).
                The inner loop always runs on all `T` tasks at once.

        Returns:
            A `T` tensor of per-task losses (detached).
        """
        n_tasks = _check_pair(x_support, y_support, "support")
        shared_x = x_eval.ndim == x_support.ndim - 1
        if y_eval.shape[0] != n_tasks or (not shared_x and x_eval.shape[0] != n_tasks):
            raise InputDataError(
                f"`x_eval`/`y_eval` must cover the {n_tasks} support tasks; got shapes "
                f"{tuple(x_eval.shape)} and {tuple(y_eval.shape)}"
            )
        if chunk_size is None:
            # About 2.5e4 evaluation points per chunk keeps the `chunk x N x hidden` activations
            # cache-sized; on the sinusoid test (N = 1000) that is 25 tasks, ~2.5x faster than
            # one 1000-task batch.
            n_points = x_eval.shape[0] if shared_x else x_eval.shape[1]
            chunk_size = max(1, 25_000 // max(1, n_points))
        chunk_size = check_positive_int(chunk_size, "chunk_size")
        # Detached start so the inner loop never touches the meta-parameters' autograd state.
        start = {k: v.detach() for k, v in self.meta_params().items()}
        # The inner loop runs on all tasks at once (its memory is only T x n_params plus the
        # small support batch); only the large evaluation forward pass is chunked.
        adapted = self.adapt(start, x_support, y_support, steps=steps, lr=lr)
        loss_fn = vmap(
            self._task_loss, in_dims=(0, None if shared_x else 0, 0), chunk_size=chunk_size
        )
        return loss_fn(adapted, x_eval, y_eval)

    # ------------------------------------------------------------------ internals
    def _inner_grads(
        self, current: Params, batched: bool, x_support: Tensor, y_support: Tensor
    ) -> Params:
        """Per-task gradients `T x d` of the support loss at `current` (shared or batched)."""
        n_tasks = x_support.shape[0]
        create_graph = (
            not self.first_order
            and torch.is_grad_enabled()
            and all(v.requires_grad for v in current.values())
        )
        # Tasks do not interact inside the vmapped loss, so the gradient of the summed loss w.r.t.
        # task t's copy of the parameters is task t's own gradient. Plain autograd on the vmapped
        # forward is ~25% faster here than vmap(torch.func.grad) and gives the same numbers.
        with torch.enable_grad():
            leaves = {}
            for k, v in current.items():
                if not batched:
                    v = v.expand(n_tasks, *v.shape)
                if not create_graph:
                    # First order: stop the gradient, so the adapted params depend on the
                    # meta-params with identity Jacobian (FOMAML), and nothing is kept for the
                    # outer backward pass.
                    v = v.detach().requires_grad_()
                leaves[k] = v
            loss = self._loss_batched(leaves, x_support, y_support).sum()
            grads = torch.autograd.grad(
                loss,
                list(leaves.values()),
                create_graph=create_graph,
                allow_unused=True,
                materialize_grads=True,
            )
        return dict(zip(leaves, grads))


def _check_pair(x: Tensor, y: Tensor, name: str) -> int:
    if not isinstance(x, Tensor) or not isinstance(y, Tensor):
        raise InputDataError(
            f"`x_{name}`/`y_{name}` must be torch tensors; got "
            f"{type(x).__name__}/{type(y).__name__}"
        )
    if x.ndim < 2 or y.ndim < 2 or x.shape[:2] != y.shape[:2]:
        raise InputDataError(
            f"`x_{name}` and `y_{name}` must be `T x K x ...` with matching T and K; got "
            f"{tuple(x.shape)} and {tuple(y.shape)}"
        )
    return int(x.shape[0])


def _check_batch(x_support: Tensor, y_support: Tensor, x_query: Tensor, y_query: Tensor) -> None:
    n_support = _check_pair(x_support, y_support, "support")
    n_query = _check_pair(x_query, y_query, "query")
    if n_query != n_support:
        raise InputDataError(
            f"`x_query` must have as many tasks as `x_support` ({n_support}); got {n_query}"
        )


def _as_weights(weights: Any, n_tasks: int, like: Tensor) -> Tensor:
    w = torch.as_tensor(weights, dtype=like.dtype, device=like.device).detach()
    if w.shape != (n_tasks,):
        raise InputDataError(f"`weights` must have shape ({n_tasks},); got {tuple(w.shape)}")
    if not torch.isfinite(w).all():
        raise InputDataError("`weights` must be finite; got NaN/inf")
    return w
