"""scripts/records.py: a finished run's compact record, from a real short run and from synthetic event files."""

import json
import subprocess
import sys
import time

import numpy as np
from torch.utils.tensorboard import SummaryWriter

from conftest import REPO, write_run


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


def test_a_run_directory_two_writers_shared_gets_no_record(tmp_path):
    runs, records = tmp_path / "runs", tmp_path / "results"
    flags = {"total_timesteps": 4000, "num_envs": 1, "num_steps": 1000, "eval_episodes": 2}
    table = "|param|value|\n|-|-|\n" + "\n".join(f"|{key}|{value}|" for key, value in flags.items())

    def writers(seed, overlapping):
        """Two processes' writers of one run: each logs its half of the steps, at once or one after the other."""
        run_dir = runs / f"Hopper-v5__ppo__{seed}__1700000000"
        first = SummaryWriter(str(run_dir))
        first.add_text("hyperparameters", table)
        for step in (1000, 2000):
            first.add_scalar("charts/episodic_return", 1.0, step)
            first.add_scalar("charts/SPS", 1000, step)
        if not overlapping:
            first.close()
        time.sleep(0.05)  # the second's events come later in wall time, as a resume's do
        second = SummaryWriter(str(run_dir), purge_step=2001)
        for step in (3000, 4000):
            second.add_scalar("charts/episodic_return", 1.0, step)
            second.add_scalar("charts/SPS", 1000, step)
        if overlapping:
            first.add_scalar("charts/episodic_return", 1.0, 3000)  # the first writer goes on too
        return first, second

    for writer in (*writers(1, overlapping=False), *writers(2, overlapping=True)):
        writer.close()
    twice = runs / "Hopper-v5__ppo__3__1700000000"  # one writer, then another that evaluated it again
    for _ in range(2):
        writer = SummaryWriter(str(twice))
        writer.add_text("hyperparameters", table)
        writer.add_scalar("charts/episodic_return", 1.0, 4000)
        writer.add_scalar("charts/SPS", 1000, 4000)
        for episode in range(2):
            writer.add_scalar("eval/episodic_return", 5.0, episode)
        writer.close()
        time.sleep(0.05)
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "records.py"), str(runs), "--out", str(records)],
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 1 and "1 made, 0 kept, 0 runs not finished, 2 refused" in made.stdout, made.stdout
    errors = [line for line in made.stderr.splitlines() if line.startswith("error: ")]  # TensorBoard warns too
    assert len(errors) == 2 and all(line.endswith(": no record made") for line in errors), made.stderr
    assert "Hopper-v5__ppo__2__1700000000: two writers at once (events.out.tfevents." in errors[0]
    assert "Hopper-v5__ppo__3__1700000000: its evaluation comes from 2 writers (events.out.tfevents." in errors[1]
    assert sorted(path.name for path in (records / "Hopper-v5" / "ppo").iterdir()) == ["seed1.json"]  # the lineage


def test_a_sparse_tasks_record_keeps_its_success_rate_under_a_file_safe_folder_and_its_own_id(tmp_path):
    # A run on dm_control/cartpole-swingup_sparse-v0, named as the scripts name it (write_run: wrappers.file_safe_id).
    runs, records, task = tmp_path / "runs", tmp_path / "results", "dm_control/cartpole-swingup_sparse-v0"
    steps = 1000 * np.arange(1, 11)
    successes, returns = np.array([0, 0, 1, 0, 1, 1, 0, 1, 1, 1.0]), np.array([0, 0, 3, 0, 5, 8, 0, 9, 20, 40.0])
    flags = {"env": task, "total_timesteps": 10_000, "num_envs": 1, "num_steps": 1000}
    write_run(runs, task, "ppo", 1, steps, returns, flags=flags,
              scalars={"charts/success_rate": (steps, successes)})
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "records.py"), str(runs), "--out", str(records),
                           "--bin", "5000"], capture_output=True, text=True, timeout=120)
    assert made.returncode == 0 and "1 made" in made.stdout, made.stdout + made.stderr
    sys.path.insert(0, str(REPO / "scripts"))
    import plot
    import records as records_module

    (path,) = records_module.record_paths(records)  # the store's layout, one folder deep, as for any task
    assert path == records / "dm_control+cartpole-swingup_sparse-v0" / "ppo" / "seed1.json"
    record = json.loads(path.read_text())
    assert record["env"] == record["flags"]["env"] == task  # the id itself, '/' and all
    assert record["curves"]["success_rate"] == [0.4, 0.8]  # the rate of the episodes that end in each bin
    assert (record["final_success_rate"], record["final_episodes"], record["final_return"]) == (1.0, 2, 30.0)
    assert records_module.record_path(records, task, "ppo", 1) == path
    assert set(plot.load_runs([runs])) == set(plot.load_runs([records])) == {(task, "ppo")}  # events and record agree
