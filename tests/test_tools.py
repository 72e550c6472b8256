"""scripts/: the seed sweep (local and SLURM back ends) and the plotter, on fake runs and synthetic logs."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex
from torch.utils.tensorboard import SummaryWriter

from conftest import REPO, write_record

sys.path.insert(0, str(REPO / "scripts"))
import plot  # noqa: E402
import stats  # noqa: E402

SWEEP = str(REPO / "scripts" / "sweep.sh")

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


def sweep(*args, env=None):
    return subprocess.run(["bash", SWEEP, *args], capture_output=True, text=True, env=env, timeout=120)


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
    assert not any(line.startswith("#SBATCH --time=24") for line in job)  # the default only without --time
    # A later call with other seeds rewrites commands.tsv, not the file this array reads.
    assert sweep(*args[:-4], "--seeds", "7", "--out", str(out), "--slurm", env=env).returncode == 0
    assert "#SBATCH --time=24:00:00" in max(out.glob("sweep.*.sbatch"), key=lambda p: p.stat().st_mtime).read_text()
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
                       ("--mem=4G", 300)):  # the default limit, 24 hours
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


def write_run(folder, env, agent, seed, steps, returns, scalars=None, flags=None):
    """A run directory as the agent scripts name and log it: the returns at the steps, and any more scalars (tag ->
    (steps, values)); with flags (its TEXT tab's), a finished run: charts/SPS at its last step, as records.py asks."""
    writer = SummaryWriter(str(folder / f"{env}__{agent}__{seed}__1700000000"))
    for tag, (tag_steps, values) in {"charts/episodic_return": (steps, returns), **(scalars or {})}.items():
        for step, value in zip(tag_steps, values):
            writer.add_scalar(tag, value, step)
    if flags:
        writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(f"|{k}|{v}|" for k, v in flags.items()))
        writer.add_scalar("charts/SPS", 1000, flags["total_timesteps"])
    writer.close()


def test_plot_draws_the_figure_and_a_table_of_the_known_values(tmp_path):
    runs = tmp_path / "runs"
    steps = np.arange(100, 10_001, 100)
    finals = {"agent_a": [10.0, 20.0, 30.0, 40.0, 1000.0], "agent_b": [5.0, 7.0]}
    for agent, values in finals.items():
        for seed, final in enumerate(values, start=1):
            returns = np.where(steps >= 9000, final, -1.0)  # the last 10% of steps hold the final value
            for env in ("Hopper-v5", "Walker2d-v5"):
                write_run(runs, env, agent, seed, steps, returns)
    out = tmp_path / "docs" / "fig"
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "plot.py"), str(runs), "--out", str(out),
                             "--agents", "agent_a", "agent_b"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    assert [(r["env"], r["agent"], r["seeds"]) for r in rows] == [
        ("Hopper-v5", "agent_a", "5"), ("Hopper-v5", "agent_b", "2"),
        ("Walker2d-v5", "agent_a", "5"), ("Walker2d-v5", "agent_b", "2")]
    a, b = rows[0], rows[1]
    assert float(a["final_mean"]) == pytest.approx(np.mean(finals["agent_a"]))
    assert float(a["final_std"]) == pytest.approx(np.std(finals["agent_a"], ddof=1))
    assert a["finals"] == "1:10.0 2:20.0 3:30.0 4:40.0 5:1000.0"
    assert a["interval"] == "95% CI (rliable bootstrap, 5 seeds)"
    assert 10.0 <= float(a["interval_low"]) < 220.0 < float(a["interval_high"]) <= 1000.0
    assert float(b["final_mean"]) == pytest.approx(6.0) and float(b["final_std"]) == pytest.approx(np.sqrt(2))
    assert b["interval"] == "range of the 2 seeds (too few for a CI)"
    assert (float(b["interval_low"]), float(b["interval_high"])) == (5.0, 7.0)
    table = out.with_suffix(".md").read_text()
    assert "| Hopper-v5 | agent_a | 5 | 220.0 ± 436.2 | 1:10.0, 2:20.0, 3:30.0, 4:40.0, 5:1000.0 | [" in table
    assert "| Hopper-v5 | agent_b | 2 | 6.0 ± 1.4 | 1:5.0, 2:7.0 | [5.0, 7.0] range of the 2 seeds (too few for a CI) |" in table


def test_one_seed_gets_no_interval_and_records_plot_like_event_files(tmp_path):
    runs = tmp_path / "runs"
    steps = np.arange(100, 10_001, 100)
    write_run(runs, "Hopper-v5", "agent_a", 1, steps, np.where(steps >= 9000, 50.0, -1.0))
    records = tmp_path / "results"
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "records.py"), str(runs), "--out", str(records)],
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 0 and "0 made" in made.stdout  # a run without its TEXT tab is not a finished run
    out = tmp_path / "fig"
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "plot.py"), str(runs), "--out", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "| Hopper-v5 | agent_a | 1 | 50.0 | 1:50.0 | none (1 seed) |" in out.with_suffix(".md").read_text()


def test_binned_curve_averages_each_bin_and_carries_over_empty_ones():
    edges = np.array([0.0, 10.0, 20.0, 30.0])
    curve = plot.binned_curve(np.array([2, 5, 25]), np.array([1.0, 3.0, 7.0]), edges)
    np.testing.assert_array_equal(curve, [2.0, 2.0, 7.0])


# Per task: the random policy's return and PPO's mean final return (HalfCheetah's random return is negative).
TASKS = {"Hopper-v5": (18.0, 1000.0), "Walker2d-v5": (2.0, 400.0), "HalfCheetah-v5": (-290.0, 1500.0)}
SPREAD = [-0.2, -0.1, 0.0, 0.1, 0.2]  # each seed's offset in normalised score: symmetric, so IQM = mean


def write_scores(folder, envs, agent, level, seeds=5, tasks=TASKS):
    """An agent's records whose normalised scores (0 = random, 1 = PPO's mean) are level + SPREAD[seed]."""
    for env in envs:
        random_return, ppo_mean = tasks[env]
        for seed, offset in enumerate(SPREAD[:seeds], start=1):
            write_record(folder, env, agent, seed, random_return + (ppo_mean - random_return) * (level + offset))


def write_random_returns(path, envs):
    path.write_text(json.dumps({env: {"return": TASKS[env][0]} for env in envs}))


def test_an_interval_is_a_function_of_its_scores_whatever_numpy_drew_before():
    finals = np.array([2646.1, 1503.0, 2621.2, 2651.0, 2549.4])
    first = stats.interval(finals)
    np.random.seed(12345)  # rliable resamples from numpy's global generator; another draw came before
    np.random.random(7)
    after = np.random.get_state()[1].copy()
    assert stats.interval(finals) == first
    assert stats.bootstrap_ci(stats.probability_of_improvement, finals[:, None], finals[::-1, None] - 500) == \
        stats.bootstrap_ci(stats.probability_of_improvement, finals[:, None], finals[::-1, None] - 500)
    assert (np.random.get_state()[1] == after).all()  # and the caller's generator is left as it was


def test_plot_across_tasks_normalises_by_ppo_and_gives_iqm_and_probability_of_improvement(tmp_path):
    records, randoms = tmp_path / "results", tmp_path / "random_returns.json"
    write_scores(records, TASKS, "ppo", 1.0)
    write_scores(records, TASKS, "ee_first_exp", 3.0)
    write_random_returns(randoms, TASKS)
    out = tmp_path / "fig"
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "plot.py"), str(records), "--out", str(out),
                             "--agents", "ppo", "ee_first_exp", "--random-returns", str(randoms)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    rows = {(r["metric"], r["agent"]): r for r in csv.DictReader(open(tmp_path / "fig_aggregate.csv"))}
    assert sorted(rows) == [("IQM of normalised score", "ee_first_exp"), ("IQM of normalised score", "ppo"),
                            ("P(improvement over ppo)", "ee_first_exp")]
    ppo, ee = rows[("IQM of normalised score", "ppo")], rows[("IQM of normalised score", "ee_first_exp")]
    assert float(ppo["estimate"]) == pytest.approx(1.0)
    assert float(ee["estimate"]) == pytest.approx(3.0)  # only so if the random return is subtracted first
    assert ee["interval"] == "95% CI (rliable stratified bootstrap, 3 tasks × 5 seeds)"
    assert 2.8 <= float(ee["interval_low"]) < 3.0 < float(ee["interval_high"]) <= 3.2
    improvement = rows[("P(improvement over ppo)", "ee_first_exp")]
    assert improvement["baseline"] == "ppo" and float(improvement["estimate"]) > 0.9
    assert improvement["interval"] == "95% CI (rliable stratified bootstrap, 3 tasks × 5 vs 5 seeds)"
    table = out.with_suffix(".md").read_text()
    assert "Across tasks: normalised score = (final return - random) / (ppo's mean final return - random)" in table
    assert "| IQM of normalised score | ppo | 3 × 5 | 1.00 | [" in table
    assert "| P(improvement over ppo) | ee_first_exp | 3 × 5 vs 5 | 1.00 | [1.00, 1.00] 95% CI" in table
    assert "| IQM of normalised score | ee_first_exp | 3 × 5 | 3.00 |" in result.stdout


def test_plot_across_tasks_needs_two_tasks_the_reference_and_five_seeds_for_an_interval(tmp_path):
    randoms = tmp_path / "random_returns.json"
    write_random_returns(randoms, TASKS)

    def aggregate(folder, agents=("ppo", "ee_first_exp")):
        return plot.across_tasks(plot.load_runs([folder]), list(agents), "ppo", randoms)

    one_task = tmp_path / "one_task"
    write_scores(one_task, ["Hopper-v5"], "ppo", 1.0)
    write_scores(one_task, ["Hopper-v5"], "ee_first_exp", 3.0)
    assert aggregate(one_task) == ([], ["Across tasks: none; the aggregate needs two or more tasks, and the data "
                                        "hold one (Hopper-v5)."])
    no_ppo = tmp_path / "no_ppo"
    write_scores(no_ppo, TASKS, "ee_first_exp", 3.0)
    rows, lines = aggregate(no_ppo, ["ee_first_exp"])
    assert rows == [] and "needs two or more tasks with runs of ppo to normalise by, and it has 0" in lines[0]

    three_seeds = tmp_path / "three_seeds"
    write_scores(three_seeds, ["Hopper-v5", "Walker2d-v5"], "ppo", 1.0, seeds=3)
    write_scores(three_seeds, ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5"], "ee_first_exp", 3.0, seeds=3)
    write_scores(three_seeds, ["Hopper-v5"], "ppo_gasil", 2.0, seeds=3)
    rows, lines = aggregate(three_seeds, ["ppo", "ppo_gasil", "ee_first_exp"])
    ppo, gasil, ee, improvement, over_gasil = rows
    for one_task in (gasil, over_gasil):
        assert np.isnan(one_task["estimate"])
        assert one_task["interval"] == "none: the aggregate needs two or more tasks, and it has 1"
    assert (gasil["seeds"], over_gasil["seeds"]) == ("3", "3 vs 3")  # its one task's seeds are still said
    # SPREAD[:3] averages -0.1: PPO's mean, the 1, is 0.9 on write_scores's scale, and EE's 2.9.
    assert ppo["estimate"] == pytest.approx(1.0) and ee["estimate"] == pytest.approx(2.9 / 0.9)
    assert ee["tasks"] == "Hopper-v5 Walker2d-v5"
    assert np.isnan(ee["interval_low"]) and improvement["estimate"] == 1.0
    assert ee["interval"] == "omitted: too few seeds for a CI (2 tasks × 3 seeds; it needs 5 a task)"
    assert improvement["interval"] == "omitted: too few seeds for a CI (2 tasks × 3 vs 3 seeds; it needs 5 a task)"
    assert "Left out: HalfCheetah-v5 (no runs of ppo to normalise by)." in lines
    assert "| IQM of normalised score | ee_first_exp | 2 × 3 | 3.22 | omitted: too few seeds" in "\n".join(lines)


@pytest.mark.parametrize("random_envs, ppo_level, message, remedy", [
    (None, 1.0, "error: cannot read the random-policy returns", "python scripts/random_policy.py --env ENV --out"),
    (["Hopper-v5"], 1.0, "error: no random-policy return for Walker2d-v5 in",
     "python scripts/random_policy.py --env Walker2d-v5 --out"),
    (["Hopper-v5", "Walker2d-v5"], -0.5, "error: on Hopper-v5 ppo's mean final return (-473.0) is not above",
     "choose another agent with --reference"),
])
def test_plot_across_tasks_bad_input_is_a_one_line_error_before_anything_is_written(random_envs, ppo_level, message,
                                                                                    remedy, tmp_path):
    records, randoms = tmp_path / "results", tmp_path / "random_returns.json"
    write_scores(records, ["Hopper-v5", "Walker2d-v5"], "ppo", ppo_level)
    if random_envs:
        write_random_returns(randoms, random_envs)
    out = tmp_path / "fig"
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "plot.py"), str(records), "--out", str(out),
                             "--random-returns", str(randoms)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 1 and message in result.stderr and len(result.stderr.splitlines()) == 1
    assert remedy in result.stderr
    assert not out.with_suffix(".md").exists()


@pytest.mark.parametrize("flags, message", [
    (["--policy", "zeros"], "error: --policy must be uniform or zero, got 'zeros'"),
    (["--policy", "zero", "--out", "table.json"], "error: --out stores the uniform policy's return"),
])
def test_random_policy_refuses_an_unknown_policy_and_storing_the_zero_one(tmp_path, flags, message):
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "random_policy.py"), "--env", "InvertedPendulum-v5",
                           *flags], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert made.returncode == 2 and message in made.stderr.splitlines()[-1]
    assert not (tmp_path / "table.json").exists()


def test_the_zero_policy_is_the_action_0_at_every_step():
    # Given no push, InvertedPendulum falls only as fast as its reset noise tips it (about 22 steps an
    # episode at seed 0); uniform pushes topple it in about 5. A "zero" policy that sampled would not pass.
    def mean_return(policy):
        made = subprocess.run([sys.executable, str(REPO / "scripts" / "random_policy.py"), "--env",
                               "InvertedPendulum-v5", "--episodes", "5", "--policy", policy],
                              capture_output=True, text=True, timeout=120)
        assert made.returncode == 0, made.stderr
        assert f"InvertedPendulum-v5: {policy} policy, 5 episodes: return " in made.stdout
        return float(made.stdout.split("return ")[1].split()[0])

    assert mean_return("zero") > 2 * mean_return("uniform")


def test_random_policy_stores_its_return_where_plot_normalises_by_it(tmp_path):
    randoms = tmp_path / "random_returns.json"
    randoms.write_text(json.dumps({"Hopper-v5": {"return": TASKS["Hopper-v5"][0]}}))  # an earlier entry, kept
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "random_policy.py"), "--env", "InvertedPendulum-v5",
                           "--episodes", "5", "--out", str(randoms)], capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    table = json.loads(randoms.read_text())
    pendulum = table["InvertedPendulum-v5"]
    assert sorted(table) == ["Hopper-v5", "InvertedPendulum-v5"] and pendulum["episodes"] == 5
    assert f"return {pendulum['return']:.1f} ± {pendulum['std']:.1f}" in made.stdout
    assert pendulum["command"].startswith("python scripts/random_policy.py --env InvertedPendulum-v5 --episodes 5")
    tasks = {**TASKS, "InvertedPendulum-v5": (pendulum["return"], 500.0)}
    records = tmp_path / "results"
    for agent, level in (("ppo", 1.0), ("ee_first_exp", 3.0)):
        write_scores(records, ["Hopper-v5", "InvertedPendulum-v5"], agent, level, tasks=tasks)
    rows, _ = plot.across_tasks(plot.load_runs([records]), ["ppo", "ee_first_exp"], "ppo", randoms)
    assert rows[1]["agent"] == "ee_first_exp" and rows[1]["estimate"] == pytest.approx(3.0)


SQUARE_WAVE = [1, 1, 1, 0, 0, 0, 1, 1, 0, 0]  # the interval schedule's nu, one value a 10k steps
SQUARE_WAVE_SWITCHES = [(40_000, "↓"), (70_000, "↑"), (90_000, "↓")]
SQUARE_WAVE_SPANS = [(0, 30_000), (60_000, 80_000)]  # each point stands for the 10k steps up to it


@pytest.mark.parametrize("nu, switches", [
    (SQUARE_WAVE, SQUARE_WAVE_SWITCHES),
    ([1, 1, 0, 0, 0, 0, 0, 0, 0, 0], [(30_000, "↓")]),  # first_exp: one switch, for good
    ([1, 1, 0.5, 0, 0, 0.25, 1, 1, 1, 1], [(40_000, "↓"), (70_000, "↑")]),  # straddling rollouts: 0.5 still explores
    ([0] * 10, []),  # no_exp never explores
])
def test_stage_switches_are_the_first_points_past_one_half(nu, switches):
    assert plot.stage_switches(10_000 * np.arange(1, 11), np.array(nu, dtype=float)) == switches


def test_event_files_and_records_give_the_same_stage_switches_and_runs_without_nu_none(tmp_path):
    runs, records = tmp_path / "runs", tmp_path / "results"
    steps = 10_000 * np.arange(1, 11)  # logged at the records' bin ends, where both must agree
    write_run(runs, "Hopper-v5", "ee_interval", 1, steps, np.ones(10), scalars={"charts/nu": (steps, SQUARE_WAVE)})
    write_run(runs, "Hopper-v5", "ppo", 1, steps, np.ones(10))
    write_record(records, "Hopper-v5", "ee_interval", 1, 1.0, nu=SQUARE_WAVE)
    write_record(records, "Hopper-v5", "ppo", 1, 1.0)
    for source in (runs, records):
        loaded = plot.load_runs([source])
        (seed, _, _, switches, spans, _), = loaded[("Hopper-v5", "ee_interval")]
        assert (seed, switches, spans) == (1, SQUARE_WAVE_SWITCHES, SQUARE_WAVE_SPANS)
        assert loaded[("Hopper-v5", "ppo")][0][3:5] == ([], [])


@pytest.mark.parametrize("steps, nu, spans", [
    (10_000 * np.arange(1, 11), SQUARE_WAVE, SQUARE_WAVE_SPANS),
    (10_000 * np.arange(1, 11), [1, 1, 0.5, 0, 0, 0.25, 1, 1, 1, 1], [(0, 30_000), (60_000, 100_000)]),
    (np.array([2048, 4096, 6144, 8192]), [1, 1, 0, 0], [(0, 4096)]),  # event files: a point a rollout
    (10_000 * np.arange(1, 4), [0, 0, 0], []),
])
def test_exploration_stages_span_the_steps_each_exploring_point_stands_for(steps, nu, spans):
    assert plot.exploring_spans(steps, np.array(nu, dtype=float)) == spans


def test_stages_are_shaded_where_seeds_agree_and_switches_ticked_per_seed_where_they_differ():
    _, (agree, differ, alone) = plot.plt.subplots(1, 3)
    assert plot.mark_switches(agree, {1: SQUARE_WAVE_SWITCHES, 2: SQUARE_WAVE_SWITCHES}, "C3", "ticks") == \
        "all 2 seeds: ↓40k ↑70k ↓90k"
    assert len(agree.lines) == 0  # shade_stages draws them
    plot.shade_stages(agree, [("ee_interval", "C3", SQUARE_WAVE_SPANS), ("ee_first_exp", "C1", [(0, 30_000)]),
                              ("ee_no_exp", "C2", [(0, 30_000)]), ("ppo", "C0", [])])
    shaded = [(patch.get_x(), patch.get_x() + patch.get_width(), to_hex(patch.get_facecolor()), patch.get_label())
              for patch in agree.patches]
    assert shaded == [(0, 30_000, to_hex("C3"), "exploration stage: ee_interval"), (60_000, 80_000, to_hex("C3"), None),
                      (0, 30_000, to_hex(plot.SHARED_STAGE), "exploration stage: ee_first_exp, ee_no_exp")]
    adaptive = {1: [(34_000, "↓")], 2: [(1_254_000, "↓"), (2_000_000, "↑")], 3: []}
    assert plot.mark_switches(differ, adaptive, "C4", "ticks") == "seed 1: ↓30k; seed 2: ↓1.25M ↑2M; seed 3: none"
    assert [list(line.get_xdata()) for line in differ.lines] == [[34_000], [1_254_000, 2_000_000], []]
    assert all(line.get_marker() == "|" and line.get_color() == "C4" for line in differ.lines)
    assert differ.get_legend_handles_labels()[1] == ["ticks"]  # one legend entry for them all
    assert plot.mark_switches(alone, {7: SQUARE_WAVE_SWITCHES}, "C5", "ticks") == "seed 7: ↓40k ↑70k ↓90k"
    plot.plt.close("all")


def test_a_figure_of_six_tasks_is_two_rows_of_three_in_the_given_order(tmp_path):
    records = tmp_path / "results"
    tasks = ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Swimmer-v5", "Ant-v5", "Humanoid-v5"]
    for env in tasks:
        for seed in (1, 2):
            write_record(records, env, "ppo", seed, 100.0)
            write_record(records, env, "ee_first_exp", seed, 200.0, nu=[1, 1, 1, 0, 0, 0, 0, 0, 0, 0])
    randoms = tmp_path / "random.json"
    randoms.write_text(json.dumps({env: {"return": 0.0, "std": 1.0} for env in tasks}))
    drawn, real_subplots = [], plot.plt.subplots

    def subplots(*args, **kwargs):  # the real one, keeping its axes to look at
        figure, axes = real_subplots(*args, **kwargs)
        drawn.append(axes)
        return figure, axes

    plot.plt.subplots = subplots
    try:
        lines = plot.write_plot(plot.load_runs([records]), ["ppo", "ee_first_exp"], tmp_path / "fig", 10, "", "ppo",
                                randoms, [], leave_out_unscaled=True, envs=tasks)
    finally:
        plot.plt.subplots = real_subplots
    (axes,) = drawn
    assert axes.shape == (2, 3)
    assert [ax.get_title() for ax in axes.flat] == tasks
    assert [line.split(" | ")[0].lstrip("| ") for line in lines[2:2 + 12:2]] == tasks  # the table in that order
    spans = [(patch.get_x(), patch.get_x() + patch.get_width()) for patch in axes[0, 0].patches]
    assert spans == [(0, 30_000)] and axes[0, 0].patches[0].get_label() == "exploration stage: ee_first_exp"
    assert (tmp_path / "fig.png").read_bytes()[:4] == b"\x89PNG"


def test_plot_lists_the_ee_agents_stage_switches_below_the_per_task_table(tmp_path):
    records = tmp_path / "results"
    for seed in range(1, 6):
        write_record(records, "Hopper-v5", "ppo", seed, 100.0)
        write_record(records, "Hopper-v5", "ee_interval", seed, 200.0, nu=SQUARE_WAVE)
    write_record(records, "Hopper-v5", "ee_adaptive", 1, 300.0, nu=[1, 1, 0.25, 0, 0, 0, 0, 0, 0, 0])
    write_record(records, "Hopper-v5", "ee_adaptive", 2, 300.0, nu=[1, 1, 1, 1, 0.5, 0, 0, 1, 0, 0])
    out = tmp_path / "fig"
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "plot.py"), str(records), "--out", str(out),
                             "--agents", "ppo", "ee_interval", "ee_adaptive"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    lines = out.with_suffix(".md").read_text(encoding="utf-8").splitlines()
    start = lines.index("Stage switches (explore -> imitate ↓, imitate -> explore ↑; where nu crosses 0.5, to 10k steps):")
    assert lines[start - 2].startswith("| Hopper-v5 | ee_adaptive | 2 |") and lines[start - 1] == ""
    assert lines[start + 1:start + 4] == ["- Hopper-v5 ee_interval: all 5 seeds: ↓40k ↑70k ↓90k",
                                          "- Hopper-v5 ee_adaptive: seed 1: ↓30k; seed 2: ↓60k ↑80k ↓90k", ""]


def test_figure_presets_pick_the_papers_agents_and_the_sweep_knows_them_all(tmp_path):
    runs = tmp_path / "runs"
    steps = np.arange(100, 1001, 100)
    for agent in ("ppo", "ee_no_exp", "ee_first_exp"):
        write_run(runs, "Hopper-v5", agent, 1, steps, np.ones(len(steps)))
    out = tmp_path / "fig4"
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "plot.py"), str(runs), "--out", str(out),
                             "--figure", "4"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert [row["agent"] for row in csv.DictReader(open(out.with_suffix(".csv")))] == ["ee_first_exp", "ee_no_exp"]
    every_agent = sorted({agent for agents in plot.FIGURES.values() for agent in agents})
    dry_run = sweep("--agents", " ".join(every_agent), "--envs", "Hopper-v5", "--seeds", "1",
                    "--out", str(tmp_path / "sweep"), "--dry-run")
    assert dry_run.returncode == 0, dry_run.stderr
    assert len(dry_run.stdout.splitlines()) == len(every_agent)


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


def test_a_real_runs_record_holds_its_identity_curve_final_and_provenance_and_plots_as_its_events(tmp_path):
    runs, records = tmp_path / "runs", tmp_path / "results"
    flags = ["--total-timesteps", "2048", "--num-steps", "512", "--num-minibatches", "4", "--update-epochs", "2",
             "--runs-dir", str(runs), "--seed", "3"]
    assert subprocess.run([sys.executable, str(REPO / "ppo.py"), *flags], capture_output=True, timeout=300).returncode == 0
    make = [sys.executable, str(REPO / "scripts" / "records.py"), str(runs), "--out", str(records), "--bin", "512"]
    assert "1 made" in subprocess.run(make, capture_output=True, text=True, timeout=120).stdout
    assert "0 made, 1 kept" in subprocess.run(make, capture_output=True, text=True, timeout=120).stdout
    record = json.loads((records / "Hopper-v5" / "ppo" / "seed3.json").read_text())
    assert (record["agent"], record["env"], record["seed"], record["steps"]) == ("ppo", "Hopper-v5", 3, 2048)
    assert record["flags"]["num_steps"] == 512 and record["flags"]["episodic"] is True
    assert len(record["curves"]["episodic_return"]) == 4 and record["final_episodes"] > 0
    assert len(record["curves"]["entropy"]) == 4 and all(e is not None for e in record["curves"]["entropy"])  # an update a bin
    assert record["eval_episodes"] == 10  # ppo.py's default evaluation after training, under its own tag
    assert len(record["provenance"]["commit"]) == 40 and record["provenance"]["torch"]
    assert record["resumes"] == []  # it ran through (test_reliability.py: a resumed one's)
    tables = []
    for source in (runs, records):  # the same table from the event files and from the record
        out = tmp_path / source.name
        subprocess.run([sys.executable, str(REPO / "scripts" / "plot.py"), str(source), "--out", str(out)], check=True,
                       capture_output=True, timeout=120)
        tables.append(out.with_suffix(".md").read_text())
    assert tables[0] == tables[1] and f"| 1 | {record['final_return']:.1f} |" in tables[0]


def test_a_record_holds_the_evaluation_after_training_where_the_run_has_one(tmp_path):
    runs, records = tmp_path / "runs", tmp_path / "results"
    steps, flags = 1000 * np.arange(1, 11), {"total_timesteps": 10_000, "num_envs": 1, "num_steps": 1000}
    write_run(runs, "Hopper-v5", "ppo", 1, steps, np.ones(10), flags=flags,
              scalars={"eval/episodic_return": (range(3), [10.0, 20.0, 60.0])})  # at steps 0, 1, 2, as the scripts log it
    write_run(runs, "Hopper-v5", "ppo", 2, steps, np.ones(10), flags=flags)  # made before the scripts evaluated
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "records.py"), str(runs), "--out", str(records)],
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 0 and "2 made" in made.stdout, made.stdout + made.stderr
    evaluated, older = (json.loads((records / "Hopper-v5" / "ppo" / f"seed{seed}.json").read_text()) for seed in (1, 2))
    assert (evaluated["eval_return"], evaluated["eval_episodes"]) == (30.0, 3)
    assert evaluated["final_return"] == older["final_return"] == 1.0  # the evaluation is not a training episode
    assert not {"eval_return", "eval_episodes"} & older.keys()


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


# A stand-in for CleanRL's script, written the Gymnasium 0.29 way it is: TransformObservation without a
# space, SyncVectorEnv's default autoreset, infos["final_info"] as a list of per-env dicts.
FAKE_CLEANRL = '''
import sys
import gymnasium as gym
import numpy as np

def make_env():
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("Hopper-v5"))
    return gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10))

envs = gym.vector.SyncVectorEnv([make_env for _ in range(2)])
envs.reset(seed=0)
rewards, returns = [], []
for _ in range(300):
    _, reward, _, _, infos = envs.step(np.zeros((2, 3)))
    rewards.append(reward)
    for info in infos.get("final_info", []):
        if info and "episode" in info:
            returns.append(float(info["episode"]["r"]))
rewards = np.array(rewards)
print(f"argv {sys.argv[1:]} episodes {len(returns)} nonzero {np.count_nonzero(rewards)} sum {rewards.sum():.3f} "
      f"returns {sum(returns):.3f}")
'''


def test_parity_runs_cleanrls_gymnasium_0_29_code_on_the_episodic_task(tmp_path):
    script = tmp_path / "ppo_continuous_action.py"
    script.write_text(FAKE_CLEANRL)
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "parity.py"), "_cleanrl", str(script), "--episodic",
                             "--", "--seed", "3"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    words = result.stdout.split()
    episodes, nonzero = int(words[words.index("episodes") + 1]), int(words[words.index("nonzero") + 1])
    assert "argv ['--seed', '3']" in result.stdout and episodes > 0
    assert nonzero == episodes  # episodic: one reward per episode, at its end, with SAME_STEP autoreset
    paid, logged = float(words[words.index("sum") + 1]), float(words[words.index("returns") + 1])
    assert abs(paid - logged) < 1e-3  # the logged (dense) returns are the episodic rewards paid


def write_parity_runs(folder, env, finals):
    """Finished parity runs (their done files written) of each agent, a seed per final return."""
    steps = np.arange(100, 10_001, 100)
    for agent, values in finals.items():
        for seed, final in enumerate(values, start=1):
            job = folder / agent / env / f"seed{seed}"
            write_run(job / "runs", env, agent, seed, steps, np.where(steps >= 9000, final, 0.0))
            (job / "done").touch()
    return steps


def parity_table(folder):
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "parity.py"), "table", str(folder)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_parity_table_compares_each_variant_with_cleanrl_over_finished_runs_only(tmp_path):
    steps = write_parity_runs(tmp_path, "Hopper-v5", {"cleanrl_ppo": [300.0, 320.0, 340.0], "ppo": [310.0, 330.0, 350.0],
                                                      "ppo_cut_sum": [200.0, 205.0, 210.0]})
    write_run(tmp_path / "ppo_clip10" / "Hopper-v5" / "seeds1-5" / "runs", "Hopper-v5", "ppo_clip10", 1, steps,
              np.ones(len(steps)))  # still running: no done file
    rows = {line.split(" | ")[1]: line for line in parity_table(tmp_path).splitlines()[2:]}
    assert sorted(rows) == ["cleanrl_ppo", "ppo", "ppo_cut_sum"]
    assert "| 3 | 320.0 ± 20.0 | 1: 300, 2: 320, 3: 340 |  |" in rows["cleanrl_ppo"]
    assert "+10.0 [-35.3, +55.3], p = 0.57" in rows["ppo"]  # Welch, df 4: t = 0.61, no detectable difference
    assert "-115.0 [-161.1, -68.9], p = 0.01" in rows["ppo_cut_sum"]  # df ~2.2: a clear gap


SLOW_CLEANRL = '''
import pathlib, signal, sys, time
signal.signal(signal.SIGTERM, lambda number, frame: (pathlib.Path("got_sigterm").touch(), sys.exit(3)))
pathlib.Path("started").touch()
time.sleep(60)
'''


def test_parity_run_passes_a_stop_signal_on_to_the_run_going_and_starts_no_more(tmp_path):
    script = tmp_path / "ppo_continuous_action.py"
    script.write_text(SLOW_CLEANRL)
    out = tmp_path / "out"
    benchmark = subprocess.Popen([sys.executable, str(REPO / "scripts" / "parity.py"), "run", "--cleanrl", str(script),
                                  "--variants", "--envs", "Hopper-v5", "--seeds", "1", "2", "--workers", "1",
                                  "--out", str(out)], stdout=subprocess.PIPE, text=True)
    first, second = out / "cleanrl_ppo" / "Hopper-v5" / "seed1", out / "cleanrl_ppo" / "Hopper-v5" / "seed2"
    deadline = time.monotonic() + 60
    while not (first / "started").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    benchmark.send_signal(signal.SIGTERM)
    stdout, _ = benchmark.communicate(timeout=60)
    assert (first / "got_sigterm").exists()  # the run going got the signal (ours would write their checkpoint)
    assert not second.exists()  # and the next one never started
    assert benchmark.returncode == 1 and "0 done, 2 stopped" in stdout, stdout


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


def test_parity_table_pools_the_tasks_by_cleanrls_mean_on_each(tmp_path):
    write_parity_runs(tmp_path, "Hopper-v5", {"cleanrl_ppo": [300.0, 320.0, 340.0], "ppo": [310.0, 330.0, 350.0],
                                              "ppo_cut_sum": [200.0, 205.0, 210.0]})
    write_parity_runs(tmp_path, "Walker2d-v5", {"cleanrl_ppo": [100.0, 200.0], "ppo": [150.0, 150.0]})
    pooled = parity_table(tmp_path).split("Pooled over tasks")[1].splitlines()[4:]
    # ppo's ratios: 310/320, 330/320, 350/320, 150/150, 150/150 (mean 1.019); CleanRL's average 1
    assert pooled == ["| Hopper-v5, Walker2d-v5 episodic | ppo | 2 tasks, 5 v 5 seeds | 1.019 ± 0.047 | "
                      "+0.019 [-0.276, +0.314], p = 0.87 |"]  # ppo_cut_sum ran on one task: not pooled


def test_same_numbers_finds_the_first_value_two_sets_of_runs_part_at(tmp_path):
    steps = np.arange(100, 1001, 100)
    returns = np.linspace(1.0, 2.0, len(steps))
    later = returns.copy()
    later[3] = np.nextafter(np.float32(later[3]), np.float32(10))  # one float32 step apart
    for folder, seed_2 in (("a", returns), ("b", later)):
        write_run(tmp_path / folder, "Hopper-v5", "ppo", 1, steps, returns)
        write_run(tmp_path / folder, "Hopper-v5", "ppo", 2, steps, seed_2)
    command = [sys.executable, str(REPO / "scripts" / "same_numbers.py"), str(tmp_path / "a"), str(tmp_path / "b")]
    result = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == "seed 1 charts/episodic_return: same (10 values)"
    assert lines[1].startswith("seed 2 charts/episodic_return: differs at value 3 (step 400 | 400): ")
    assert lines[1].endswith(", 7 significant digits shared")
    (tmp_path / "c").mkdir()
    empty = subprocess.run(command[:2] + [str(tmp_path / "a"), str(tmp_path / "c")], capture_output=True, text=True)
    assert empty.returncode == 2 and "no seed has a run in both" in empty.stderr
