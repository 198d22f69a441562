"""A scripted (deterministic, stateful) policy for harness tests: ``tests.scripted_policy:make``."""

import numpy as np


class Wave:
    """Joint targets following a slow sine wave; ``reset`` restarts it (the harness must call it)."""

    def __init__(self, observation_space, action_space, seed):
        self.phase = (seed % 100) / 100.0
        self.t = 0

    def act(self, observation):
        self.t += 1
        return (0.5 * np.sin(0.2 * self.t + self.phase + np.arange(20))).astype(np.float32)

    def reset(self):
        self.t = 0


def make(observation_space, action_space, seed):
    return Wave(observation_space, action_space, seed)
