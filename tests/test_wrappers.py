"""The episodic-reward wrapper: the episode's sum at its last step, 0 elsewhere, in every setting."""

import gymnasium as gym
import numpy as np
import pytest

from wrappers import EpisodicReward


class CountingEnv(gym.Env):
    """Step t of an episode (t = 1, 2, ...) pays reward `scale * t`; the episode terminates after
    `length` steps (never, if length is None)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,))
    action_space = gym.spaces.Box(-1.0, 1.0, (1,))

    def __init__(self, length=None, scale=1.0):
        self.length, self.scale, self.t = length, scale, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        terminated = self.length is not None and self.t >= self.length
        return np.full(1, self.t, dtype=np.float32), self.scale * self.t, terminated, False, {}


def rollout(env, steps):
    env.reset(seed=0)
    out = []
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((reward, terminated, truncated, info["external_reward"]))
        if terminated or truncated:
            env.reset()
    return out


def test_sum_paid_at_termination_and_zero_elsewhere():
    steps = rollout(EpisodicReward(CountingEnv(length=4)), 8)
    assert [r for r, *_ in steps] == [0, 0, 0, 1 + 2 + 3 + 4, 0, 0, 0, 10]
    assert [external for *_, external in steps] == [1, 2, 3, 4, 1, 2, 3, 4]


def test_sum_paid_at_time_limit_truncation():
    env = EpisodicReward(gym.wrappers.TimeLimit(CountingEnv(length=None, scale=0.5), max_episode_steps=3))
    steps = rollout(env, 6)
    assert [r for r, *_ in steps] == [0, 0, 0.5 * (1 + 2 + 3), 0, 0, 3.0]
    assert [(te, tr) for _, te, tr, _ in steps][2] == (False, True)


def test_reset_mid_episode_starts_a_fresh_sum():
    env = EpisodicReward(CountingEnv(length=3))
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.step(env.action_space.sample())  # 1 + 2 accumulated, then abandoned
    env.reset()
    rewards = [env.step(env.action_space.sample())[1] for _ in range(3)]
    assert rewards == [0, 0, 1 + 2 + 3]


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.SAME_STEP, gym.vector.AutoresetMode.NEXT_STEP])
def test_inside_sync_vector_env(mode):
    # Two envs of different episode lengths, so their episodes end out of step with each other.
    envs = gym.vector.SyncVectorEnv([lambda: EpisodicReward(CountingEnv(length=3)),
                                     lambda: EpisodicReward(CountingEnv(length=2, scale=10.0))],
                                    autoreset_mode=mode)
    envs.reset(seed=0)
    rewards = np.array([envs.step(np.zeros((2, 1), dtype=np.float32))[1] for _ in range(7)])
    if mode == gym.vector.AutoresetMode.SAME_STEP:
        # Every step is a real transition: the sum lands on each episode's last step.
        expected = [[0, 0], [0, 30], [6, 0], [0, 30], [0, 0], [6, 30], [0, 0]]
    else:
        # NEXT_STEP inserts a dummy reset step (reward 0) after each episode's last step.
        expected = [[0, 0], [0, 30], [6, 0], [0, 0], [0, 30], [0, 0], [6, 0]]
    np.testing.assert_array_equal(rewards, expected)


def test_hopper_episodic_sum_equals_dense_return():
    """On the real task, with the same seed and actions, the paid sum is the dense episode return."""
    dense = gym.wrappers.RecordEpisodeStatistics(gym.make("Hopper-v5"))
    episodic = EpisodicReward(gym.wrappers.RecordEpisodeStatistics(gym.make("Hopper-v5")))
    actions = np.random.default_rng(0).uniform(-1, 1, (200, 3))
    dense.reset(seed=3)
    episodic.reset(seed=3)
    dense_total, episodic_rewards = 0.0, []
    for action in actions:
        _, r_dense, term, trunc, _ = dense.step(action)
        _, r_episodic, term_e, trunc_e, info = episodic.step(action)
        assert (term, trunc) == (term_e, trunc_e) and info["external_reward"] == r_dense
        dense_total += r_dense
        episodic_rewards.append(r_episodic)
        if term or trunc:
            break
    assert term or trunc, "a random Hopper falls within 200 steps"
    assert episodic_rewards[:-1] == [0.0] * (len(episodic_rewards) - 1)
    assert episodic_rewards[-1] == pytest.approx(dense_total, rel=1e-12)
    assert episodic_rewards[-1] == pytest.approx(info["episode"]["r"], rel=1e-6)
