"""scripts/random_policy.py: the uniform and zero policies' returns, and the table of them the across-task scores are
normalised by."""

import json
import sys
from importlib.metadata import version

import pytest

from conftest import REPO, TASKS, run_cli, write_scores

sys.path.insert(0, str(REPO / "scripts"))
import plot  # noqa: E402

COMMAND = "python scripts/random_policy.py --env InvertedPendulum-v5 --episodes 5 --seed 0"
STILL = ["--episodes", "5", "--policy", "zero", "--out", "table.json"]


def random_policy(cwd, *flags, env="InvertedPendulum-v5", status=0):
    """Run the script on env as a user would, from cwd; it must end with this exit status."""
    made = run_cli("scripts/random_policy", ["--env", env, *flags], cwd)
    assert made.returncode == status, made.stderr
    return made


@pytest.mark.parametrize("table, flags, message", [
    (None, ["--policy", "zeros"], "--policy must be uniform or zero, got 'zeros'"),
    # With no uniform entry, a zero one would be an entry without the floor plot.py reads from each.
    *[(table, STILL, "--policy zero --out stores standing still beside the uniform policy's entry, and table.json "
       f"has none for InvertedPendulum-v5: store it first with {COMMAND} --out table.json")
      for table in (None, {"Hopper-v5": {}})],
    # The entry's versions are the uniform run's, and would be taken for the zero one's too.
    ({"InvertedPendulum-v5": {"versions": {name: "0" if name == "mujoco" else version(name)
                                           for name in ("gymnasium", "mujoco", "numpy")}}}, STILL,
     "table.json's InvertedPendulum-v5 entry was made with other versions than this run's "
     f"(mujoco {version('mujoco')}): store the uniform policy again first with {COMMAND} --out table.json"),
])
def test_random_policy_refuses_an_unknown_policy_and_standing_still_without_its_uniform_entry(tmp_path, table, flags,
                                                                                                message):
    path = tmp_path / "table.json"
    if table is not None:
        path.write_text(json.dumps(table))
    made = random_policy(tmp_path, *flags, status=2)
    assert made.stderr.splitlines()[-1] == f"random_policy.py: error: {message}"
    assert (json.loads(path.read_text()) == table) if table is not None else not path.exists()  # nothing written


def test_the_zero_policy_is_the_action_0_at_every_step(tmp_path):
    # Given no push, InvertedPendulum falls only as fast as its reset noise tips it (about 22 steps an
    # episode at seed 0); uniform pushes topple it in about 5. A "zero" policy that sampled would not pass.
    def mean_return(policy):
        made = random_policy(tmp_path, "--episodes", "5", "--policy", policy)
        assert f"InvertedPendulum-v5: {policy} policy, 5 episodes: return " in made.stdout
        return float(made.stdout.split("return ")[1].split()[0])

    assert mean_return("zero") > 2 * mean_return("uniform")


def test_random_policy_stores_its_return_where_plot_normalises_by_it(tmp_path):
    randoms = tmp_path / "random_returns.json"
    randoms.write_text(json.dumps({"Hopper-v5": {"return": TASKS["Hopper-v5"][0]}}))  # an earlier entry, kept
    made = random_policy(tmp_path, "--episodes", "5", "--out", str(randoms))
    table = json.loads(randoms.read_text())
    pendulum = table["InvertedPendulum-v5"]
    assert sorted(table) == ["Hopper-v5", "InvertedPendulum-v5"] and pendulum["episodes"] == 5
    assert f"return {pendulum['return']:.1f} ± {pendulum['std']:.1f}" in made.stdout
    assert pendulum["command"].startswith("python scripts/random_policy.py --env InvertedPendulum-v5 --episodes 5")
    assert "success_rate" not in pendulum and "success rate" not in made.stdout  # a MuJoCo task has no success rule
    tasks = {**TASKS, "InvertedPendulum-v5": (pendulum["return"], 500.0)}
    records, envs = tmp_path / "results", ["Hopper-v5", "InvertedPendulum-v5"]
    for agent, level in (("ppo", 1.0), ("ee_first_exp", 3.0)):
        write_scores(records, envs, agent, level, tasks=tasks)
    rows, _ = plot.across_tasks(plot.load_runs([records]), ["ppo", "ee_first_exp"], "ppo",
                                plot.random_returns(randoms, envs), randoms)
    assert rows[1]["agent"] == "ee_first_exp" and rows[1]["estimate"] == pytest.approx(3.0)


def test_the_zero_policy_is_stored_beside_the_uniform_one_and_kept_by_it(tmp_path):
    randoms = tmp_path / "random_returns.json"
    random_policy(tmp_path, "--episodes", "5", "--out", str(randoms))
    uniform = json.loads(randoms.read_text())["InvertedPendulum-v5"]
    made = random_policy(tmp_path, "--episodes", "5", "--policy", "zero", "--out", str(randoms))
    table = json.loads(randoms.read_text())
    assert randoms.read_text() == json.dumps(table, indent=1) + "\n"  # the file's format, as the uniform policy's
    zero = table["InvertedPendulum-v5"].pop("zero")
    assert table["InvertedPendulum-v5"] == uniform  # the uniform fields as they were, versions included
    assert zero == {"return": zero["return"], "std": zero["std"], "episodes": 5,  # no success rule: no success_rate
                    "command": f"{COMMAND} --policy zero --out {randoms}"}
    assert made.stdout.strip() == (f"InvertedPendulum-v5: zero policy, 5 episodes: return {zero['return']:.1f} ± "
                                   f"{zero['std']:.1f}")
    random_policy(tmp_path, "--episodes", "3", "--out", str(randoms))
    pendulum = json.loads(randoms.read_text())["InvertedPendulum-v5"]
    assert pendulum["episodes"] == 3 and pendulum["zero"] == zero  # the uniform policy's again, and standing still kept
    assert plot.random_returns(randoms, ["InvertedPendulum-v5"]) == {"InvertedPendulum-v5": pendulum["return"]}


def test_on_a_sparse_task_it_gives_and_stores_the_success_rate_too(tmp_path):
    randoms = tmp_path / "random_returns.json"
    for policy in ("uniform", "zero"):
        made = random_policy(tmp_path, "--episodes", "2", "--policy", policy, "--out", str(randoms),
                             env="ee-rl/SparseHalfCheetah-v5")
        assert made.stdout.strip() == (f"ee-rl/SparseHalfCheetah-v5: {policy} policy, 2 episodes: return 0.0 ± 0.0, "
                                       "success rate 0.00")
    entry = json.loads(randoms.read_text())["ee-rl/SparseHalfCheetah-v5"]  # keyed by the id, as the records' env
    for figures in (entry, entry["zero"]):  # a random cheetah stays near 0, and a still one at it
        assert (figures["return"], figures["success_rate"], figures["episodes"]) == (0.0, 0.0, 2)
