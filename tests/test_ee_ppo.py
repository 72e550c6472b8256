"""ee_ppo.py: the nu schedules at their boundaries, the per-stage reward, random mode, end-to-end runs, bad input."""

import gymnasium as gym
import numpy as np
import pytest

import ee_ppo
from conftest import SMOKE_FLAGS, read_scalars, run_cli, run_main
from test_ppo_gasil import GASIL_TAGS
from test_ppo_rnd import RND_TAGS

EE_TAGS = RND_TAGS | GASIL_TAGS | {"charts/nu"}


def nu(step: int, schedule: str, period: int = 1_000_000, duty: float = 0.25, explore_steps: int = 300_000) -> float:
    return ee_ppo.NuSchedule(schedule, 1, period, duty, explore_steps, stall_window=100_000).at(step)


@pytest.mark.parametrize("step, expected", [(0, 1), (249_999, 1), (250_000, 0), (999_999, 0), (1_000_000, 1),
                                            (1_249_999, 1), (1_250_000, 0), (2_999_999, 0)])
def test_interval_schedule_at_its_boundaries(step, expected):
    assert nu(step, "interval") == expected


@pytest.mark.parametrize("step, expected", [(0, 1), (299_999, 1), (300_000, 0), (300_001, 0), (2_999_999, 0)])
def test_first_exp_schedule_at_its_boundary(step, expected):
    assert nu(step, "first_exp") == expected


def test_interval_schedule_with_other_constants():
    assert [nu(step, "interval", period=100, duty=0.1) for step in (0, 9, 10, 99, 100, 109, 110)] == [1, 1, 0, 0, 1, 1, 0]


def terms(seed: int):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(3, 8, 2))  # ext, exp, im


@pytest.mark.parametrize("mode", ["rnd", "none"])
def test_imitation_stage_reward_is_r_im_alone(mode):
    ext, exp, im = terms(0)
    nu = np.zeros((8, 2))
    reward = ee_ppo.interpolated_reward(ext, exp, im, nu, mode, 1.0)
    np.testing.assert_array_equal(reward, im)
    other_ext, other_exp, _ = terms(1)
    np.testing.assert_array_equal(ee_ppo.interpolated_reward(other_ext * 100, other_exp, im, nu, mode, 1.0),
                                  reward)  # r_ext (and r_exp) change nothing


def test_exploration_stage_reward_is_r_ext_plus_r_exp_and_ignores_d():
    ext, exp, im = terms(0)
    nu = np.ones((8, 2))
    reward = ee_ppo.interpolated_reward(ext, exp, im, nu, "rnd", 1.0)
    np.testing.assert_allclose(reward, ext + exp)
    np.testing.assert_allclose(ee_ppo.interpolated_reward(ext, exp, im, nu, "rnd", 2.0), ext + 2 * exp)
    np.testing.assert_array_equal(ee_ppo.interpolated_reward(ext, exp, np.full_like(im, np.nan), nu, "rnd", 1.0), reward)
    for mode in ("none", "random"):  # "no exp" and "random exp" (Fig. 4): r_ext alone
        np.testing.assert_array_equal(ee_ppo.interpolated_reward(ext, exp, im, nu, mode, 1.0), ext)


def test_a_rollout_across_a_stage_boundary_mixes_per_transition():
    ext, exp, im = terms(0)
    nu = np.zeros((8, 2))
    nu[:3] = 1.0
    reward = ee_ppo.interpolated_reward(ext, exp, im, nu, "rnd", 1.0)
    np.testing.assert_allclose(reward[:3], (ext + exp)[:3])
    np.testing.assert_array_equal(reward[3:], im[3:])


def test_direct_matches_its_formula():
    ext, exp, im = terms(0)
    np.testing.assert_allclose(ee_ppo.direct_reward(ext, exp, im, 0.8, 4.0), 0.8 * im + 0.2 * ext + 4.0 * exp)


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

    def recording_make_env(env_id, episodic, video_dir=None):
        def thunk():
            env = make_env(env_id, episodic, video_dir)()
            return gym.wrappers.TransformAction(env, lambda a: executed.append(np.array(a)) or a, env.action_space)
        return thunk

    monkeypatch.setattr(ee_ppo, "make_env", recording_make_env)  # Gymnasium's envs, whose actions can be recorded
    flags = SHORT + ["--schedule", "first_exp", "--explore-steps", "1024", "--explore-mode", "random", "--eval-episodes", "0",
                     "--env-backend", "gymnasium"]
    scalars = read_scalars(run_main("ee_ppo", flags, tmp_path, monkeypatch))
    actions = np.array(executed)
    assert len(actions) == 2048  # the training steps, and nothing else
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


def adaptive_schedule(stall_window=100):
    return ee_ppo.NuSchedule("adaptive", 1, period=1_000_000, duty=0.25, explore_steps=300_000, stall_window=stall_window)


def adaptive_run(updates, stall_window=100):
    """Feed the adaptive NuSchedule one seed's (step, buffer returns, ended episode returns) per rollout; nu after each."""
    schedule = adaptive_schedule(stall_window)
    return schedule, feed(schedule, updates)


def feed(schedule, updates):
    nus = []
    for step, held, ended in updates:
        schedule.update(step, [held], [ended])
        nus.append(schedule.nu_for_rollout(step, 1, 1)[0, 0, 0])
    return nus


def test_adaptive_explores_while_the_buffers_best_rises_and_imitates_once_it_stalls():
    rising = [(10 * i, [float(i)], []) for i in range(1, 30)]  # a new best every rollout: never stalls
    assert adaptive_run(rising)[1] == [1.0] * 29
    # The best stops at 5 at step 50: at step 150 it has not risen for 100 steps.
    stalled = [(10 * i, [float(min(i, 5))], []) for i in range(1, 20)]
    nus = adaptive_run(stalled)[1]
    assert nus.index(0.0) == 14 and nus[:14] == [1.0] * 14 and nus[14] == 0.0  # step 150


def test_adaptive_imitates_while_the_policy_improves_and_explores_again_once_it_stalls():
    explore_then_stall = [(10 * i, [5.0], []) for i in range(1, 12)]  # switches to imitation at step 110
    improving = [(110 + 10 * i, [5.0], [float(i)]) for i in range(1, 20)]  # the policy's mean return rises
    schedule, nus = adaptive_run(explore_then_stall + improving)
    assert nus[10] == 0.0 and nus[11:] == [0.0] * 19
    plateau = [(310 + 10 * i, [5.0], [3.0]) for i in range(1, 40)]  # its last-10 mean falls to 3, then stays
    nus = adaptive_run(explore_then_stall + improving + plateau)[1]
    back = nus.index(1.0, 11)
    assert 300 + 100 <= [s for s, _, _ in explore_then_stall + improving + plateau][back] <= 300 + 100 + 10


def test_every_adaptive_stage_lasts_at_least_the_window():
    flat = [(10 * i, [1.0], [1.0]) for i in range(1, 60)]  # no signal ever rises after its first reading
    nus = adaptive_run(flat, stall_window=100)[1]
    switches = [i for i in range(1, len(nus)) if nus[i] != nus[i - 1]]
    assert switches and all(b - a >= 10 for a, b in zip([0] + switches, switches))  # >= 100 steps apart


def test_adaptive_state_round_trips_and_gives_the_same_decisions():
    updates = [(10 * i, [float(min(i, 5))], [float(i % 7)]) for i in range(1, 80)]
    whole, whole_nus = adaptive_run(updates)
    first, _ = adaptive_run(updates[:33])
    resumed = adaptive_schedule()
    resumed.load_state_dicts([first.state_dict(0)])
    assert feed(resumed, updates[33:]) == whole_nus[33:] and 0.0 in whole_nus and whole_nus.count(1.0) > 1


@pytest.mark.parametrize("mode", ["rnd", "none", "random"])
def test_adaptive_end_to_end_logs_nu_and_its_signal(mode, tmp_path, monkeypatch, capsys):
    flags = SHORT + ["--schedule", "adaptive", "--stall-window", "1024", "--explore-mode", mode]
    scalars = read_scalars(run_main("ee_ppo", flags, tmp_path, monkeypatch))
    assert {"charts/nu", "charts/nu_signal", "charts/nu_steps_since_rise"} <= set(scalars)
    if mode != "random":  # random mode does not update the policy while it explores, so logs no losses then
        assert EE_TAGS <= set(scalars)
    nus = [value for _, value in scalars["charts/nu"]]
    # It starts exploring; the first reading (step 512) is a rise, so the earliest switch is at step 1536.
    assert set(nus) <= {0.0, 1.0} and nus[:3] == [1.0, 1.0, 1.0]
    if mode == "rnd":  # seed 1's buffer best stalls from step 512: self-imitation from the 4th rollout
        assert nus == [1.0, 1.0, 1.0, 0.0]
    out = capsys.readouterr().out
    assert "step 0: seed 1: exploration stage (nu = 1)" in out
    for before, after in zip(nus, nus[1:]):
        if before != after:  # every switch is said, with its reason
            stalled = "the buffer's best return" if after == 0.0 else "the policy's recent return"
            assert f"{stalled} has not risen for 1024 steps" in out
