"""ee_ppo.py: the nu schedules at their boundaries, the per-stage reward, random mode, end-to-end runs, bad input."""

import gymnasium as gym
import numpy as np
import pytest

import ee_ppo
from conftest import SMOKE_FLAGS, read_scalars, run_cli, run_main
from test_ppo_gasil import GASIL_TAGS
from test_ppo_rnd import RND_TAGS

EE_TAGS = RND_TAGS | GASIL_TAGS | {"charts/nu"}


def args(**overrides) -> ee_ppo.Args:
    return ee_ppo.Args(**overrides)


@pytest.mark.parametrize("step, nu", [(0, 1), (249_999, 1), (250_000, 0), (999_999, 0), (1_000_000, 1),
                                      (1_249_999, 1), (1_250_000, 0), (2_999_999, 0)])
def test_interval_schedule_at_its_boundaries(step, nu):
    assert ee_ppo.exploration_weight(step, args(schedule="interval")) == nu


@pytest.mark.parametrize("step, nu", [(0, 1), (299_999, 1), (300_000, 0), (300_001, 0), (2_999_999, 0)])
def test_first_exp_schedule_at_its_boundary(step, nu):
    assert ee_ppo.exploration_weight(step, args(schedule="first_exp")) == nu


def test_interval_schedule_with_other_constants():
    a = args(schedule="interval", period=100, duty=0.1)
    assert [ee_ppo.exploration_weight(step, a) for step in (0, 9, 10, 99, 100, 109, 110)] == [1, 1, 0, 0, 1, 1, 0]


def terms(seed: int):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(3, 8, 2))  # ext, exp, im


@pytest.mark.parametrize("mode", ["rnd", "none"])
def test_imitation_stage_reward_is_r_im_alone(mode):
    ext, exp, im = terms(0)
    nu = np.zeros((8, 2))
    reward = ee_ppo.mix_rewards(ext, exp, im, nu, args(explore_mode=mode))
    np.testing.assert_array_equal(reward, im)
    other_ext, other_exp, _ = terms(1)
    np.testing.assert_array_equal(ee_ppo.mix_rewards(other_ext * 100, other_exp, im, nu, args(explore_mode=mode)),
                                  reward)  # r_ext (and r_exp) change nothing


def test_exploration_stage_reward_is_r_ext_plus_r_exp_and_ignores_d():
    ext, exp, im = terms(0)
    nu = np.ones((8, 2))
    reward = ee_ppo.mix_rewards(ext, exp, im, nu, args())
    np.testing.assert_allclose(reward, ext + exp)
    np.testing.assert_array_equal(ee_ppo.mix_rewards(ext, exp, np.full_like(im, np.nan), nu, args()), reward)
    np.testing.assert_array_equal(ee_ppo.mix_rewards(ext, exp, im, nu, args(explore_mode="none")), ext)  # "no exp"


def test_a_rollout_across_a_stage_boundary_mixes_per_transition():
    ext, exp, im = terms(0)
    nu = np.zeros((8, 2))
    nu[:3] = 1.0
    reward = ee_ppo.mix_rewards(ext, exp, im, nu, args())
    np.testing.assert_allclose(reward[:3], (ext + exp)[:3])
    np.testing.assert_array_equal(reward[3:], im[3:])


def test_direct_matches_its_formula():
    ext, exp, im = terms(0)
    a = args(schedule="direct", direct_alpha=0.8, beta=4.0)
    for nu in (np.zeros((8, 2)), np.ones((8, 2))):  # nu plays no part
        np.testing.assert_allclose(ee_ppo.mix_rewards(ext, exp, im, nu, a), 0.8 * im + 0.2 * ext + 4.0 * exp)


SHORT = SMOKE_FLAGS + ["--buffer-size", "3"]


@pytest.mark.parametrize("flags, expected_nu", [
    (["--schedule", "interval", "--period", "1024", "--duty", "0.5"], [1, 0, 1, 0]),
    (["--schedule", "first_exp", "--explore-steps", "768"], [1, 0.5, 0, 0]),
    (["--schedule", "first_exp", "--explore-steps", "768", "--explore-mode", "none"], [1, 0.5, 0, 0]),
    (["--schedule", "interval", "--period", "2048", "--duty", "0.25", "--explore-mode", "random"], [1, 0, 0, 0]),
])
def test_end_to_end_logs_nu_and_every_tag(flags, expected_nu, tmp_path, monkeypatch):
    scalars = read_scalars(run_main("ee_ppo", SHORT + flags, tmp_path, monkeypatch))
    assert EE_TAGS <= set(scalars)
    assert scalars["charts/nu"] == [(512, expected_nu[0]), (1024, expected_nu[1]), (1536, expected_nu[2]),
                                    (2048, expected_nu[3])]


def test_direct_end_to_end(tmp_path, monkeypatch):
    scalars = read_scalars(run_main("ee_ppo", SHORT + ["--schedule", "direct", "--beta", "2"], tmp_path, monkeypatch))
    assert (EE_TAGS - {"charts/nu"}) <= set(scalars) and "charts/nu" not in scalars


def test_random_mode_takes_random_actions_and_updates_the_policy_only_on_its_own(tmp_path, monkeypatch):
    executed = []
    make_env = ee_ppo.make_env

    def recording_make_env(env_id, episodic):
        def thunk():
            env = make_env(env_id, episodic)()
            return gym.wrappers.TransformAction(env, lambda a: executed.append(np.array(a)) or a, env.action_space)
        return thunk

    monkeypatch.setattr(ee_ppo, "make_env", recording_make_env)
    flags = SHORT + ["--schedule", "first_exp", "--explore-steps", "1024", "--explore-mode", "random"]
    scalars = read_scalars(run_main("ee_ppo", flags, tmp_path, monkeypatch))
    actions = np.array(executed)
    random_part, policy_part = actions[:1024], actions[1024:]
    # Uniform on [-1, 1]: variance 1/3 and never exactly at a bound; the initial policy's N(0, 1) actions,
    # clipped to [-1, 1], sit on a bound about a third of the time.
    assert abs(random_part.var() - 1 / 3) < 0.03 and np.mean(np.abs(random_part) == 1.0) == 0.0
    assert np.mean(np.abs(policy_part) == 1.0) > 0.2
    # No PPO update from rollouts of random actions only: the policy loss appears once the policy acts.
    assert [step for step, _ in scalars["losses/policy_loss"]] == [1536, 2048]
    assert scalars["charts/buffer_size"][1][1] > 0  # the random episodes fill the buffer


def test_same_seed_gives_identical_numbers(tmp_path, monkeypatch):
    flags = SHORT + ["--schedule", "interval", "--period", "1024", "--seed", "4"]
    first, second = (read_scalars(run_main("ee_ppo", flags, tmp_path, monkeypatch)) for _ in range(2))
    for tag in ("charts/episodic_return", "charts/imitation_reward", "charts/intrinsic_reward", "losses/value_loss"):
        assert first[tag] == second[tag]


def test_the_quick_start_command_runs(tmp_path):
    result = run_cli("ee_ppo", ["--env", "Hopper-v5", "--schedule", "first_exp", "--total-timesteps", "2048"], tmp_path)
    assert result.returncode == 0, result.stderr
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert run_dir.name.startswith("Hopper-v5__ee_ppo__1__")
    assert read_scalars(run_dir)["charts/nu"] == [(2048, 1.0)]


def test_the_console_says_what_each_stage_rewards(tmp_path, monkeypatch, capsys):
    run_main("ee_ppo", SMOKE_FLAGS + ["--schedule", "first_exp", "--explore-steps", "1024"], tmp_path, monkeypatch)
    out = capsys.readouterr().out
    assert "step 0: exploration stage (nu = 1): reward r_ext + r_exp (RND)" in out
    assert "D trains on it, but r_im is not used in the exploration stage" in out and "imitation bonus on" not in out
    assert "step 1024: self-imitation stage (nu = 0): reward r_im = -log D(s, a)" in out
