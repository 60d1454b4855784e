"""Integrations of the task samplers with learners (batched functional MAML, RL wrappers)."""
