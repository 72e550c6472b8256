"""--num-seeds S: S seeds in one process are S single runs, side by side: the same first rollout and
update as each seed alone, no influence on each other, one run directory each, and a resume of them all;
on the branches that flags open for one seed and not another (a --target-kl stop, adaptive nu, a resume),
every piece of each seed's checkpoint is the one it has alone, and a resume puts it back in its own row."""

import ast
import copy
import functools
import importlib
import inspect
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
# Fig. 4's random exploration: each seed draws its uniformly random actions from its own generator, and the
# update trains on the policy's half of the rollout only
RANDOM = ("ee_ppo", ["--schedule", "first_exp", "--explore-steps", "256", "--explore-mode", "random", "--buffer-size", "3"])
SHORT = ["--num-steps", "512", "--num-minibatches", "4", "--update-epochs", "2"]
# Float32 round-off: the same maths in batched matmuls of another batch size.
TOLERANCE = {"rtol": 1e-5, "atol": 1e-5}


def run(script, flags, runs_dir, monkeypatch, stop_after=None):
    """Run script.main() in-process, recording what the rollout acted on and what reached the advantage
    computation (observations, actions, the mixed and scaled reward with every bonus in it, values), every
    checkpoint it saved ("saved": iteration -> the seeds' checkpoints, deep copies), and what main's own save
    would write right after any restore ("restored"). With stop_after, a SIGTERM once that iteration's
    checkpoint is written stops the run there, as it stops a run on a cluster ("stopped": its message)."""
    monkeypatch.undo()  # the unwrapped functions of an earlier run in this test
    module = importlib.import_module(script)
    seen = {"obs": [], "actions": [], "saved": {}}
    sample, advantages = module.sample_action, module.compute_advantages
    save, catch_stop_signals = module.save_checkpoints, module.catch_stop_signals

    def recording_sample(actor, obs, rngs):
        action = sample(actor, obs, rngs)
        seen["obs"].append(obs.copy())
        seen["actions"].append(action.copy())
        return action

    def recording_advantages(rewards, values, *rest):
        seen.setdefault("rewards", rewards.copy())
        seen.setdefault("values", values.copy())
        return advantages(rewards, values, *rest)

    def recording_save(run_dirs, checkpoints):
        save(run_dirs, checkpoints)
        seen["saved"][checkpoints[0]["iteration"]] = copy.deepcopy(checkpoints)
        if checkpoints[0]["iteration"] == stop_after:
            os.kill(os.getpid(), signal.SIGTERM)

    def recording_restore():  # main calls it after the restore, before the first iteration, its state all made
        state = sys._getframe(1).f_locals
        if state["checkpoints"]:
            seen["restored"] = copy.deepcopy(eval(main_save(module), {**vars(module), **state,
                                                                     "iteration": state["first_iteration"] - 1}))
        return catch_stop_signals()

    monkeypatch.setattr(module, "sample_action", recording_sample)
    monkeypatch.setattr(module, "compute_advantages", recording_advantages)
    monkeypatch.setattr(module, "save_checkpoints", recording_save)
    monkeypatch.setattr(module, "catch_stop_signals", recording_restore)
    monkeypatch.setattr(sys, "argv", [f"{script}.py", *flags, "--runs-dir", str(runs_dir)])
    handlers = {number: signal.getsignal(number) for number in (signal.SIGTERM, signal.SIGUSR1)}
    try:
        module.main()
    except SystemExit as stop:
        if stop_after is None:
            raise
        seen["stopped"] = stop.code
    finally:  # the script's handlers would outlive it in this process
        for number, handler in handlers.items():
            signal.signal(number, handler)
    seen["obs"], seen["actions"] = np.stack(seen["obs"]), np.stack(seen["actions"])
    return seen


@functools.cache
def main_save(module):
    """The expression main() saves as the seeds' checkpoints (its save_checkpoints call's second argument), compiled."""
    tree = ast.parse(inspect.getsource(module))
    (main,) = [node for node in tree.body if isinstance(node, ast.FunctionDef) and node.name == "main"]
    (call,) = [node for node in ast.walk(main)
               if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "save_checkpoints"]
    return compile(ast.Expression(call.args[1]), module.__file__, "eval")


def run_dir_of(runs_dir, seed):
    (run_dir,) = runs_dir.glob(f"Hopper-v5__*__{seed}__*")
    return run_dir


def checkpoint_of(runs_dir, seed):
    return torch.load(run_dir_of(runs_dir, seed) / "checkpoint.pt", weights_only=True)


@pytest.mark.parametrize("script, extra", SCRIPTS + [RANDOM])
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


def test_a_killed_pair_of_seeds_resumes_from_either_seeds_directory(tmp_path):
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

    killed = {seed: read_scalars(run_dir_of(tmp_path, seed)) for seed in (1, 2)}  # some of it after the checkpoint

    resumed = run_cli("ppo", ["--resume", str(run_dir_of(tmp_path, 2)), "--eval-episodes", "0"], tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"at step {saved[1]}" in resumed.stdout
    for seed in (1, 2):
        assert checkpoint_of(tmp_path, seed)["global_step"] == total
        scalars = read_scalars(run_dir_of(tmp_path, seed))
        assert [step for step, _ in scalars["charts/SPS"]] == list(range(batch, total + 1, batch))  # none twice
        for tag, logged in killed[seed].items():  # up to its checkpoint, what the killed process logged, as it was
            assert [r for r in scalars[tag] if r[0] <= saved[1]] == [r for r in logged if r[0] <= saved[1]], tag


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


# The branches that flags open for one seed and not another, in each script: a --target-kl between the two
# seeds' approx_kl after the first epoch of the first update (each script's own numbers: one seed of the pair
# stops its epochs early there, the other does not; a --clip-coef at which some ratios clip, so that the
# clip fraction each seed logs counts its own epochs), a stop and --resume part-way, and ee_ppo's adaptive
# schedule, whose stage and its state are each seed's own (seed 1 turns to self-imitation after 1,024 steps,
# seed 2 after 1,536, so they resume in different stages). (script, iterations of 512 steps before the stop, flags)
KL = ["--clip-coef", "0.02", "--target-kl"]
BRANCHES = [("ppo", 1, KL + ["5.5e-5"]), ("ppo_rnd", 1, KL + ["5.5e-5"]), ("ppo_gasil", 1, ["--buffer-size", "3", *KL, "7.5e-5"]),
            ("ee_ppo", 2, ["--schedule", "adaptive", "--stall-window", "512", "--buffer-size", "3", *KL, "5.5e-5"])]
# Each piece of a seed's state that its checkpoint holds, by script; the rest of a checkpoint says whose run it is.
PPO = ["agent", "optimizer", "obs_rms", "reward_rms", "torch_rng", "numpy_rng"]
RND, GASIL = ["rnd_predictor", "rnd_target", "rnd_optimizer", "rnd_obs_rms"], ["disc", "disc_optimizer", "buffer"]
PIECES = {"ppo": PPO, "ppo_rnd": PPO + RND + ["bonus_rms"], "ppo_gasil": PPO + GASIL + ["bonus_rms"],
          "ee_ppo": PPO + RND + ["exploration_rms"] + GASIL + ["imitation_rms", "adaptive_nu"]}
RUN = {"script", "args", "run_names", "provenance", "seed", "iteration", "global_step"}


@pytest.fixture(scope="module", params=BRANCHES, ids=[script for script, _, _ in BRANCHES])
def branches(request, tmp_path_factory):
    """Seeds 1 and 2 side by side and each alone, on the branches above, with a checkpoint every iteration: stopped
    by SIGTERM part-way, then resumed (the pair from seed 2's directory) for one more iteration."""
    script, stop, extra = request.param
    folder = tmp_path_factory.mktemp(script)
    flags = SHORT + extra + ["--total-timesteps", str(512 * (stop + 1)), "--save-every", "1", "--eval-episodes", "0"]
    runs = {}
    with pytest.MonkeyPatch.context() as monkeypatch:
        for name, seeds in (("pair", ["--seed", "1", "--num-seeds", "2"]), ("1", ["--seed", "1"]), ("2", ["--seed", "2"])):
            runs[name] = run(script, flags + seeds, folder / name, monkeypatch, stop_after=stop)
            assert str(runs[name]["stopped"]).startswith(f"error: stopped by SIGTERM at step {512 * stop},")
            resume = run_dir_of(folder / name, 1 if name == "1" else 2)
            runs[name + "_resumed"] = run(script, ["--resume", str(resume), "--eval-episodes", "0"], folder / name, monkeypatch)
    return script, stop, folder, runs


def differences(ours, theirs, exact=False, where=""):
    """Where two states (dicts, lists and tuples of tensors, arrays and numbers) differ: floats bit for bit with
    exact, else to TOLERANCE's rtol and its atol scaled down to the size of the values (Adam's second moments
    are ~1e-6: within TOLERANCE's atol of any other seed's); the rest (integers, generator states) exactly."""
    if isinstance(ours, dict):
        if ours.keys() != theirs.keys():
            return [f"{where}: keys {sorted(ours)} != {sorted(theirs)}"]
        return [found for key in ours for found in differences(ours[key], theirs[key], exact, f"{where}/{key}")]
    if isinstance(ours, (list, tuple)):
        if len(ours) != len(theirs):
            return [f"{where}: length {len(ours)} != {len(theirs)}"]
        return [found for i, (a, b) in enumerate(zip(ours, theirs)) for found in differences(a, b, exact, f"{where}[{i}]")]
    ours, theirs = (x.numpy() if torch.is_tensor(x) else np.asarray(x) for x in (ours, theirs))
    if ours.shape != theirs.shape:
        return [f"{where}: shape {ours.shape} != {theirs.shape}"]
    if ours.dtype.kind == "f" and not exact:
        scale = min(1.0, float(np.abs(theirs[np.isfinite(theirs)]).max(initial=0.0)))
        same = np.allclose(ours, theirs, rtol=TOLERANCE["rtol"], atol=TOLERANCE["atol"] * scale)
    else:
        same = np.array_equal(ours, theirs)
    return [] if same else [where]


def pieces(checkpoint):
    """A checkpoint's pieces of state: all but what says whose run it is."""
    return {name: value for name, value in checkpoint.items() if name not in RUN}


def test_a_target_kl_stop_ends_only_its_own_seeds_epochs(branches):
    """One seed's early stop leaves the other's epochs going, and each seed stops where it stops alone and logs what
    it logs alone, before the stop and after the resume."""
    script, stop, folder, runs = branches
    saved = {**runs["pair"]["saved"], **runs["pair_resumed"]["saved"]}
    # Adam's steps of each seed by each iteration's end: 8 in a full update (2 epochs of 4 minibatches), 4 in one stopped early
    taken = np.diff([[checkpoint["optimizer"]["step"].item() for checkpoint in saved[i]] for i in sorted(saved)],
                    axis=0, prepend=0)
    lone_stops = [(i, k) for i in range(len(taken)) for k in (0, 1) if list(taken[i, [k, 1 - k]]) == [4, 8]]
    assert lone_stops and set(taken.flat) == {4, 8}, taken  # in some update one seed stopped early, the other not
    for k, seed in enumerate((1, 2)):
        ours, theirs = read_scalars(run_dir_of(folder / "pair", seed)), read_scalars(run_dir_of(folder / str(seed), seed))
        assert ours.keys() == theirs.keys()
        for tag in sorted(set(ours) - {"charts/SPS"}):  # losses/approx_kl and clipfrac among them
            assert [step for step, _ in ours[tag]] == [step for step, _ in theirs[tag]], tag
            np.testing.assert_allclose([v for _, v in ours[tag]], [v for _, v in theirs[tag]], **TOLERANCE, err_msg=tag)
        assert [step for step, _ in ours["charts/SPS"]] == [512 * i for i in range(1, stop + 2)]  # each iteration once
        for i in [i for i, stopped in lone_stops if stopped == k]:  # its clip fraction: of the one epoch it trained
            assert dict(ours["losses/clipfrac"])[512 * (i + 1)] > 0


@pytest.mark.parametrize("part", ["", "_resumed"], ids=["before_the_stop", "resumed"])
def test_every_piece_of_a_seeds_checkpoint_is_the_one_it_has_alone(branches, part):
    """Every checkpoint of the pair: each seed's piece of state is the one its checkpoint holds alone at that
    iteration, and not the other seed's (the two differ, so a swap would show)."""
    script, stop, folder, runs = branches
    pair = runs["pair" + part]["saved"]
    assert sorted(pair) == ([stop + 1] if part else list(range(1, stop + 1)))
    for iteration, checkpoints in pair.items():
        assert [checkpoint["seed"] for checkpoint in checkpoints] == [1, 2]
        assert set(pieces(checkpoints[0])) == set(PIECES[script])
        for k, seed in enumerate((1, 2)):
            (alone,) = runs[f"{seed}{part}"]["saved"][iteration]
            assert checkpoints[k]["global_step"] == alone["global_step"] == 512 * iteration
            assert not differences(pieces(checkpoints[k]), pieces(alone)), (iteration, seed)
        for name, piece in pieces(checkpoints[0]).items():
            assert differences(piece, checkpoints[1][name]), f"the seeds' {name} are the same at iteration {iteration}"


def test_a_resume_puts_each_seeds_state_back_in_its_own_row(branches):
    """What the resumed process would save right after its restore is, bit for bit and seed by seed, what the
    stopped process saved at its stop (ee_ppo's seeds are in different stages there)."""
    script, stop, folder, runs = branches
    for name in ("pair", "1", "2"):
        restored, stopped = runs[name + "_resumed"]["restored"], runs[name]["saved"][stop]
        assert [checkpoint["seed"] for checkpoint in restored] == [checkpoint["seed"] for checkpoint in stopped]
        for ours, theirs in zip(restored, stopped):  # all but the flags, whose --resume and --eval-episodes are new
            ours, theirs = ({key: value for key, value in c.items() if key != "args"} for c in (ours, theirs))
            assert not differences(ours, theirs, exact=True), name
    if script == "ee_ppo":
        assert [checkpoint["adaptive_nu"]["nu"] for checkpoint in runs["pair"]["saved"][stop]] == [0.0, 1.0]


def test_a_resumed_pair_goes_on_as_each_seed_resumed_alone(branches):
    """After the resume, each seed of the pair acts, is rewarded and valued as it is resumed alone (the envs start
    fresh episodes at a resume, from the seed and the step, in both)."""
    script, stop, folder, runs = branches
    pair = runs["pair_resumed"]
    for k, seed in enumerate((1, 2)):
        alone = runs[f"{seed}_resumed"]
        for name in ("obs", "actions"):  # the rollout after the resume, (steps, seeds, envs, ...)
            np.testing.assert_allclose(pair[name][:, k], alone[name][:, 0], **TOLERANCE, err_msg=name)
        for name in ("rewards", "values"):  # its reward with every bonus in it, and values, (seeds, steps, envs)
            np.testing.assert_allclose(pair[name][k], alone[name][0], **TOLERANCE, err_msg=name)
