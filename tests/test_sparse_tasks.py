"""The sparse tasks (docs/usage.md#tasks): each builds as the agents make it (wrappers.make_task), flattens its
observation in the documented order, flags its success by its rule, and every agent trains on it and logs
charts/success_rate; without the dm-control extra a dm_control id gets one line naming the extra."""

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import ppo
import wrappers
from conftest import REPO, SMOKE_FLAGS, assert_clear_error, read_scalars, run_main
from wrappers import SPARSE_HALF_CHEETAH, SUCCESS, file_safe_id, make_task

CARTPOLE, PENDULUM = "dm_control/cartpole-swingup_sparse-v0", "dm_control/pendulum-swingup-v0"
TASKS = (CARTPOLE, PENDULUM, SPARSE_HALF_CHEETAH)
# The documented flatten order: the keys of the observation dict, in this order, each array as it is.
KEYS = {CARTPOLE: ("position", "velocity"), PENDULUM: ("orientation", "velocity")}
SIZES = {CARTPOLE: 5, PENDULUM: 3}


def finish_episode(env, action) -> tuple[float, dict, bool, bool]:
    """Step env with action to its episode's end: the summed reward, the last info, terminated, truncated."""
    total, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
    return total, info, terminated, truncated


def test_the_sparse_tasks_are_known_and_have_success_rules():
    assert set(SUCCESS) == set(TASKS)
    assert SPARSE_HALF_CHEETAH in gym.registry  # registered at `import wrappers`, so --env's check knows it
    assert wrappers.missing_extra(CARTPOLE) is None and CARTPOLE in gym.registry  # shimmy, imported on demand
    assert [file_safe_id(task) for task in TASKS] == [
        "dm_control+cartpole-swingup_sparse-v0", "dm_control+pendulum-swingup-v0", "ee-rl+SparseHalfCheetah-v5"]
    assert all(wrappers.env_id_of(file_safe_id(task)) == task for task in TASKS)
    assert file_safe_id("Hopper-v5") == "Hopper-v5"


@pytest.mark.parametrize("task", [CARTPOLE, PENDULUM])
def test_a_dm_control_observation_flattens_into_its_dicts_arrays_in_the_documented_order(task):
    flat, raw = make_task(task), gym.make(task)  # the same task, seeded alike, with and without the flattening
    assert flat.observation_space == gym.spaces.Box(-np.inf, np.inf, (SIZES[task],), np.float64)
    assert tuple(raw.observation_space.spaces) == KEYS[task]  # the space's order is the documented one
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 1))
    observations = [(flat.reset(seed=5)[0], raw.reset(seed=5)[0])]
    observations += [(flat.step(action)[0], raw.step(action)[0]) for action in actions]
    for flat_obs, raw_obs in observations:
        assert tuple(raw_obs) == KEYS[task]  # dm_control's own order is the same
        assert flat_obs.dtype == np.float64 and flat_obs.shape == (SIZES[task],)
        np.testing.assert_array_equal(flat_obs, np.concatenate([raw_obs[key] for key in KEYS[task]]))
        np.testing.assert_array_equal(flat_obs, gym.spaces.flatten(raw.observation_space, raw_obs))
    assert not np.array_equal(observations[0][0], observations[-1][0])  # it moved: the check compared states


def test_the_sparse_half_cheetah_is_half_cheetah_paying_1_a_step_beyond_x_5():
    sparse, dense = make_task(SPARSE_HALF_CHEETAH), gym.make("HalfCheetah-v5")
    assert sparse.spec.max_episode_steps == 1000 and sparse.observation_space == dense.observation_space
    np.testing.assert_array_equal(sparse.reset(seed=3)[0], dense.reset(seed=3)[0])
    for action in np.random.default_rng(0).uniform(-1, 1, (30, 6)):
        obs, reward, *_ = sparse.step(action)
        dense_obs, _, _, _, info = dense.step(action)
        np.testing.assert_array_equal(obs, dense_obs)
        assert reward == 0.0 and info["x_position"] < 5  # a random cheetah stays near its start, x = 0


@pytest.mark.parametrize("task", TASKS)
def test_an_episode_succeeds_once_it_reaches_the_target_and_not_before(task):
    env = make_task(task)
    action = np.zeros(env.action_space.shape)
    env.reset(seed=0)
    total, info, terminated, truncated = finish_episode(env, action)  # from the start, standing still
    assert (total, info["success"], terminated, truncated) == (0.0, False, False, True)  # 1,000 steps, no reward
    env.reset(seed=0)
    inner = env.unwrapped
    if task == SPARSE_HALF_CHEETAH:  # the cheetah carried beyond x = 5
        qpos = inner.data.qpos.copy()
        qpos[0] = 6.0
        inner.set_state(qpos, inner.data.qvel)
    else:  # the pole upright, still (and the cart centred): inside the target
        with inner.physics.reset_context():
            inner.physics.data.qpos[:] = 0.0
            inner.physics.data.qvel[:] = 0.0
    obs, reward, terminated, truncated, info = env.step(action)
    assert reward == 1.0 and "success" not in info  # paid at once; the flag waits for the episode's end
    total, info, terminated, truncated = finish_episode(env, action)
    assert info["success"] is True and truncated and not terminated
    env.reset(seed=0)  # a new episode starts unsucceeded
    assert finish_episode(env, action)[1]["success"] is False


def test_a_success_reaches_seed_envs_from_either_backend_and_only_on_a_task_with_a_rule(monkeypatch):
    # No envpool task has a success rule yet: give Hopper one (any reward > 0, which its healthy reward always
    # pays) and check, at the agents' own call site, that each ended episode's flag comes through SeedEnvs.
    pytest.importorskip("envpool")
    monkeypatch.setitem(SUCCESS, "Hopper-v5", "any reward, for this test")
    for backend in ("gymnasium", "envpool"):
        envs = ppo.make_envs("Hopper-v5", False, 2, 1, [], backend)
        envs.reset([1, 2])
        ended_episodes = 0
        for action in np.random.default_rng(0).uniform(-1, 1, (150, 2, 1, 3)):
            *_, infos = envs.step(action)
            if "ended" in infos:
                np.testing.assert_array_equal(infos["success"], infos["ended"])
                ended_episodes += infos["ended"].sum()
            else:
                assert "success" not in infos
        assert ended_episodes >= 2
        envs.close()
    monkeypatch.delitem(SUCCESS, "Hopper-v5")
    hopper = ppo.make_envs("Hopper-v5", False, 1, 1, [], "gymnasium")
    hopper.reset([1])
    for action in np.random.default_rng(0).uniform(-1, 1, (150, 1, 1, 3)):  # a MuJoCo task has no rule: no flag
        assert "success" not in hopper.step(action)[-1]


# ppo.py's run on each task is tests/test_wiring.py's, which checks its rewards and success rate as here.
@pytest.mark.parametrize("script", ["ppo_rnd", "ppo_gasil", "ee_ppo"])
@pytest.mark.parametrize("task", TASKS)
def test_every_agent_trains_on_every_sparse_task_and_logs_its_success_rate(script, task, tmp_path, monkeypatch):
    schedule = ["--schedule", "first_exp"] if script == "ee_ppo" else []
    run_dir = run_main(script, SMOKE_FLAGS + schedule + ["--env", task, "--eval-episodes", "0"], tmp_path, monkeypatch)
    assert run_dir.name.startswith(f"{file_safe_id(task)}__{script}__1__")  # one directory, no '/' in its name
    scalars = read_scalars(run_dir)
    returns, successes = scalars["charts/episodic_return"], scalars["charts/success_rate"]
    assert [step for step, _ in successes] == [step for step, _ in returns] == [1000, 2000]  # 1,000-step episodes
    # Each task pays 0 or 1 a step, so an episode succeeded (some reward) exactly when its return is positive.
    assert [value for _, value in successes] == [float(value > 0) for _, value in returns]


def test_without_the_dm_control_extra_a_dm_control_id_is_one_line_naming_the_extra(tmp_path):
    # Run in a python where `import shimmy` fails, as where the extra is not installed: every agent script and
    # scripts/random_policy.py refuse the id before building anything.
    code = f"""
import contextlib, io, runpy, sys
sys.modules["shimmy"] = None  # import shimmy -> ImportError
sys.path.insert(0, {str(REPO)!r})
for path in ("ppo.py", "ppo_rnd.py", "ppo_gasil.py", "ee_ppo.py", "scripts/random_policy.py"):
    sys.argv = [path, "--env", {CARTPOLE!r}] + (["--runs-dir", "runs"] if "/" not in path else [])
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            runpy.run_path({str(REPO)!r} + "/" + path, run_name="__main__")
    except SystemExit as stop:
        print(path, stop.code if isinstance(stop.code, str) else err.getvalue().strip().splitlines()[-1])
"""
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    expected = f'--env {CARTPOLE}: needs the dm-control extra: pip install -e ".[dm-control]"'
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    assert result.stdout.splitlines() == [f"{script}.py error: {expected}" for script in
                                          ("ppo", "ppo_rnd", "ppo_gasil", "ee_ppo")] + [
        f"scripts/random_policy.py random_policy.py: error: {expected}"]
    assert not (tmp_path / "runs").exists()


def test_capture_video_without_rendering_on_a_dm_control_task_is_a_one_line_error_before_training(tmp_path):
    env = {key: value for key, value in os.environ.items() if key != "DISPLAY"}
    result = subprocess.run([sys.executable, str(REPO / "ppo.py"), *SMOKE_FLAGS, "--env", PENDULUM, "--capture-video"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={**env, "MUJOCO_GL": "glfw", "PYTHONPATH": str(REPO)})
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("error: --capture-video needs offscreen rendering")
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("task", TASKS)
def test_the_envpool_backend_refuses_a_sparse_task_in_one_line(task, tmp_path, monkeypatch, capsys):
    assert_clear_error("ppo", ["--env", task, "--env-backend", "envpool"], f"lacks {task}", tmp_path, monkeypatch,
                       capsys)
