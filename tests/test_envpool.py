"""The envpool backend steps the same tasks as Gymnasium: wrappers.EnvpoolVectorEnv beside Gymnasium's
SyncVectorEnv (SAME_STEP) over RecordEpisodeStatistics and EpisodicReward, as the agent scripts make it; and
the scripts' --env-backend: what a run records, and how a run made before the backend existed resumes."""

import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import read_scalars, run_main
from wrappers import EnvpoolVectorEnv, EpisodicReward

pytest.importorskip("envpool", reason="envpool is not installed (the scripts then step Gymnasium's envs)")

# How many steps from a zero-noise reset the two agree to 1e-6 (observations and rewards), under random actions.
# Measured (envpool 1.2.5 beside gymnasium 1.4.0, mujoco 4.1.0, 300 steps): Hopper and Walker2d stay within 1e-12
# throughout (episode ends and resets included); Swimmer passes 1e-6 at step 178, HalfCheetah at step 61: another
# MuJoCo build's float rounding, which grows chaotically. Ant and Humanoid part at 2e-6 at the first step (their
# contact forces are in the observation), 1e-3 to 1e-2 by step 10; their episodes still end at the same steps.
AGREE_FOR = {"Hopper-v5": 300, "Walker2d-v5": 300, "Swimmer-v5": 120, "HalfCheetah-v5": 40}
CONTACT_RICH = ("Ant-v5", "Humanoid-v5")
SAME_ENDS_FOR = 60  # steps over which Ant's and Humanoid's episodes end alike (Ant's part at step 107 here)


def gymnasium_envs(env_id: str, episodic: bool, num_envs: int, **task_kwargs) -> gym.vector.SyncVectorEnv:
    def thunk():
        env = gym.wrappers.RecordEpisodeStatistics(gym.make(env_id, **task_kwargs))
        return EpisodicReward(env) if episodic else env

    return gym.vector.SyncVectorEnv([thunk] * num_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def step_both(env_id: str, episodic: bool, steps: int, actions=None):
    """Two envs each, from zero-noise resets, under the same float32 actions; yields both steps' outputs."""
    reference = gymnasium_envs(env_id, episodic, 2, reset_noise_scale=0.0)
    pool = EnvpoolVectorEnv(env_id, episodic, 2, reset_noise_scale=0.0)
    obs_reference, _ = reference.reset(seed=[1, 2])
    obs_pool, _ = pool.reset(seed=[1, 2])
    np.testing.assert_allclose(obs_pool, obs_reference, rtol=0, atol=1e-12)
    space = reference.single_action_space
    if actions is None:
        actions = np.random.default_rng(0).uniform(space.low, space.high, (steps, 2, *space.shape)).astype(np.float32)
    for action in actions:
        yield reference.step(action), pool.step(action)
    reference.close()
    pool.close()


def ends(step_output) -> tuple:
    _, _, terminations, truncations, _ = step_output
    return tuple(terminations), tuple(truncations)


@pytest.mark.parametrize("episodic", [True, False], ids=["episodic", "dense"])
@pytest.mark.parametrize("env_id", list(AGREE_FOR))
def test_observations_rewards_and_episode_ends_equal_gymnasiums(env_id, episodic):
    episodes = 0
    for reference, pool in step_both(env_id, episodic, AGREE_FOR[env_id]):
        np.testing.assert_allclose(pool[0], reference[0], rtol=0, atol=1e-6)  # the next (or reset) observation
        np.testing.assert_allclose(pool[1], reference[1], rtol=1e-7, atol=1e-6)  # the reward (episodic: the sum; envpool pays float32)
        assert ends(pool) == ends(reference)
        if "final_obs" in reference[4]:
            done = np.logical_or(reference[2], reference[3])
            for env_idx in np.flatnonzero(done):  # the last observation, which a dense truncation bootstraps from
                np.testing.assert_allclose(pool[4]["final_obs"][env_idx], reference[4]["final_obs"][env_idx], atol=1e-6)
            for key in ("r", "l"):  # charts/episodic_return (the dense return) and charts/episodic_length
                np.testing.assert_allclose(pool[4]["final_info"]["episode"][key][done],
                                           reference[4]["final_info"]["episode"][key][done], rtol=1e-6, atol=1e-6)
            np.testing.assert_array_equal(pool[4]["final_info"]["_episode"], reference[4]["final_info"]["_episode"])
            episodes += done.sum()
        else:
            assert "final_obs" not in pool[4]
    if env_id in ("Hopper-v5", "Walker2d-v5"):
        assert episodes >= 4, "random actions end several episodes, so the autoreset is compared too"


@pytest.mark.parametrize("env_id", CONTACT_RICH)
def test_contact_rich_tasks_agree_at_the_first_step_and_end_episodes_alike(env_id):
    for step, (reference, pool) in enumerate(step_both(env_id, True, SAME_ENDS_FOR), start=1):
        if step == 1:
            np.testing.assert_allclose(pool[0], reference[0], rtol=0, atol=1e-5)
            np.testing.assert_allclose(pool[1], reference[1], rtol=0, atol=1e-5)
        assert ends(pool) == ends(reference), f"step {step}"


def test_the_time_limit_truncates_at_1000_steps_and_the_episodic_reward_pays_the_sum():
    # Swimmer never terminates: both truncate at step 1000 exactly, paying the dense sum there and 0 before.
    actions = np.zeros((1001, 2, 2), dtype=np.float32)
    for step, (reference, pool) in enumerate(step_both("Swimmer-v5", True, 1001, actions), start=1):
        assert ends(pool) == ends(reference) == ((False, False), (step == 1000,) * 2)
        np.testing.assert_allclose(pool[1], reference[1], rtol=1e-6, atol=1e-9)
        if step != 1000:
            assert not pool[1].any()
        elif step == 1000:
            np.testing.assert_allclose(pool[1], pool[4]["final_info"]["episode"]["r"], rtol=1e-12)
            np.testing.assert_array_equal(pool[4]["final_info"]["episode"]["l"], [1000, 1000])
            np.testing.assert_allclose(pool[0], reference[0], atol=1e-6)  # the next episode's first observation


@pytest.mark.parametrize("env_id", ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Swimmer-v5", "Ant-v5", "Humanoid-v5"])
def test_reset_noise_follows_the_tasks_own_distribution(env_id):
    """Initial observations of 200 seeded resets: envpool draws its noise from another generator, so the numbers
    differ, but each observation component's mean and std must be Gymnasium's, within sampling error."""
    n = 200
    pool = EnvpoolVectorEnv(env_id, True, n)
    pool_obs, _ = pool.reset(seed=list(range(n)))
    pool.close()
    env = gym.make(env_id)
    reference_obs = np.array([env.reset(seed=seed)[0] for seed in range(n)])
    env.close()
    std_pool, std_reference = pool_obs.std(0), reference_obs.std(0)
    noisy = std_reference > 1e-8  # components the reset noise moves (others differ by float rounding at most)
    assert noisy.sum() >= 5
    assert np.all(std_pool[~noisy] < 1e-8)
    np.testing.assert_allclose(pool_obs.mean(0)[~noisy], reference_obs.mean(0)[~noisy], atol=1e-8)
    standard_error = np.sqrt((std_pool[noisy] ** 2 + std_reference[noisy] ** 2) / n)
    assert np.all(np.abs(pool_obs.mean(0)[noisy] - reference_obs.mean(0)[noisy]) < 5 * standard_error)
    assert np.all((std_pool[noisy] / std_reference[noisy] > 0.75) & (std_pool[noisy] / std_reference[noisy] < 1.33))


def test_each_env_is_seeded_alone():
    """Env j's episodes depend on its own seed only, so seed k's envs beside other seeds' step as they do alone."""
    together = EnvpoolVectorEnv("Hopper-v5", True, 3)
    alone = EnvpoolVectorEnv("Hopper-v5", True, 1)
    obs_together, _ = together.reset(seed=[4, 5, 6])
    obs_alone, _ = alone.reset(seed=[5])
    np.testing.assert_array_equal(obs_together[1:2], obs_alone)
    actions = np.random.default_rng(0).uniform(-1, 1, (200, 3, 3)).astype(np.float32)
    for action in actions:  # through several episode ends: the autoreset's noise is the env's own too
        obs_together, reward_together, *_ = together.step(action)
        obs_alone, reward_alone, *_ = alone.step(action[1:2])
        np.testing.assert_array_equal(obs_together[1:2], obs_alone)
        np.testing.assert_array_equal(reward_together[1:2], reward_alone)


def saved_backend(run_dir) -> str:
    return torch.load(run_dir / "checkpoint.pt", weights_only=False)["args"]["env_backend"]


SHORT = ["--env", "Hopper-v5", "--total-timesteps", "1024", "--num-steps", "512", "--num-minibatches", "4",
         "--update-epochs", "1", "--eval-episodes", "0"]


@pytest.mark.parametrize("given, stepped", [([], "gymnasium"), (["--env-backend", "envpool"], "envpool")])
def test_a_run_says_which_backend_stepped_it(given, stepped, tmp_path, monkeypatch):
    assert saved_backend(run_main("ppo", SHORT + given, tmp_path, monkeypatch)) == stepped


def test_a_run_made_before_the_envpool_backend_resumes_on_gymnasium(tmp_path, monkeypatch):
    run_dir = run_main("ppo", SHORT + ["--save-every", "1", "--env-backend", "envpool"], tmp_path, monkeypatch)
    checkpoint = torch.load(run_dir / "checkpoint.pt", weights_only=False)
    del checkpoint["args"]["env_backend"]  # as the scripts saved it until the backend existed
    checkpoint["args"]["total_timesteps"] = 2048
    torch.save(checkpoint, run_dir / "checkpoint.pt")
    monkeypatch.setattr(sys, "argv", ["ppo.py", "--resume", str(run_dir)])
    __import__("ppo").main()
    assert saved_backend(run_dir) == "gymnasium"
    assert [step for step, _ in read_scalars(run_dir)["charts/SPS"]] == [512, 1024, 1536, 2048]
