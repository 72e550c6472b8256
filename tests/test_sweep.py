"""scripts/sweep.sh: grids and plans run on this machine and as a SLURM job array (a fake python stands in for the
runs), done seeds skipped, stopped runs counted, bad input refused."""

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, SWEEP, sweep


# Stands in for python: passes the check --slurm makes of the interpreter, records each run's arguments, fails for
# the env "Broken-v0", writes nothing else.
FAKE_PYTHON = """#!/usr/bin/env bash
[[ "$1" == -c ]] && exit 0
echo "$*" >> "$FAKE_CALLS"
[[ " $* " != *" Broken-v0 "* ]]
"""


@pytest.fixture
def fake_python(tmp_path):
    path = tmp_path / "fake_python"
    path.write_text(FAKE_PYTHON)
    path.chmod(0o755)
    calls = tmp_path / "calls.txt"
    return {**os.environ, "PYTHON": str(path), "FAKE_CALLS": str(calls)}, calls


def test_dry_run_lists_exactly_the_cross_product(tmp_path):
    out = tmp_path / "sweep"
    result = sweep("--agents", "ppo ee_random_exp", "--envs", "Hopper-v5 Swimmer-v5", "--seeds", "1 2",
                   "--out", str(out), "--dry-run", "--", "--total-timesteps", "5000")
    assert result.returncode == 0, result.stderr
    expected = [f"{script} --env {env} --seed {seed} --exp-name {agent} --runs-dir {out}/runs/{agent}__{env}__{seed}"
                " --total-timesteps 5000"
                for env in ("Hopper-v5", "Swimmer-v5")
                for agent, script in (("ppo", "ppo.py"),
                                      ("ee_random_exp", "ee_ppo.py --schedule first_exp --explore-mode random"))
                for seed in (1, 2)]
    assert result.stdout.splitlines() == expected


def test_a_failing_run_does_not_stop_the_others_and_finished_runs_are_skipped(tmp_path, fake_python):
    env, calls = fake_python
    out = tmp_path / "sweep"
    args = ["--agents", "ppo ppo_rnd", "--envs", "Hopper-v5 Broken-v0", "--seeds", "1", "--workers", "2",
            "--out", str(out)]
    first = sweep(*args, env=env)
    assert first.returncode == 1
    assert "sweep: 4 runs, 2 done, 2 failed" in first.stdout
    assert sorted(p.name for p in (out / "logs").glob("*.done")) == ["ppo__Hopper-v5__1.done",
                                                                     "ppo_rnd__Hopper-v5__1.done"]
    assert len(calls.read_text().splitlines()) == 4
    (out / "runs" / "ppo__Broken-v0__1").mkdir(parents=True)  # a failed run's partial events
    second = sweep(*args, env=env)
    assert "skip  ppo__Hopper-v5__1 (done)" in second.stdout and "skip  ppo_rnd__Hopper-v5__1 (done)" in second.stdout
    assert len(calls.read_text().splitlines()) == 6  # only the two unfinished runs ran again
    assert [p.name.split(".")[0] for p in (out / "incomplete").iterdir()] == ["ppo__Broken-v0__1"]  # kept aside


SLOW_PYTHON = """#!/usr/bin/env bash
trap 'kill $!; exit 1' TERM
echo "$*" >> "$FAKE_CALLS"
sleep 60 & wait
"""


def test_a_stopped_sweep_counts_its_runs_stopped_and_not_started_not_done(tmp_path, fake_python):
    env, calls = fake_python
    Path(env["PYTHON"]).write_text(SLOW_PYTHON)
    out = tmp_path / "sweep"
    (out / "logs").mkdir(parents=True)
    (out / "logs" / "ppo_rnd__Hopper-v5__1.failed").touch()  # an earlier sweep's: not this one's failure
    sweep_run = subprocess.Popen(["bash", SWEEP, "--agents", "ppo ppo_rnd", "--envs", "Hopper-v5", "--seeds", "1",
                                  "--out", str(out)], stdout=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while not calls.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    sweep_run.send_signal(signal.SIGTERM)
    stdout, _ = sweep_run.communicate(timeout=60)
    assert sweep_run.returncode == 1 and len(calls.read_text().splitlines()) == 1, stdout
    assert "stop  ppo__Hopper-v5__1 (its checkpoint is kept: a restarted sweep resumes it)" in stdout
    assert "sweep: 2 runs, 0 done, 0 failed, 1 stopped (they resume), 1 not started" in stdout


def test_slurm_array_maps_task_ids_to_runs_one_to_one(tmp_path, fake_python):
    env, calls = fake_python
    out = tmp_path / "sweep"
    args = ["--agents", "ppo ee_interval", "--envs", "Hopper-v5", "--seeds", "1 2 3", "--out", str(out)]
    expected = sweep(*args, "--dry-run").stdout.splitlines()
    result = sweep(*args, "--slurm", "--slurm-opts", "--partition cpu --time=01:00:00 --mem=4G", "--workers", "3",
                   env=env)
    assert result.returncode == 0, result.stderr
    (job_path,) = out.glob("sweep.*.sbatch")
    job = job_path.read_text().splitlines()
    for line in ("#SBATCH --array=1-6%3", "#SBATCH --partition cpu", "#SBATCH --time=01:00:00", "#SBATCH --mem=4G",
                 "#SBATCH --requeue", "#SBATCH --signal=B:USR1@300", "#SBATCH --open-mode=append"):
        assert line in job
    # A later call with other seeds writes a list of its own, not the file this array reads; without --time its job
    # asks for no limit, so each task gets its partition's (tests/test_slurm.py: a partition's shorter limit).
    assert sweep(*args[:-4], "--seeds", "7", "--out", str(out), "--slurm", env=env).returncode == 0
    later = max(out.glob("sweep.*.sbatch"), key=lambda p: p.stat().st_mtime).read_text().splitlines()
    assert "#SBATCH --array=1-2" in later and not [line for line in later if line.startswith(("#SBATCH --time", "#SBATCH -t"))]
    for task_id in range(1, 7):  # run the generated job script as SLURM would, one task at a time
        task = subprocess.run(["bash", str(job_path)], env={**env, "SLURM_ARRAY_TASK_ID": str(task_id)},
                              capture_output=True, text=True, timeout=60)
        assert task.returncode == 0, task.stderr
    assert calls.read_text().splitlines() == expected  # task i ran the i-th command, each once


def test_slurm_tasks_run_the_code_and_python_of_their_submission(tmp_path, fake_python):
    env, calls = fake_python
    Path(env["PYTHON"]).write_text(FAKE_PYTHON.replace('echo "$*"', 'echo "$PWD $*"'))  # where each run ran
    out = tmp_path / "sweep"
    made = subprocess.run(["bash", SWEEP, "--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1", "--out", str(out),
                           "--slurm"], cwd=tmp_path, env={**env, "PYTHON": "./fake_python"}, capture_output=True,
                          text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    (job,) = out.glob("sweep.*.sbatch")
    (code,) = out.glob("code.*")
    assert f"PYTHON={tmp_path}/fake_python exec bash {code}/scripts/sweep.sh " in job.read_text()  # absolute
    git = ["git", "-C", str(code)]
    assert subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True).stdout == subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True).stdout
    # The copy holds the tree's uncommitted changes too (a dirty tree's runs say so in their records).
    assert subprocess.run([*git, "diff", "HEAD"], capture_output=True, text=True).stdout == subprocess.run(
        ["git", "-C", str(REPO), "diff", "HEAD"], capture_output=True, text=True).stdout
    task = subprocess.run(["bash", str(job)], env={**os.environ, "SLURM_ARRAY_TASK_ID": "1", "FAKE_CALLS": str(calls)},
                          capture_output=True, text=True, timeout=60)  # no PYTHON of its own, as under --export=NONE
    assert task.returncode == 0, task.stdout + task.stderr
    assert calls.read_text().startswith(f"{code} ppo.py --env Hopper-v5 --seed 1 ")


def test_slurm_refuses_a_python_without_torch_and_gymnasium(tmp_path):
    bare = tmp_path / "bare_python"  # a real python without its packages, as a compute node's own python often is
    bare.write_text(f"#!/bin/sh\nexec {sys.executable} -S \"$@\"\n")
    bare.chmod(0o755)
    out = tmp_path / "sweep"
    result = sweep("--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1", "--out", str(out), "--slurm",
                   env={**os.environ, "PYTHON": str(bare)})
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1 and not list(out.glob("sweep.*"))
    assert (f"PYTHON={bare} cannot import torch and gymnasium (ModuleNotFoundError: No module named 'torch')"
            in result.stderr)


def test_slurm_signal_lead_fits_the_time_limit(tmp_path, fake_python):
    env, _ = fake_python
    for opts, lead in (("--time=00:02:00", 12), ("-t 1", 10), ("-t 30", 180), ("--time 2-00:00:00", 300),
                       ("--mem=4G", 300)):  # the partition's limit, which no SLURM here can tell
        out = tmp_path / opts.replace(" ", "_")
        assert sweep("--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1", "--out", str(out), "--slurm",
                     "--slurm-opts", opts, env=env).returncode == 0
        assert f"#SBATCH --signal=B:USR1@{lead}" in next(out.glob("sweep.*.sbatch")).read_text().splitlines(), opts
    bad = sweep("--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1", "--out", str(tmp_path / "bad"), "--slurm",
                "--slurm-opts", "--time=1:2:3:4", env=env)
    assert bad.returncode == 2 and bad.stderr == ("sweep.sh: error: --slurm-opts: '1:2:3:4' is not a SLURM time limit "
                                                  "(M, M:S, H:M:S, D-H, D-H:M or D-H:M:S)\n")


# A run that a stop signal reaches in its last iteration: it exits 0, as the scripts do. Its record takes a while.
FINISHING_PYTHON = """#!/usr/bin/env bash
[[ "$1" == -c ]] && exit 0
if [[ "$1" == scripts/records.py ]]; then touch "$FAKE_CALLS.records"; sleep 3; echo records >> "$FAKE_CALLS"; exit 0; fi
trap 'echo run >> "$FAKE_CALLS"; exit 0' TERM
touch "$FAKE_CALLS.run"
sleep 60 & wait
"""


def test_a_signal_as_the_run_finishes_or_after_costs_the_task_nothing(tmp_path, fake_python):
    env, calls = fake_python
    Path(env["PYTHON"]).write_text(FINISHING_PYTHON)
    out = tmp_path / "sweep"
    assert sweep("--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1", "--out", str(out), "--results",
                 str(tmp_path / "results"), "--slurm", env=env).returncode == 0
    (tmp_path / "bin").mkdir()  # an scontrol that only notes a call: a requeue would show in the calls
    (tmp_path / "bin" / "scontrol").write_text('#!/bin/sh\necho "scontrol $*" >> "$FAKE_CALLS"\n')
    (tmp_path / "bin" / "scontrol").chmod(0o755)
    task = subprocess.Popen(["bash", str(next(out.glob("sweep.*.sbatch")))], stdout=subprocess.PIPE, text=True,
                            env={**env, "SLURM_ARRAY_TASK_ID": "1", "SLURM_ARRAY_JOB_ID": "7",
                                 "PATH": f"{tmp_path / 'bin'}{os.pathsep}{os.environ['PATH']}"})
    for stage in ("run", "records"):  # the time limit's notice during the run's last iteration, then during its record
        deadline = time.monotonic() + 60
        while not Path(f"{calls}.{stage}").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        task.send_signal(signal.SIGUSR1)
    stdout, _ = task.communicate(timeout=60)
    assert task.returncode == 0 and "done  ppo__Hopper-v5__1" in stdout and "requeue" not in stdout, stdout
    assert calls.read_text().splitlines() == ["run", "records"]  # the record was made, not cut short
    assert (out / "logs" / "ppo__Hopper-v5__1.done").exists()
    assert not (out / "logs" / "ppo__Hopper-v5__1.stopped").exists()


@pytest.mark.parametrize("args, message", [
    (["--agents", "ppo nope", "--envs", "Hopper-v5", "--seeds", "1"], "unknown agent 'nope'"),
    (["--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1", "--workers", "0"], "--workers must be a positive"),
    (["--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1", "--seeds-per-process", "0"],
     "--seeds-per-process must be a positive"),
    (["--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "one"], "seeds must be integers, got 'one'"),
    (["--bogus"], "unknown option '--bogus'"),
])
def test_sweep_bad_input_is_a_one_line_error(args, message, tmp_path):
    result = sweep(*args, "--out", str(tmp_path / "sweep"))
    assert result.returncode == 2 and message in result.stderr and len(result.stderr.splitlines()) == 1


def test_seeds_per_process_packs_the_seeds_not_done_yet(tmp_path, fake_python):
    env, calls = fake_python
    out = tmp_path / "sweep"
    args = ["--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1 2 3 4 5", "--out", str(out)]
    packed = sweep(*args, "--seeds-per-process", "5", "--dry-run").stdout.splitlines()
    assert packed == [f"ppo.py --env Hopper-v5 --seed 1 --num-seeds 5 --exp-name ppo --runs-dir {out}/runs/ppo__Hopper-v5__1-5"]
    (out / "logs").mkdir(parents=True)
    (out / "logs" / "ppo__Hopper-v5__3.done").touch()  # seed 3 finished in an earlier, unpacked sweep
    result = sweep(*args, "--seeds-per-process", "5", env=env)
    assert result.returncode == 0, result.stderr
    assert "skip  ppo__Hopper-v5__3 (done)" in result.stdout
    assert sorted(line.split(" --exp-name")[0] for line in calls.read_text().splitlines()) == [
        "ppo.py --env Hopper-v5 --seed 1 --num-seeds 2", "ppo.py --env Hopper-v5 --seed 4 --num-seeds 2"]
    assert sorted(p.name for p in (out / "logs").glob("*.done")) == [f"ppo__Hopper-v5__{s}.done" for s in range(1, 6)]
    again = sweep(*args, "--seeds-per-process", "3", env=env)  # another packing: every seed is done
    assert "sweep: 0 runs, 0 done, 0 failed" in again.stdout and len(calls.read_text().splitlines()) == 2


def test_a_seed_with_a_committed_record_is_done_and_a_finished_run_makes_its_records(tmp_path, fake_python):
    env, calls = fake_python
    out, results = tmp_path / "sweep", tmp_path / "results"
    (results / "Hopper-v5" / "ppo").mkdir(parents=True)
    (results / "Hopper-v5" / "ppo" / "seed2.json").write_text("{}")  # from another machine's campaign
    args = ["--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1 2 3", "--seeds-per-process", "3",
            "--out", str(out), "--results", str(results)]
    result = sweep(*args, env=env)
    assert result.returncode == 0, result.stderr
    assert "skip  ppo__Hopper-v5__2 (done)" in result.stdout
    lines = calls.read_text().splitlines()
    runs = [line for line in lines if line.startswith("ppo.py")]
    assert [line.split(" --exp-name")[0] for line in runs] == ["ppo.py --env Hopper-v5 --seed 1",
                                                              "ppo.py --env Hopper-v5 --seed 3"]
    assert sorted(line for line in lines if "records.py" in line) == sorted(
        f"scripts/records.py {out}/runs/ppo__Hopper-v5__{seed} --out {results}" for seed in (1, 3))
    # Every seed done: nothing to submit, said in one line, and no job file (an array 1-0 is an sbatch error).
    finished = sweep(*args, "--slurm", "--submit", env=env)
    assert finished.returncode == 0 and not list(out.glob("sweep.*.sbatch")), finished.stderr
    assert finished.stdout.splitlines()[-1] == (f"sweep: nothing to run: every seed is done (a marker in {out}/logs or a "
                                                f"record in {results}); no job written")
    job = sweep(*args[:5], "1 2 3 4", *args[6:], "--slurm", env=env)
    assert job.returncode == 0 and f"--results {results}" in next(out.glob("sweep.*.sbatch")).read_text()


@pytest.mark.parametrize("plan, args, message", [
    ("Hopper-v5\n", [], "plan.txt:1: a line is 'ENV AGENT [AGENT ...]', got 'Hopper-v5' alone"),
    ("# nothing\n\n", [], "lists no runs"),
    ("Hopper-v5 ppo nope\n", [], "unknown agent 'nope'"),
    ("Hopper-v5 ppo\n", ["--agents", "ppo"], "--plan takes the place of --agents and --envs"),
])
def test_sweep_plan_bad_input_is_a_one_line_error(plan, args, message, tmp_path):
    (tmp_path / "plan.txt").write_text(plan)
    result = sweep("--plan", str(tmp_path / "plan.txt"), *args, "--seeds", "1", "--out", str(tmp_path / "sweep"))
    assert result.returncode == 2 and message in result.stderr and len(result.stderr.splitlines()) == 1


def test_sweep_plan_runs_its_lines_in_order(tmp_path):
    (tmp_path / "plan.txt").write_text("# a comment\nSwimmer-v5 ppo_rnd ppo  # Swimmer first\n\nHopper-v5 ppo\n")
    result = sweep("--plan", str(tmp_path / "plan.txt"), "--seeds", "2", "--out", str(tmp_path / "sweep"), "--dry-run")
    assert result.returncode == 0, result.stderr
    assert [(line.split()[2], line.split()[0]) for line in result.stdout.splitlines()] == [
        ("Swimmer-v5", "ppo_rnd.py"), ("Swimmer-v5", "ppo.py"), ("Hopper-v5", "ppo.py")]


def test_two_local_sweeps_at_once_over_one_out_train_each_run_once(tmp_path):
    out, results = tmp_path / "sweep", tmp_path / "results"
    args = ["bash", SWEEP, "--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1 2", "--out", str(out), "--results",
            str(results), "--", "--total-timesteps", "1024", "--num-steps", "512", "--num-minibatches", "4",
            "--update-epochs", "2", "--eval-episodes", "2"]
    env = {**os.environ, "PYTHON": sys.executable}  # real runs: the lock is the scripts' and the sweep's own
    sweeps = [subprocess.Popen(args, stdout=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    printed = [sweep_run.communicate(timeout=300)[0] for sweep_run in sweeps]
    assert [sweep_run.returncode for sweep_run in sweeps] == [0, 0], printed  # nothing left to do for either
    started = sorted(line for text in printed for line in text.splitlines() if line.startswith(("start", "resume")))
    assert started == ["start ppo__Hopper-v5__1", "start ppo__Hopper-v5__2"], printed  # each by one sweep, once
    assert "held  ppo__Hopper-v5__" in "".join(printed)  # the other sweep said it left the run to its holder
    for seed in (1, 2):
        assert len(list((out / "runs").glob(f"*/Hopper-v5__ppo__{seed}__*"))) == 1
        record = json.loads((results / "Hopper-v5" / "ppo" / f"seed{seed}.json").read_text())
        assert record["eval_episodes"] == 2 and record["resumes"] == []
    assert not list(out.glob("commands.*.tsv"))  # each sweep read its own list, and removed it


@pytest.mark.parametrize("ending, summary_line, status", [
    ("ppo__Hopper-v5__1.done", "sweep: 1 runs, 1 done, 0 failed", 0),
    ("ppo__Hopper-v5__1.failed", "sweep: 1 runs, 0 done, 1 failed", 1),
    ("ppo__Hopper-v5__1.stopped", "sweep: 1 runs, 0 done, 0 failed, 1 stopped (they resume), 0 not started", 1),
])
def test_a_run_its_holder_ends_while_the_summary_waits_for_its_lock_counts_as_it_ended(tmp_path, ending, summary_line,
                                                                                        status):
    # The race behind a CI failure: the other sweep ended the run (its marker written, then its lock released)
    # between the summary's look at the markers and its probe of the lock. The test is that other sweep: it lets go
    # while the summary's probe waits for the lock.
    logs = tmp_path / "sweep" / "logs"
    logs.mkdir(parents=True)
    (tmp_path / "sweep" / "commands.tsv").write_text("ppo__Hopper-v5__1\tppo.py --env-id Hopper-v5 --seed 1\n")
    lock_path = logs / "ppo__Hopper-v5__1.lock"
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        summary = subprocess.Popen(["bash", SWEEP, "--out", str(tmp_path / "sweep"), "--summary"],
                                   stdout=subprocess.PIPE, text=True)
        probing = has_open(summary, lock_path)  # its probe waits for the lock
        (logs / ending).touch()
    stdout, _ = summary.communicate(timeout=60)
    assert probing, f"the summary never opened {lock_path}: {stdout}"
    assert summary.returncode == status and stdout.splitlines()[-1] == summary_line, stdout


def has_open(process, path, timeout=30):
    """Whether the live process opens path (one of its descriptors points at it) within timeout seconds."""
    descriptors, target = Path(f"/proc/{process.pid}/fd"), os.path.realpath(path)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        try:
            names = os.listdir(descriptors)
        except FileNotFoundError:  # it ended as we looked
            return False
        for name in names:
            try:
                if os.readlink(descriptors / name) == target:
                    return True
            except FileNotFoundError:  # closed as we looked (a $(...)'s pipe): not the process ending
                continue
        time.sleep(0.002)
    return False


def test_an_env_id_with_a_slash_runs_under_its_file_safe_name_in_keys_logs_markers_and_records(tmp_path, fake_python):
    env, calls = fake_python
    out, results, task = tmp_path / "sweep", tmp_path / "results", "dm_control/cartpole-swingup_sparse-v0"
    safe = "dm_control+cartpole-swingup_sparse-v0"  # wrappers.file_safe_id(task)
    (out / "logs").mkdir(parents=True)
    (out / "logs" / f"ppo__{safe}__1.done").touch()  # seed 1 done here, seed 2 on another machine (its record)
    (results / safe / "ppo").mkdir(parents=True)
    (results / safe / "ppo" / "seed2.json").write_text("{}")
    args = ["--agents", "ppo", "--envs", task, "--seeds", "1 2 3 4", "--seeds-per-process", "2", "--out", str(out),
            "--results", str(results)]
    result = sweep(*args, env=env)
    assert result.returncode == 0, result.stderr
    assert f"skip  ppo__{safe}__1 (done)" in result.stdout and f"skip  ppo__{safe}__2 (done)" in result.stdout
    (run,) = [line for line in calls.read_text().splitlines() if line.startswith("ppo.py")]
    assert run == f"ppo.py --env {task} --seed 3 --num-seeds 2 --exp-name ppo --runs-dir {out}/runs/ppo__{safe}__3-4"
    assert sorted(p.name for p in (out / "logs").iterdir()) == [f"ppo__{safe}__{name}" for name in
                                                                ("1.done", "3-4.log", "3.done", "3.lock", "4.done",
                                                                 "4.lock")]  # each seed run here, locked
    assert "sweep: 0 runs" in sweep(*args, env=env).stdout  # every seed done: its markers are found again
