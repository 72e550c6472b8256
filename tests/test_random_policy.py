"""scripts/random_policy.py: the uniform and zero policies' returns, and the table of them the across-task scores are
normalised by."""

import json
import subprocess
import sys

import pytest

from conftest import REPO, TASKS, write_scores

sys.path.insert(0, str(REPO / "scripts"))
import plot  # noqa: E402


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
    assert "success_rate" not in pendulum and "success rate" not in made.stdout  # a MuJoCo task has no success rule
    tasks = {**TASKS, "InvertedPendulum-v5": (pendulum["return"], 500.0)}
    records = tmp_path / "results"
    for agent, level in (("ppo", 1.0), ("ee_first_exp", 3.0)):
        write_scores(records, ["Hopper-v5", "InvertedPendulum-v5"], agent, level, tasks=tasks)
    rows, _ = plot.across_tasks(plot.load_runs([records]), ["ppo", "ee_first_exp"], "ppo", randoms)
    assert rows[1]["agent"] == "ee_first_exp" and rows[1]["estimate"] == pytest.approx(3.0)


def test_on_a_sparse_task_it_gives_and_stores_the_success_rate_too(tmp_path):
    randoms = tmp_path / "random_returns.json"
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "random_policy.py"), "--env", "ee-rl/SparseHalfCheetah-v5",
                           "--episodes", "2", "--out", str(randoms)], capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    entry = json.loads(randoms.read_text())["ee-rl/SparseHalfCheetah-v5"]  # keyed by the id, as the records' env
    assert (entry["return"], entry["success_rate"], entry["episodes"]) == (0.0, 0.0, 2)  # a random cheetah stays near 0
    assert made.stdout.strip() == "ee-rl/SparseHalfCheetah-v5: uniform policy, 2 episodes: return 0.0 ± 0.0, success rate 0.00"
