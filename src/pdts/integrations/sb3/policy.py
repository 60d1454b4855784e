"""SB3's TD3 policy with a cheaper training-mode switch.

SB3 calls `policy.set_training_mode` three times per environment step at one update per
transition (rollout collection, `predict`, `train`: two of them change the mode), and each call
runs `nn.Module.train` over every module of the actor and the critics. Its attribute writes go
through `nn.Module.__setattr__`'s checks, about 0.3 ms a call here: 7.7 % of a one-update-per-
transition TD3 run at 64-64 (docs/results/dr.md, "TD3 speed"). SB3 has no switch for it, so the
override lives here.
"""

from __future__ import annotations

from torch import nn
from stable_baselines3.td3.policies import TD3Policy


class FastModeTD3Policy(TD3Policy):
    """`TD3Policy` (SB3's `"MlpPolicy"` for TD3) whose `set_training_mode` writes the `training`
    flags directly.

    `nn.Module.train(mode)` sets `training` on a module and recurses into its children; when no
    module of the actor or critic overrides `train`, writing the flag of each module it reaches
    is the same operation, without `__setattr__`'s checks. The training is bitwise
    that of `TD3Policy` (tests/benchmarks/test_dr.py); a module with its own `train` (added by a
    user, say) sends the call down SB3's path. Pass it as the policy:
    `TD3(FastModeTD3Policy, env, ...)`.
    """

    def set_training_mode(self, mode: bool) -> None:
        if not isinstance(mode, bool):  # nn.Module.train's own check
            raise ValueError("training mode is expected to be boolean")
        # the modules `nn.Module.train` would reach, walked through `_modules` directly:
        # `modules()` (a generator with a memo of every module) costs more than the writes
        modules, stack = [], [self.actor, self.critic]
        while stack:
            module = stack.pop()
            if type(module).train is not nn.Module.train:
                super().set_training_mode(mode)
                return
            modules.append(module)
            stack.extend(child for child in module._modules.values() if child is not None)
        for module in modules:
            module.__dict__["training"] = mode
        self.__dict__["training"] = mode
