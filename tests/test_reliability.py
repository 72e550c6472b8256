"""Checkpoints, resume after SIGKILL, non-finite guards, bad checkpoints, and evaluation of a saved agent."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

import ppo
from conftest import REPO, assert_clear_error, read_scalars, run_cli, run_main

sys.path.insert(0, str(REPO / "scripts"))
import records  # noqa: E402

SHORT = ["--num-steps", "512", "--num-minibatches", "4", "--update-epochs", "2", "--save-every", "1"]


def only_run_dir(runs_dir):
    (run_dir,) = runs_dir.iterdir()
    return run_dir


def load(run_dir):
    return torch.load(run_dir / "checkpoint.pt", weights_only=True)


@pytest.mark.parametrize("script, extra", [
    ("ppo", []), ("ppo_rnd", []), ("ppo_gasil", ["--buffer-size", "3"]),
    ("ee_ppo", ["--schedule", "interval", "--period", "2048", "--duty", "0.5", "--buffer-size", "3"]),
])
def test_a_killed_run_resumes_from_its_checkpoint(script, extra, tmp_path, monkeypatch):
    total, batch = 6144, 512
    flags = SHORT + extra + ["--total-timesteps", str(total), "--runs-dir", str(tmp_path)]
    process = subprocess.Popen([sys.executable, str(REPO / f"{script}.py"), *flags], cwd=tmp_path,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:  # kill it once a checkpoint past the first iterations exists
        checkpoints = list(tmp_path.glob("*/checkpoint.pt"))
        try:
            if checkpoints and torch.load(checkpoints[0], weights_only=True)["global_step"] >= 3 * batch:
                break
        except Exception:  # caught between the temp file and its rename: try again
            pass
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    run_dir = only_run_dir(tmp_path)
    saved_step = load(run_dir)["global_step"]
    assert 3 * batch <= saved_step < total, "killed part-way"

    resumed = run_cli(script, ["--resume", str(run_dir)], tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming {run_dir} at step {saved_step}" in resumed.stdout
    final = load(run_dir)
    assert final["global_step"] == total
    # Training went on from the saved state: the observation statistics count every step of the run
    # (a run from scratch would count only the steps after the resume).
    assert final["obs_rms"]["count"] > total
    scalars = read_scalars(run_dir)
    every_iteration = list(range(batch, total + 1, batch))
    assert [step for step, _ in scalars["charts/SPS"]] == every_iteration  # no step twice, none missing
    lrs = [value for _, value in scalars["charts/learning_rate"]]
    assert lrs == pytest.approx([3e-4 * (1 - i / 12) for i in range(12)])  # the anneal went on, not anew
    if script == "ee_ppo":  # the schedule's position continued: nu follows the global step throughout
        assert [value for _, value in scalars["charts/nu"]] == [1, 1, 0, 0] * 3
    # Its compact record says where it went on from, and at which commit (the provenance each start writes).
    record = records.record(run_dir, batch)
    assert [resume["step"] for resume in record["resumes"]] == [saved_step]
    assert record["resumes"][0]["commit"] == record["provenance"]["commit"] and len(record["provenance"]["commit"]) == 40
    assert isinstance(record["resumes"][0]["dirty"], bool)
    # How close it stays to an uninterrupted run: identical up to the checkpoint; after it, fresh episodes.
    uninterrupted = read_scalars(run_main(script, flags[:-2], tmp_path / "uninterrupted", monkeypatch))
    returns = scalars["charts/episodic_return"]
    assert [r for r in returns if r[0] <= saved_step] == [r for r in uninterrupted["charts/episodic_return"]
                                                          if r[0] <= saved_step]
    assert returns != uninterrupted["charts/episodic_return"]


def test_a_checkpoint_is_replaced_atomically(tmp_path, monkeypatch):
    ppo.save_checkpoints([str(tmp_path)], [{"script": "ppo", "global_step": 1}])

    def crash_mid_write(obj, path):
        with open(path, "wb") as file:
            file.write(b"half a checkpo")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", crash_mid_write)
    with pytest.raises(KeyboardInterrupt):
        ppo.save_checkpoints([str(tmp_path)], [{"script": "ppo", "global_step": 2}])
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["global_step"] == 1


def test_a_non_finite_advantage_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    calls = []
    real = ppo.compute_advantages

    def poisoned(*args):
        calls.append(1)
        advantages = real(*args)
        if len(calls) == 3:
            advantages[:, 5] = np.nan
        return advantages

    monkeypatch.setattr(ppo, "compute_advantages", poisoned)
    monkeypatch.setattr(sys, "argv", ["ppo.py", *SHORT, "--total-timesteps", "4096", "--runs-dir", str(tmp_path)])
    with pytest.raises(SystemExit) as exit_info:
        ppo.main()
    assert str(exit_info.value.code).startswith("error: non-finite advantages at step 1536;")
    checkpoint = load(only_run_dir(tmp_path))
    assert checkpoint["global_step"] == 1024
    assert all(torch.isfinite(p).all() for p in checkpoint["agent"].values())


def test_exploding_parameters_stop_the_run(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["ppo.py", *SHORT, "--total-timesteps", "4096", "--learning-rate", "1e38",
                                      "--max-grad-norm", "1e38", "--runs-dir", str(tmp_path)])
    with pytest.raises(SystemExit) as exit_info:
        ppo.main()
    message = str(exit_info.value.code)
    assert message.startswith("error: non-finite ") and " at step " in message and "\n" not in message


@pytest.fixture
def finished_run(tmp_path_factory, monkeypatch):
    runs = tmp_path_factory.mktemp("runs")
    return run_main("ppo_rnd", SHORT + ["--total-timesteps", "1024"], runs, monkeypatch)


def test_bad_checkpoints_are_refused_and_nothing_is_changed(finished_run, tmp_path, monkeypatch, capsys):
    before = {path.name: path.read_bytes() for path in finished_run.iterdir()}
    runs = tmp_path / "runs"  # where a new run would be written: it must stay empty
    assert_clear_error("ppo", ["--resume", str(finished_run)], "is a checkpoint of ppo_rnd, not of ppo",
                          runs, monkeypatch, capsys)
    assert_clear_error("ppo_rnd", ["--resume", str(finished_run), "--env", "Walker2d-v5"],
                          "--env Walker2d-v5 differs from the run's Hopper-v5", runs, monkeypatch, capsys)
    assert_clear_error("ppo_rnd", ["--resume", str(tmp_path / "nowhere")], "no checkpoint at", runs, monkeypatch, capsys)
    assert_clear_error("ppo_rnd", ["--resume", str(finished_run), "--num-steps", "2048"],  # a default, written
                          "--num-steps 2048 differs from the run's 512", runs, monkeypatch, capsys)
    assert {path.name: path.read_bytes() for path in finished_run.iterdir()} == before

    truncated = tmp_path / "truncated"
    truncated.mkdir()
    (truncated / "checkpoint.pt").write_bytes(before["checkpoint.pt"][:1000])
    assert_clear_error("ppo_rnd", ["--resume", str(truncated)], "is not a readable checkpoint", runs, monkeypatch, capsys)
    assert (truncated / "checkpoint.pt").read_bytes() == before["checkpoint.pt"][:1000]


def evaluate(*args, env=None):
    return subprocess.run([sys.executable, str(REPO / "scripts" / "evaluate.py"), *map(str, args)],
                          capture_output=True, text=True, timeout=300, env=env)


def test_evaluate_runs_deterministic_episodes_on_both_tasks(finished_run):
    result = evaluate(finished_run, "--episodes", "3")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "(ppo_rnd, Hopper-v5, step 1024), 3 deterministic episodes:" in lines[0]
    dense, episodic = (line.split("return ")[1] for line in lines[1:3])
    assert dense == episodic  # the episodic task pays the same sum


def test_evaluate_says_when_it_cannot_render(finished_run, tmp_path):
    env = {key: value for key, value in os.environ.items() if key != "DISPLAY"}
    result = evaluate(finished_run, "--episodes", "1", "--video", tmp_path / "video", env={**env, "MUJOCO_GL": "glfw"})
    assert result.returncode == 0, result.stderr
    assert "video: not recorded:" in result.stdout and "Traceback" not in result.stderr
    assert not list((tmp_path / "video").glob("*.mp4"))


def test_evaluate_records_video_where_egl_renders(finished_run, tmp_path):
    result = evaluate(finished_run, "--episodes", "1", "--video", tmp_path / "video",
                      env={**os.environ, "MUJOCO_GL": "egl"})
    assert result.returncode == 0, result.stderr
    if "not available" in result.stdout:
        pytest.skip(result.stdout.splitlines()[0])
    assert len(list((tmp_path / "video").glob("*.mp4"))) == 1


def test_evaluate_refuses_bad_checkpoints(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    for args, message in (([tmp_path / "nowhere"], "no checkpoint at"),
                          ([tmp_path], "is not a readable checkpoint")):
        result = evaluate(*args)
        assert result.returncode == 1 and message in result.stderr and "Traceback" not in result.stderr


SWEEP_FLAGS = ["--", *SHORT, "--total-timesteps", "6144"]


def wait_for_checkpoint(folder, step, seconds=120):
    deadline = time.time() + seconds
    while time.time() < deadline:
        try:
            if any(torch.load(path, weights_only=True)["global_step"] >= step for path in folder.rglob("checkpoint.pt")):
                return
        except Exception:  # caught between a temp file and its rename: try again
            pass
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint at step {step} under {folder}")


def finished_sweep_run(out):
    (run_dir,) = (out / "runs").glob("*/Hopper-v5__ppo__1__*")
    assert load(run_dir)["global_step"] == 6144
    assert [step for step, _ in read_scalars(run_dir)["charts/SPS"]] == list(range(512, 6145, 512))  # none twice
    return run_dir


def test_a_killed_sweep_resumes_its_run_from_the_checkpoint(tmp_path):
    out = tmp_path / "sweep"
    args = ["bash", str(REPO / "scripts" / "sweep.sh"), "--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1",
            "--out", str(out), *SWEEP_FLAGS]
    sweep = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                             env={**os.environ, "PYTHON": sys.executable})
    wait_for_checkpoint(out, 1536)
    os.killpg(sweep.pid, signal.SIGKILL)  # the whole sweep, run and all, as the end of a session does
    sweep.wait()
    again = subprocess.run(args, capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHON": sys.executable})
    assert again.returncode == 0, again.stdout + again.stderr
    assert "resume ppo__Hopper-v5__1" in again.stdout and not any((out / "incomplete").iterdir())
    run_dir = finished_sweep_run(out)
    assert "resuming" in (out / "logs" / "ppo__Hopper-v5__1.log").read_text()
    assert load(run_dir)["obs_rms"]["count"] > 6144  # it went on from the saved state, not from scratch


def test_sigterm_to_a_slurm_task_checkpoints_and_its_requeue_resumes(tmp_path):
    out = tmp_path / "sweep"
    made = subprocess.run(["bash", str(REPO / "scripts" / "sweep.sh"), "--agents", "ppo", "--envs", "Hopper-v5",
                           "--seeds", "1", "--out", str(out), "--slurm", *SWEEP_FLAGS], capture_output=True, text=True,
                          env={**os.environ, "PYTHON": sys.executable})  # the job script keeps the python it was made with
    assert made.returncode == 0, made.stderr
    (job,) = out.glob("sweep.*.sbatch")
    # Run by hand, outside any SLURM job (were this suite run in one, the task must not requeue it).
    task_env = {**{k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}, "SLURM_ARRAY_TASK_ID": "1"}
    task = subprocess.Popen(["bash", str(job)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=task_env)
    wait_for_checkpoint(out, 1024)
    task.send_signal(signal.SIGUSR1)  # what the job's --signal sends to the batch shell before the time limit
    output, _ = task.communicate(timeout=120)
    assert task.returncode == 75 and "stop  ppo__Hopper-v5__1 (its checkpoint is kept" in output  # stopped, not failed
    log = (out / "logs" / "ppo__Hopper-v5__1.log").read_text()
    assert "error: stopped by SIGTERM at step" in log  # passed on to the run, which wrote its checkpoint
    stopped_at = int(log.split("stopped by SIGTERM at step ")[1].split(",")[0])
    (run_dir,) = (out / "runs").glob("*/Hopper-v5__ppo__1__*")
    assert load(run_dir)["global_step"] == stopped_at < 6144  # nothing after the checkpoint was lost
    requeued = subprocess.run(["bash", str(job)], capture_output=True, text=True, timeout=300, env=task_env)
    assert requeued.returncode == 0 and "resume ppo__Hopper-v5__1" in requeued.stdout, requeued.stdout
    finished_sweep_run(out)


def test_a_live_run_has_one_writer_and_a_killed_writer_blocks_no_resume(tmp_path):
    total = 6144
    flags = [*SHORT, "--num-seeds", "2", "--total-timesteps", str(total), "--eval-episodes", "2", "--runs-dir", str(tmp_path)]
    writer = subprocess.Popen([sys.executable, str(REPO / "ppo.py"), *flags], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_for_checkpoint(tmp_path, 1024)
    writer.send_signal(signal.SIGSTOP)  # alive, and holding its run, for as long as the second process takes
    seed_dirs = sorted(tmp_path.glob("Hopper-v5__ppo__*"))
    files = {path.name for run_dir in seed_dirs for path in run_dir.iterdir()}
    second = run_cli("ppo", ["--resume", str(seed_dirs[1])], tmp_path)  # any seed's directory resumes them all
    assert second.returncode == 1 and len(second.stderr.splitlines()) == 1, second.stderr
    assert (f"error: {seed_dirs[0]} is being written by pid {writer.pid} on " in second.stderr
            and "a run has one writer at a time; nothing was changed" in second.stderr)
    assert {path.name for run_dir in seed_dirs for path in run_dir.iterdir()} == files  # no event file of its own
    writer.send_signal(signal.SIGKILL)  # its lock dies with it, the lock file stays
    writer.wait()
    resumed = run_cli("ppo", ["--resume", str(seed_dirs[0])], tmp_path)
    assert resumed.returncode == 0 and "resuming" in resumed.stdout, resumed.stderr
    for run_dir in seed_dirs:  # one lineage: the killed writer's events, then the resume's
        assert load(run_dir)["global_step"] == total and len(list(run_dir.glob("events.out.tfevents.*"))) == 2
        assert len(records.record(run_dir, 512)["resumes"]) == 1
