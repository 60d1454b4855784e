"""SB3's TD3 policy without the redundant mode switches of its training loop.

SB3 calls `policy.set_training_mode` two or three times per environment step (rollout
collection, `predict`, `train`), and each call runs `nn.Module.train` over every module of the
actor and the critics, whose attribute writes cost 0.2-0.5 ms here: at one update per
transition with 64-64 networks that is about a tenth of a TD3 run (docs/results/dr.md, "TD3
speed"). SB3 has no switch for it, so the override lives here.
"""

from __future__ import annotations

from stable_baselines3.td3.policies import TD3Policy


class ModeCachingTD3Policy(TD3Policy):
    """`TD3Policy` (SB3's `"MlpPolicy"` for TD3) whose `set_training_mode` returns at once when
    the policy, its actor and its critic are already in the requested mode.

    For networks whose mode changes nothing (no dropout or batch norm, as in SB3's MLPs) the
    training is bitwise the same as with `TD3Policy`; with such layers, the mode still changes
    whenever it is asked to differ from the one the actor and critic are in. Pass it as the
    policy: `TD3(ModeCachingTD3Policy, env, ...)`.
    """

    def set_training_mode(self, mode: bool) -> None:
        if self.training == mode and self.actor.training == mode and (
                self.critic.training == mode):
            return
        super().set_training_mode(mode)
