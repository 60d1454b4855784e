"""`ModeCachingTD3Policy`: skips only the mode switches that would change nothing."""

import gymnasium as gym
import torch
from stable_baselines3 import TD3
from stable_baselines3.td3.policies import TD3Policy

from pdts.integrations.sb3 import ModeCachingTD3Policy


def _modes(policy):
    return {m.training for m in (*policy.actor.modules(), *policy.critic.modules())}


def test_it_switches_when_the_mode_differs_and_skips_when_it_does_not(monkeypatch):
    model = TD3(ModeCachingTD3Policy, gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [8]},
                device="cpu", seed=0)
    policy = model.policy
    calls = []
    monkeypatch.setattr(TD3Policy, "set_training_mode",
                        lambda self, mode: (calls.append(mode), self.actor.train(mode),
                                            self.critic.train(mode),
                                            setattr(self, "training", mode)) and None)
    policy.set_training_mode(False)
    policy.set_training_mode(False)  # already in evaluation mode: skipped
    assert _modes(policy) == {False} and calls == [False]
    policy.set_training_mode(True)
    policy.set_training_mode(True)
    assert _modes(policy) == {True} and calls == [False, True]
    policy.actor.train(False)  # changed behind the policy's back: the next call switches again
    policy.set_training_mode(True)
    assert calls == [False, True, True] and _modes(policy) == {True}


def test_dropout_still_follows_the_mode():
    # a network whose mode matters: evaluation mode turns dropout off, training mode back on
    kwargs = {"net_arch": [32], "activation_fn": torch.nn.Identity}
    model = TD3(ModeCachingTD3Policy, gym.make("Pendulum-v1"), policy_kwargs=kwargs,
                device="cpu", seed=0)
    actor = model.policy.actor
    actor.mu.insert(0, torch.nn.Dropout(0.5))
    obs = torch.ones(64, 3)
    model.policy.set_training_mode(False)
    assert torch.equal(actor(obs), actor(obs))
    model.policy.set_training_mode(True)
    assert not torch.equal(actor(obs), actor(obs))
