"""--num-seeds S: S seeds in one process are S single runs, side by side: the same first rollout and
update as each seed alone, no influence on each other, one run directory each, and a resume of them all."""

import importlib
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

import ppo
from conftest import REPO, assert_clear_error, read_scalars, run_cli

SCRIPTS = [("ppo", []), ("ppo_rnd", []), ("ppo_gasil", ["--buffer-size", "3"]),
           # explore for half the rollout, so both of Eq. (7)'s stages reach the advantage
           ("ee_ppo", ["--schedule", "first_exp", "--explore-steps", "256", "--buffer-size", "3"])]
SHORT = ["--num-steps", "512", "--num-minibatches", "4", "--update-epochs", "2"]
# Float32 round-off: the same maths in batched matmuls of another batch size.
TOLERANCE = {"rtol": 1e-5, "atol": 1e-5}


def run(script, flags, runs_dir, monkeypatch):
    """Run script.main() in-process, recording what the rollout acted on and what reached the advantage
    computation (observations, actions, the mixed and scaled reward with every bonus in it, values)."""
    monkeypatch.undo()  # the unwrapped functions of an earlier run in this test
    module = importlib.import_module(script)
    seen = {"obs": [], "actions": []}
    sample, advantages = module.sample_action, module.compute_advantages

    def recording_sample(actor, obs, rngs):
        action = sample(actor, obs, rngs)
        seen["obs"].append(obs.copy())
        seen["actions"].append(action.copy())
        return action

    def recording_advantages(rewards, values, *rest):
        seen.setdefault("rewards", rewards.copy())
        seen.setdefault("values", values.copy())
        return advantages(rewards, values, *rest)

    monkeypatch.setattr(module, "sample_action", recording_sample)
    monkeypatch.setattr(module, "compute_advantages", recording_advantages)
    monkeypatch.setattr(sys, "argv", [f"{script}.py", *flags, "--runs-dir", str(runs_dir)])
    module.main()
    seen["obs"], seen["actions"] = np.stack(seen["obs"]), np.stack(seen["actions"])
    return seen


def run_dir_of(runs_dir, seed):
    (run_dir,) = runs_dir.glob(f"Hopper-v5__*__{seed}__*")
    return run_dir


def checkpoint_of(runs_dir, seed):
    return torch.load(run_dir_of(runs_dir, seed) / "checkpoint.pt", weights_only=True)


@pytest.mark.parametrize("script, extra", SCRIPTS)
def test_a_seed_beside_another_does_what_it_does_alone(script, extra, tmp_path, monkeypatch):
    flags = SHORT + extra + ["--total-timesteps", "512"]  # one rollout, one update
    pair = run(script, flags + ["--seed", "1", "--num-seeds", "2"], tmp_path / "pair", monkeypatch)
    alone = run(script, flags + ["--seed", "2"], tmp_path / "alone", monkeypatch)
    for name in ("obs", "actions"):  # what each step acted on, (steps, seeds, envs, ...): seed 2 is index 1 of the pair
        np.testing.assert_allclose(pair[name][:, 1], alone[name][:, 0], **TOLERANCE, err_msg=name)
    for name in ("rewards", "values"):  # the rollout, (seeds, steps, envs)
        np.testing.assert_allclose(pair[name][1], alone[name][0], **TOLERANCE, err_msg=name)
    assert not np.allclose(pair["rewards"][0], pair["rewards"][1])  # the two seeds did differ
    updated_pair, updated_alone = checkpoint_of(tmp_path / "pair", 2), checkpoint_of(tmp_path / "alone", 2)
    for name, tensor in updated_alone["agent"].items():  # the first update moved seed 2 as it moves it alone
        torch.testing.assert_close(updated_pair["agent"][name], tensor, **TOLERANCE)
    assert updated_pair["seed"] == 2 and updated_pair["obs_rms"]["mean"].shape == updated_alone["obs_rms"]["mean"].shape
    assert checkpoint_of(tmp_path / "pair", 1)["seed"] == 1


@pytest.mark.parametrize("script, extra", [SCRIPTS[0], SCRIPTS[3]])
def test_seeds_in_one_process_do_not_change_each_other(script, extra, tmp_path, monkeypatch):
    flags = SHORT + extra + ["--total-timesteps", "1536"]
    run(script, flags + ["--seed", "1", "--num-seeds", "2"], tmp_path / "with_1", monkeypatch)
    run(script, flags + ["--seed", "2", "--num-seeds", "2"], tmp_path / "with_3", monkeypatch)
    beside_1, beside_3 = (read_scalars(run_dir_of(tmp_path / folder, 2)) for folder in ("with_1", "with_3"))
    for tag in ("charts/episodic_return", "losses/value_loss", "losses/policy_loss"):
        steps, values = zip(*beside_1[tag])
        assert [step for step, _ in beside_3[tag]] == list(steps)
        np.testing.assert_allclose([value for _, value in beside_3[tag]], values, **TOLERANCE)
    assert beside_1["charts/episodic_return"] != read_scalars(run_dir_of(tmp_path / "with_1", 1))["charts/episodic_return"]


def test_each_seed_writes_its_own_run_directory_with_its_own_seed(tmp_path, monkeypatch):
    run("ppo", SHORT + ["--total-timesteps", "1024", "--seed", "4", "--num-seeds", "3"], tmp_path, monkeypatch)
    assert sorted(path.name.split("__")[2] for path in tmp_path.iterdir()) == ["4", "5", "6"]
    for seed in (4, 5, 6):
        scalars = read_scalars(run_dir_of(tmp_path, seed))
        assert [step for step, _ in scalars["charts/SPS"]] == [512, 1024]
        checkpoint = checkpoint_of(tmp_path, seed)
        assert checkpoint["seed"] == seed and checkpoint["global_step"] == 1024
        assert sorted(checkpoint["run_names"]) == sorted(path.name for path in tmp_path.iterdir())
    evaluated = subprocess.run([sys.executable, str(REPO / "scripts" / "evaluate.py"), str(run_dir_of(tmp_path, 5)),
                                "--episodes", "2"], capture_output=True, text=True, timeout=300)
    assert evaluated.returncode == 0 and "(ppo, Hopper-v5, step 1024), 2 deterministic episodes" in evaluated.stdout


def test_a_killed_pair_of_seeds_resumes_from_either_seeds_directory(tmp_path, monkeypatch):
    total, batch = 6144, 512
    flags = SHORT + ["--save-every", "1", "--num-seeds", "2", "--total-timesteps", str(total), "--runs-dir", str(tmp_path)]
    process = subprocess.Popen([sys.executable, str(REPO / "ppo.py"), *flags], cwd=tmp_path,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:  # kill it once both seeds have a checkpoint past the first iterations
        try:
            if min(torch.load(path, weights_only=True)["global_step"] for path in tmp_path.glob("*/checkpoint.pt")) >= 3 * batch:
                break
        except Exception:  # none yet, or caught between a temp file and its rename: try again
            pass
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    saved = {seed: checkpoint_of(tmp_path, seed)["global_step"] for seed in (1, 2)}
    assert saved[1] == saved[2] and 3 * batch <= saved[1] < total, "killed part-way, both seeds at one step"

    resumed = run_cli("ppo", ["--resume", str(run_dir_of(tmp_path, 2))], tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"at step {saved[1]}" in resumed.stdout
    uninterrupted = tmp_path / "uninterrupted"
    run("ppo", flags[:-2] + ["--runs-dir", str(uninterrupted)], uninterrupted, monkeypatch)
    for seed in (1, 2):
        assert checkpoint_of(tmp_path, seed)["global_step"] == total
        scalars = read_scalars(run_dir_of(tmp_path, seed))
        assert [step for step, _ in scalars["charts/SPS"]] == list(range(batch, total + 1, batch))
        reference = read_scalars(run_dir_of(uninterrupted, seed))["charts/episodic_return"]
        before = [r for r in scalars["charts/episodic_return"] if r[0] <= saved[1]]
        assert before == [r for r in reference if r[0] <= saved[1]]


def test_a_kill_between_the_renames_of_one_save_is_completed_on_resume(tmp_path, monkeypatch, capsys):
    dirs = [str(tmp_path / name) for name in ("a", "b")]
    for path in dirs:
        os.mkdir(path)
    names = ["a", "b"]
    ppo.save_checkpoints(dirs, [{"script": "ppo", "run_names": names, "iteration": 1} for _ in dirs])
    replace, renamed = os.replace, []

    def killed_after_the_first_rename(source, destination):
        if renamed:
            raise KeyboardInterrupt
        renamed.append(destination)
        replace(source, destination)

    monkeypatch.setattr(os, "replace", killed_after_the_first_rename)
    with pytest.raises(KeyboardInterrupt):
        ppo.save_checkpoints(dirs, [{"script": "ppo", "run_names": names, "iteration": 2} for _ in dirs])
    monkeypatch.setattr(os, "replace", replace)
    assert [torch.load(f"{path}/checkpoint.pt")["iteration"] for path in dirs] == [2, 1]
    _, checkpoints = ppo.load_checkpoints(dirs[1], "ppo")
    assert [checkpoint["iteration"] for checkpoint in checkpoints] == [2, 2]
    assert not os.path.exists(f"{dirs[1]}/checkpoint.pt.tmp")


def test_track_with_several_seeds_is_refused(tmp_path, monkeypatch, capsys):
    assert_clear_error("ppo", ["--track", "--num-seeds", "2"], "--track logs one W&B run per process", tmp_path,
                       monkeypatch, capsys)
