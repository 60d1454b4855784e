"""`FastModeTD3Policy`: the same training-mode flags as SB3's switch, set directly."""

import gymnasium as gym
import pytest
import torch
from stable_baselines3 import TD3
from stable_baselines3.td3.policies import TD3Policy

from pdts.integrations.sb3 import FastModeTD3Policy


def _flags(policy):
    return [m.training for m in (policy, *policy.actor.modules(), *policy.critic.modules(),
                                 *policy.actor_target.modules(), *policy.critic_target.modules())]


def _model(policy_class, **kwargs):
    return TD3(policy_class, gym.make("Pendulum-v1"),
               policy_kwargs={"net_arch": [8], **kwargs}, device="cpu", seed=0)


def test_the_flags_are_those_of_sb3s_switch():
    fast, sb3 = _model(FastModeTD3Policy).policy, _model(TD3Policy).policy
    for mode in (True, False, False, True):
        fast.set_training_mode(mode)
        sb3.set_training_mode(mode)
        assert _flags(fast) == _flags(sb3)
        assert set(_flags(fast)[1:len(list(fast.actor.modules())) + 1]) == {mode}
    with pytest.raises(ValueError, match="boolean"):
        fast.set_training_mode(1)


def test_a_module_with_its_own_train_takes_sb3s_path(monkeypatch):
    class Noisy(torch.nn.Module):
        def train(self, mode=True):  # e.g. a layer that resets a buffer on every switch
            self.switches = getattr(self, "switches", 0) + 1
            return super().train(mode)

        def forward(self, x):
            return x

    policy = _model(FastModeTD3Policy).policy
    calls = []
    monkeypatch.setattr(TD3Policy, "set_training_mode",
                        lambda self, mode: calls.append(mode) or self.actor.train(mode))
    policy.set_training_mode(False)
    assert calls == []
    policy.actor.mu.append(Noisy())
    policy.set_training_mode(True)
    assert calls == [True] and policy.actor.mu[-1].switches == 1


def test_dropout_still_follows_the_mode():
    # a network whose mode matters: evaluation mode turns dropout off, training mode back on
    model = _model(FastModeTD3Policy, net_arch=[32], activation_fn=torch.nn.Identity)
    actor = model.policy.actor
    actor.mu.insert(0, torch.nn.Dropout(0.5))
    obs = torch.ones(64, 3)
    model.policy.set_training_mode(False)
    assert torch.equal(actor(obs), actor(obs))
    model.policy.set_training_mode(True)
    assert not torch.equal(actor(obs), actor(obs))
