"""Wiring, at the real call sites of main(): the reward that reaches the advantage computation is the one
the stage calls for, and a truncated episode's value target bootstraps from its final observation."""

import gymnasium as gym
import numpy as np
import pytest

import ee_ppo
import ppo
from conftest import SMOKE_FLAGS, read_scalars, run_main


def spy(monkeypatch, owner, name, record):
    """Replace owner.name by a wrapper that appends (copies of its args, its result as returned) to record:
    copies, as the caller may change the arrays in place afterwards."""
    real = getattr(owner, name)

    def wrapper(*args):
        copies = tuple(arg.copy() if isinstance(arg, np.ndarray) else arg for arg in args)
        result = real(*args)
        record.append((copies, result.copy() if isinstance(result, np.ndarray) else result))
        return result

    monkeypatch.setattr(owner, name, wrapper)


@pytest.mark.parametrize("mode", ["rnd", "none"])
def test_ee_advantages_see_r_ext_plus_r_exp_while_exploring_and_r_im_alone_while_imitating(mode, tmp_path, monkeypatch):
    raw_exp, raw_im, reached, scaled = [], [], [], []  # scaled: (iteration, scaler, its input, its output)
    real_scale = ee_ppo.ReturnScaler.__call__

    def record_scaler(self, rewards, terminations):
        result = real_scale(self, rewards, terminations)
        scaled.append((len(reached), id(self), rewards.copy(), result.copy()))
        return result

    monkeypatch.setattr(ee_ppo.ReturnScaler, "__call__", record_scaler)
    spy(monkeypatch, ee_ppo, "exploration_bonus", raw_exp)
    spy(monkeypatch, ee_ppo, "imitation_bonuses", raw_im)
    spy(monkeypatch, ee_ppo, "compute_advantages", reached)
    # 4 rollouts of 512 steps: the first two explore (nu = 1), the last two imitate (nu = 0).
    run_main("ee_ppo", SMOKE_FLAGS + ["--schedule", "first_exp", "--explore-steps", "1024", "--explore-mode", mode],
             tmp_path, monkeypatch)

    assert len(reached) == len(raw_exp) == len(raw_im) == 4
    # Name each scaler by what it was fed: the raw r_exp, the raw r_im, or else the env's reward (r_ext).
    exp_scalers = {scaler for it, scaler, x, _ in scaled if np.array_equal(x, raw_exp[it][1][0].astype(np.float64))}
    im_scalers = {scaler for it, scaler, x, _ in scaled if np.array_equal(x, raw_im[it][1][0])}
    assert len(exp_scalers) == len(im_scalers) == 1 and not exp_scalers & im_scalers
    for iteration, (call_args, _) in enumerate(reached):
        terms = {"r_exp" if scaler in exp_scalers else "r_im" if scaler in im_scalers else "r_ext": output
                 for it, scaler, _, output in scaled if it == iteration}
        r_ext, r_exp = terms["r_ext"], terms["r_exp"]
        r_im = terms.get("r_im", raw_im[iteration][1][0])  # unscaled zeros while the buffer is empty
        rewards = call_args[0]
        if iteration < 2:
            np.testing.assert_allclose(rewards, r_ext + r_exp if mode == "rnd" else r_ext, rtol=0, atol=1e-12)
            assert not np.allclose(rewards, r_im)
        else:
            np.testing.assert_array_equal(rewards, r_im)
            assert np.std(r_im) > 0 and not np.allclose(rewards, r_ext + r_exp)


TRUNCATION = 5


class Counter(gym.Env):
    """Observation 0 at every step but the one the time limit ends, where it is 1; reward 1 per step, never terminal."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1), {}

    def step(self, action):
        self.t += 1
        return np.array([float(self.t == TRUNCATION)]), 1.0, False, False, {}


gym.register("TruncatedCounter-v0", entry_point=Counter, max_episode_steps=TRUNCATION)


@pytest.mark.parametrize("episodic", [False, True])
def test_a_truncated_episodes_value_target_bootstraps_from_its_final_observation_on_the_dense_task_only(
        episodic, tmp_path, monkeypatch):
    # V(s) = the first (normalised) coordinate. The observation statistics only ever see 0 (at a
    # truncation the env returns the next episode's first observation), so the final observation 1 is
    # normalised to the clip, 10: its gamma * V is 9.9, where V of any observation the agent saw is 0.
    monkeypatch.setattr(ppo.Agent, "get_value", lambda self, obs: obs[..., 0].clone())
    scaled, reached = [], []
    spy(monkeypatch, ppo.ReturnScaler, "__call__", scaled)
    spy(monkeypatch, ppo, "compute_advantages", reached)
    run_main("ppo", ["--env", "TruncatedCounter-v0", "--total-timesteps", "128", "--num-steps", "64",
                     "--num-minibatches", "4", "--update-epochs", "1", "--episodic" if episodic else "--no-episodic"],
             tmp_path, monkeypatch)

    assert len(reached) == len(scaled) == 2
    for iteration, ((rewards, _, _, dones, *_), _) in enumerate(reached):
        scaled_reward = scaled[iteration][1]
        run_steps = 64 * iteration + np.arange(1, 65)  # the run's step count after each of the rollout's steps
        truncated = (run_steps % TRUNCATION == 0).reshape(1, 64, 1)  # (seeds, steps, envs)
        np.testing.assert_array_equal(dones, truncated)
        bootstrap = 0.0 if episodic else 0.99 * 10.0
        np.testing.assert_allclose(rewards[truncated], scaled_reward[truncated] + bootstrap, rtol=1e-6)
        np.testing.assert_array_equal(rewards[~truncated], scaled_reward[~truncated])


@pytest.mark.parametrize("task", ["dm_control/cartpole-swingup_sparse-v0", "dm_control/pendulum-swingup-v0",
                                  "ee-rl/SparseHalfCheetah-v5"])
def test_on_a_sparse_task_the_advantages_see_the_episodes_sum_at_its_time_limit_and_0_elsewhere(task, tmp_path,
                                                                                                monkeypatch):
    # As on the MuJoCo tasks: the episodic wrapper pays each 1,000-step episode's dense sum at its truncation, a
    # true end there (no bootstrap). This is ppo.py's short real run on each sparse task (tests/test_sparse_tasks.py
    # runs the other agents): its success rate is logged beside the return.
    scaled, reached = [], []
    spy(monkeypatch, ppo.ReturnScaler, "__call__", scaled)
    spy(monkeypatch, ppo, "compute_advantages", reached)
    run_dir = run_main("ppo", SMOKE_FLAGS + ["--env", task, "--eval-episodes", "0"], tmp_path, monkeypatch)

    scalars = read_scalars(run_dir)
    returns = dict(scalars["charts/episodic_return"])
    assert sorted(returns) == [1000, 2000]
    for iteration, ((rewards, _, _, dones, *_), _) in enumerate(reached):
        (_, r_ext, terminations), scaled_reward = scaled[iteration]
        run_steps = 512 * iteration + np.arange(1, 513)
        ends = np.isin(run_steps, sorted(returns)).reshape(1, 512, 1)
        np.testing.assert_array_equal(dones, ends)
        assert not terminations.any()  # dm_control's and HalfCheetah's episodes only truncate
        np.testing.assert_array_equal(r_ext[~ends], 0.0)
        np.testing.assert_allclose(r_ext[ends], [returns[step] for step in run_steps[ends[0, :, 0]]], rtol=1e-6)
        np.testing.assert_array_equal(rewards, scaled_reward)  # no bootstrap at an episodic truncation
    assert [value for _, value in scalars["charts/success_rate"]] == [float(returns[step] > 0) for step in (1000, 2000)]
