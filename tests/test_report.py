"""scripts/report.py: docs/results.md from a results store, on synthetic records (no training)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, sweep, write_record

sys.path.insert(0, str(REPO / "scripts"))
import grid_explore  # noqa: E402
import plot  # noqa: E402
import report  # noqa: E402

# Per task: the random policy's return and the std of its episodes' returns (near results/random_returns.json's).
RANDOM = {"Hopper-v5": (18.0, 22.0), "Walker2d-v5": (2.0, 7.0), "HalfCheetah-v5": (-290.0, 80.0),
          "Swimmer-v5": (0.5, 9.0), "Ant-v5": (-64.0, 100.0), "Humanoid-v5": (110.0, 28.0)}
MACHINE = {"commit": "abcdef0123456789" + "0" * 24, "dirty": False, "cpu": "Test CPU A"}


# The exploration grid's tasks: the random policy's figures, and the stand-still policy's on two of them.
SPARSE_RANDOM = {task: {"return": 0.5 * i, "std": 4.0, "episodes": 100, "success_rate": 0.01 * i,
                        **({"zero": {"return": 9.0, "std": 1.5, "episodes": 100, "success_rate": 0.2}} if i else {})}
                 for i, task in enumerate(grid_explore.TASKS)}


@pytest.fixture
def store(tmp_path):
    (tmp_path / "results").mkdir()
    (tmp_path / "random_returns.json").write_text(json.dumps(
        {**{env: {"return": value, "std": std} for env, (value, std) in RANDOM.items()}, **SPARSE_RANDOM}))
    return tmp_path / "results"


def write_cell(store, env, agent, finals, provenance=MACHINE, resumes=()):
    """An agent's 1M-step records on a task, seeds 1, 2, ... ending at these final returns (resumes: each seed's)."""
    for seed, final in enumerate(finals, start=1):
        write_record(store, env, agent, seed, final, steps=report.STEPS, provenance=provenance, resumes=resumes)


def make_doc(store):
    """Runs report.py on the store as a user would; returns its exit, and the document's text where it wrote one."""
    out = store.parent / "docs" / "results.md"
    made = subprocess.run([sys.executable, str(REPO / "scripts" / "report.py"), str(store), "--out", str(out),
                           "--random-returns", str(store.parent / "random_returns.json")],
                          capture_output=True, text=True, timeout=300)
    return made, out.read_text(encoding="utf-8") if out.exists() else ""


def answered(table, claim_id, page):
    """A claim of one of the page's tables (report.SEC_5_2, ...), answered as the page answers it: (answer, its rule
    as the page prints it, evidence)."""
    (claim,) = [claim for claim in table if claim.id == claim_id]
    return report.answered(claim, page)


def claim(doc, letter, issue=13):
    """The text of one of an issue's claims (13: Sec. 5.2's; 14: Figs. 4 and 5's), from its heading to the next."""
    section = doc.split({13: "\n## Claims (paper Sec. 5.2)\n", 14: "\n## Claims of Figs. 4 and 5"}[issue])[1]
    return section.split(f"\n### ({letter})")[1].split("\n### ")[0].split("\n## ")[0]


# Figs. 4 and 5 where the paper is right, on each main task: ee_first_exp > ee_random_exp > ee_no_exp; direct_b1 at
# GASIL's level; direct worse as beta rises but for one pair (beta 16 a little above beta 8); all direct below EE.
FIGS_4_5 = {"ee_first_exp": 1100, "ee_random_exp": 800, "ee_no_exp": 500, "ppo_gasil": 120, "direct_b1": 120,
            "direct_b2": 110, "direct_b4": 100, "direct_b8": 80, "direct_b16": 90}


def write_figs_4_5(store, changes=None):
    """The Figs. 4 and 5 cells on the main tasks, at FIGS_4_5's levels + seeds 1-5's spread of one; changes maps
    (env, agent) to another level, or to a list of final returns (fewer seeds)."""
    for env in report.MAIN_TASKS:
        for agent, level in FIGS_4_5.items():
            change = (changes or {}).get((env, agent), level)
            write_cell(store, env, agent, change if isinstance(change, list) else change + np.arange(1.0, 6.0))


def test_a_complete_fig3_grid_where_ee_clearly_wins_answers_the_claims_by_their_rules(store):
    ends = np.arange(1.0, 6.0)  # seeds 1-5: a spread of one a seed
    for env in report.MAIN_TASKS:  # every EE seed above every baseline seed; ee_first_exp above ee_interval
        for agent, level in [("ppo", 100), ("ppo_rnd", 110), ("ppo_gasil", 120), ("ee_interval", 1000),
                             ("ee_first_exp", 1100)]:
            write_cell(store, env, agent, level + ends)
        write_cell(store, env, "ee_adaptive", 1050 + ends)  # between the paper's two schedules
        write_cell(store, env, "ee_imitate_only", 1100 + ends)  # level with ee_first_exp, seed for seed
    for agent in plot.FIGURES["3"] + ["ee_imitate_only"]:  # Swimmer: all at one level; Ant, Humanoid: near random
        write_cell(store, "Swimmer-v5", agent, 50 + ends)
        for env in ("Ant-v5", "Humanoid-v5"):
            write_cell(store, env, agent, RANDOM[env][0] + ends)
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    assert "- **Fig. 3: the five agents on the six tasks**: 150 of 150 runs, complete." in doc
    assert "- **Fig. 4: the exploration-stage ablations**: 15 of 45 runs;" in doc  # ee_first_exp's
    assert "Answer: **yes**." in claim(doc, "a")
    assert "| Hopper-v5 | ee_interval | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] |" in claim(doc, "a")
    assert "Answer: **yes**." in claim(doc, "b")  # equal levels: Welch's CI +-2.8, within 20% of 52.5
    assert "- Swimmer-v5: margin ±10.5: 20% of |ppo_gasil's mean final return 53.0 - random's 0.5|" in claim(doc, "b")
    assert "  - ee_first_exp - ppo_gasil: mean final return +0.0, Welch 95% CI [" in claim(doc, "b")
    assert "Answer: **yes**." in claim(doc, "c")
    assert "- Ant-v5: fails below 136.0 (random -64.0 + 2 × 100.0)" in claim(doc, "c")
    # (d): ee_first_exp above ee_interval on Hopper, Walker2d and HalfCheetah, equal on Swimmer (0.5), but the
    # exploration-stage drop cannot be seen in 1M steps.
    assert "Answer: **unclear**." in claim(doc, "d") and "ends at or above EE_interval: **yes**" in claim(doc, "d")
    assert "| Swimmer-v5 | ee_first_exp | 0.50 [" in claim(doc, "d")
    figure = store.parent / "docs" / "results" / "fig3"
    assert figure.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    assert "![Fig. 3: the five agents on the six tasks](results/fig3.png)" in doc
    assert figure.with_suffix(".md").read_text(encoding="utf-8") in doc  # plot.py's tables, whole
    assert "| Hopper-v5 | ee_first_exp | 5 | 1103.0 ± 1.6 | 1:1101.0, 2:1102.0, 3:1103.0, 4:1104.0, 5:1105.0 | [" in doc
    assert "| P(improvement over ppo_gasil) | ee_first_exp | 6 × 5 vs 5 |" in doc
    adaptive = doc.split("## Adaptive nu beside the paper's schedules (ours)")[1]
    assert "| P(improvement over ee_first_exp) | ee_adaptive | 3 × 5 vs 5 | 0.00 | [0.00, 0.00] 95% CI" in adaptive
    assert "| P(improvement over ee_interval) | ee_adaptive | 3 × 5 vs 5 | 1.00 | [1.00, 1.00] 95% CI" in adaptive
    assert "| P(improvement over ee_interval) | ee_first_exp |" not in adaptive  # a baseline here, not compared
    assert "| Walker2d-v5 | ee_adaptive | 0.00 [0.00, 0.00] | 1.00 [1.00, 1.00] |" in adaptive
    imitate = doc.split("\n## Imitation from the first step: EE's reward, or its staged start? (ours)\n")[1]
    assert imitate.split("### Against ee_first_exp\n\nAnswer: **")[1].startswith("level: no difference shown**.")
    assert imitate.split("### Against ppo_gasil\n\nAnswer: **")[1].startswith("beats it**.")
    grid = doc.split("\n## Imitation from the first step: EE's reward without its exploration stage (ours)\n")[1]
    row = grid.split("\n| Walker2d-v5 | ee_imitate_only | ")[-1].split("\n")[0]  # P over ee_first_exp, ppo_gasil
    assert row.startswith("0.50 [") and row.endswith("] | 1.00 [1.00, 1.00] |")
    assert "ee_adaptive" not in grid and "explores after" not in grid  # adaptive's own table stays its own
    assert "\n| Hopper-v5 | ee_imitate_only | none logged | none logged |" in doc  # where its policy stands
    assert grid.split("On the other tasks, where each policy stands at 1000k")[1].count(" | ee_imitate_only | ") == 3
    assert "- **Imitation from the first step: EE's reward without its exploration stage (ours)**: 90 of 90 runs" in doc
    assert "- Commits: `abcdef0` (195 runs)\n- Machines (CPU): Test CPU A (195 runs)\n" in doc
    assert "More than one commit" not in doc


def test_a_partial_store_says_what_is_missing_and_claims_are_pending(store):
    write_cell(store, "Hopper-v5", "ppo", [100.0, 110.0, 120.0, 130.0, 140.0])
    write_cell(store, "Hopper-v5", "ee_first_exp", [500.0, 600.0, 700.0],
               provenance={"commit": "1234567" + "f" * 33, "dirty": True, "cpu": "Test CPU B"},
               resumes=[{"step": 233472, "commit": "1234567" + "f" * 33, "dirty": True},
                        {"step": 491520, "commit": "7654321" + "e" * 33, "dirty": False}])  # went on at a 3rd commit
    write_cell(store, "Walker2d-v5", "ppo", [-10.0, -5.0])
    write_record(store, "Walker2d-v5", "ppo", 2, -5.0, steps=report.STEPS, provenance=MACHINE, resumes=None)
    write_record(store, "Hopper-v5", "ee_adaptive", 1, 300.0)  # a 100k-step run: not of a grid
    write_cell(store / "parity", "Hopper-v5", "ppo", [1.0])  # another study's: not read
    (store / "started_over.json").write_text(json.dumps(  # checkpoints lost with a machine: ran again from step 0
        [{"env": "Hopper-v5", "agent": "ppo", "seeds": [1, 2], "lost_at_step": 268288, "commit": "abcdef0" + "1" * 33},
         {"env": "Humanoid-v5", "agent": "ppo_rnd", "seeds": [4], "lost_at_step": 4096, "commit": "1234567"},
         {"env": "Ant-v5", "agent": "ppo", "seeds": [3], "lost_at_step": None, "commit": "1234567"},
         {"env": "Swimmer-v5", "agent": "ppo", "seeds": [2], "lost_at_step": None, "about_step": 650000,
          "noted_in": "8960200" + "0" * 33, "env_backend": "Gymnasium", "commit": "1234567"}]))
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    assert "from the compact records (scripts/records.py) under" in doc
    assert ": 10 of the grids below (seeds 1-5, 1,000,000 steps, episodic reward), and 1 others left out" in doc
    assert "- Commits: `abcdef0` (7 runs), `1234567` (3 runs, 3 from a dirty tree)" in doc
    assert "- Machines (CPU): Test CPU A (7 runs), Test CPU B (3 runs)" in doc
    assert "- More than one commit: the grids are to be run on one commit of the code" in doc
    assert "`7654321` is not in this clone's history" in doc  # a resume's commit is compared as well
    assert ("- Stopped and resumed from their checkpoints: 3 of 10 runs. A resumed run's training state goes on, "
            "but its environments start afresh, so its episodes after the resume are not an uninterrupted run's: "
            "Hopper-v5 ee_first_exp seeds 1 2 3 at step 233,472 (at `1234567`, dirty tree), then 491,520 (at "
            "`7654321`)\n") in doc
    assert "- 1 records were made before scripts/records.py noted resumes: whether those runs were stopped" in doc
    assert ("- Started over from step 0: 5 runs. Each was stopped with its checkpoint on a machine that went away, "
            "and ran again from the start on the next; the first run's steps are lost, and its record, if any, is the "
            "second run's: Hopper-v5 ppo seeds 1 2, the first run stopped at step 268,288 (at `abcdef0`); Humanoid-v5 "
            "ppo_rnd seed 4, the first run stopped at step 4,096 (at `1234567`); Ant-v5 ppo seed 3, the first run "
            "stopped at a step not recorded (at `1234567`); Swimmer-v5 ppo seed 2, the first run stopped at about "
            "step 650,000 on Gymnasium's envs (at `1234567`; the exact step was not kept, the message of commit "
            "`8960200` gives it)\n") in doc
    fig3 = doc.split("- **Fig. 3: the five agents on the six tasks**: ")[1].split("\n- **")[0]
    assert fig3.splitlines() == [
        "10 of 150 runs; missing or short of seeds (agent: seeds present):",
        "  - Hopper-v5: ppo_rnd: none; ppo_gasil: none; ee_interval: none; ee_first_exp: 1 2 3",
        "  - Walker2d-v5: ppo: 1 2; ppo_rnd: none; ppo_gasil: none; ee_interval: none; ee_first_exp: none",
        "  - HalfCheetah-v5: no runs", "  - Swimmer-v5: no runs", "  - Ant-v5: no runs", "  - Humanoid-v5: no runs"]
    assert "- **Adaptive nu beside the paper's schedules (ours)**: 3 of 45 runs;" in doc
    assert "- **Fig. 5: direct mixing, beta 1 to 16**: 0 of 90 runs." in doc
    assert "Answer: **pending (10 of 75 runs)**." in claim(doc, "a")
    assert "| Hopper-v5 | ee_first_exp | 1.00 (no CI: <5 seeds) | no runs | no runs |" in claim(doc, "a")
    assert "Answer: **pending (0 of 15 runs)**." in claim(doc, "b")
    assert "Answer: **pending (0 of 50 runs)**." in claim(doc, "c")
    assert "Answer: **pending (3 of 40 runs)**." in claim(doc, "d")
    for letter, runs in zip("abcd", ["3 of 45", "0 of 30", "0 of 75", "3 of 90"]):
        assert f"Answer: **pending ({runs} runs)**." in claim(doc, letter, issue=14)
    assert "- Hopper-v5: ppo_gasil has 0 seeds, too few for Welch's interval" in claim(doc, "b", issue=14)
    assert "| Hopper-v5 | ee_first_exp | no runs | no runs |\n| Hopper-v5 | ee_random_exp | — | no runs |" \
        in claim(doc, "a", issue=14)
    adaptive = doc.split("\n## Adaptive nu: does it match the paper's schedules")[1].split("\n## ")[0]
    assert "### Against ee_first_exp\n\nAnswer: **pending (3 of 30 runs)**." in adaptive
    assert "### Against ee_interval\n\nAnswer: **pending (0 of 30 runs)**." in adaptive
    assert doc.split("## Fig. 5: direct mixing, beta 1 to 16\n\n")[1].startswith("No runs yet.")
    # No runs of ppo_gasil, the reference: no aggregate, and said why.
    assert "Across tasks: none; the aggregate needs two or more tasks with runs of ppo_gasil to normalise by, " \
           "and it has 0" in doc
    assert "| Hopper-v5 | ee_first_exp | 3 | 600.0 ± 100.0 | 1:500.0, 2:600.0, 3:700.0 |" in doc


@pytest.mark.parametrize("gasil_on_halfcheetah, kept", [(-100.0, True), (-300.0, False)])
def test_the_aggregate_is_normalised_by_ppo_gasil_so_ppo_below_random_loses_no_task(store, gasil_on_halfcheetah, kept):
    # Episodic HalfCheetah as measured: ppo ends below the random policy's -290, which gives the task no scale.
    ends = np.arange(1.0, 6.0)
    for env in report.MAIN_TASKS:
        levels = {"ppo": -400 if env == "HalfCheetah-v5" else 100, "ppo_rnd": 110,
                  "ppo_gasil": gasil_on_halfcheetah if env == "HalfCheetah-v5" else 120, "ee_first_exp": 1100}
        for agent, level in levels.items():
            write_cell(store, env, agent, level + ends)
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    fig3 = doc.split("## Fig. 3: the five agents on the six tasks")[1].split("\n## ")[0]
    assert "/ (ppo_gasil's mean final return - random) per task" in fig3 and "1 is ppo_gasil's mean." in fig3
    tasks = 3 if kept else 2
    assert f"| IQM of normalised score | ppo_gasil | {tasks} × 5 | 1.00 |" in fig3
    assert ("Left out: HalfCheetah-v5 (ppo_gasil's mean final return is not above the random policy's" in fig3) != kept


@pytest.mark.parametrize("gain, estimate", [(0.0, "0.50"), (1000.0, "1.00")])
def test_ee_at_1m_is_set_beside_gasil_after_the_same_700k_steps_of_imitation(store, gain, estimate):
    # ppo_gasil's return climbs 100 a 100k-step bin; ee_first_exp's is the same curve 300k later, plus gain: with
    # no gain its exploration stage was only a delay (P = 0.5), with one it bought more than its steps.
    # ee_imitate_only imitates from its first step: GASIL's curve plus the gain, read at 700k as GASIL is.
    for agent, shift in [("ppo_gasil", 0), ("ee_first_exp", 3), ("ee_no_exp", 3), ("ee_random_exp", 3),
                         ("direct_b1", 0), ("ee_imitate_only", 0)]:
        write_cell(store, "Hopper-v5", agent, np.zeros(5))
        for seed in report.SEEDS:
            path = store / "Hopper-v5" / agent / f"seed{seed}.json"
            record = json.loads(path.read_text())
            returns = [100.0 * (i - shift) + seed + (gain if agent not in ("ppo_gasil", "direct_b1") else 0.0)
                       for i in range(10)]
            record["curves"].update(episodic_return=returns, buffer_return_max=[r + 500.0 for r in returns],
                                    entropy=[None if agent == "ee_random_exp" and i < 3 else i + shift + seed / 10
                                             for i in range(10)])  # random actions while exploring: no updates
            path.write_text(json.dumps(record))
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    section = doc.split("## The same time in imitation: EE at 1M beside ppo_gasil at 700k")[1].split("\n## ")[0]
    assert "| task | agent | buffer's best at 300k | return after 700k steps of imitation (ppo_gasil and " \
           "ee_imitate_only: at 700k; staged EE: at 1000k) | P(> ppo_gasil at 700k) |" in section
    # The bins ending at 300k (index 2), at 700k (index 6) and at 1M (index 9); seeds 1-5 add 1-5 (std 1.6).
    assert (f"| Hopper-v5 | ppo_gasil | 703.0 ± 1.6 | 603.0 ± 1.6 | — |\n"
            f"| Hopper-v5 | ee_imitate_only | {703.0 + gain:.1f} ± 1.6 | {603.0 + gain:.1f} ± 1.6 | {estimate} [") in section
    assert (f"| Hopper-v5 | ee_first_exp | {403.0 + gain:.1f} ± 1.6 | {603.0 + gain:.1f} ± 1.6 | {estimate} [") in section
    assert f"| Hopper-v5 | ee_no_exp | {403.0 + gain:.1f} ± 1.6 | {603.0 + gain:.1f} ± 1.6 | {estimate} [" in section
    assert "| Walker2d-v5 |" not in section.split("Where each policy stands")[0]  # no runs there: no rows
    assert ("| task | agent | entropy at 300k | at 1000k | buffer's best at 300k | at 1000k | steps an episode, "
            "last 10% |") in section  # the bins ending at 300k and 1M; 100k steps over write_record's 40 episodes
    ee_buffer = f"{403.0 + gain:.1f} ± 1.6 | {1103.0 + gain:.1f} ± 1.6 | 2500 ± 0 |"
    assert ("| Hopper-v5 | ppo_gasil | 2.30 ± 0.16 | 9.30 ± 0.16 | 703.0 ± 1.6 | 1403.0 ± 1.6 | 2500 ± 0 |\n"
            f"| Hopper-v5 | ee_first_exp | 5.30 ± 0.16 | 12.30 ± 0.16 | {ee_buffer}\n"
            f"| Hopper-v5 | ee_no_exp | 5.30 ± 0.16 | 12.30 ± 0.16 | {ee_buffer}\n"
            f"| Hopper-v5 | ee_random_exp | none logged | 12.30 ± 0.16 | {ee_buffer}\n"
            "| Hopper-v5 | direct_b1 | 2.30 ± 0.16 | 9.30 ± 0.16 | 703.0 ± 1.6 | 1403.0 ± 1.6 | 2500 ± 0 |\n") in section


def test_the_same_imitation_time_comes_from_the_runs_explore_steps_and_mixed_stages_stop_with_a_clear_error(store):
    write_cell(store, "Hopper-v5", "ppo_gasil", np.zeros(5))
    write_cell(store, "Hopper-v5", "ee_first_exp", np.zeros(5))
    for seed in report.SEEDS:
        path = store / "Hopper-v5" / "ee_first_exp" / f"seed{seed}.json"
        record = json.loads(path.read_text())
        record["flags"]["explore_steps"] = 200_000 if seed < 5 else 400_000
        path.write_text(json.dumps(record))
    made, _ = make_doc(store)
    assert made.returncode == 1 and made.stderr.strip().splitlines()[-1] == (
        "error: the staged EE runs on the main tasks explore for different numbers of steps (200000, 400000); "
        "the same-imitation-time table needs one")
    record["flags"]["explore_steps"] = 200_000  # seed 5 now explores as long as the others
    path.write_text(json.dumps(record))
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    assert "## The same time in imitation: EE at 1M beside ppo_gasil at 800k" in doc
    assert "| task | agent | buffer's best at 200k | return after 800k steps of imitation (ppo_gasil and " \
           "ee_imitate_only: at 800k;" in doc
    assert "| task | agent | entropy at 200k | at 1000k | buffer's best at 200k | at 1000k |" in doc


def test_each_agents_mean_action_is_set_beside_its_training_return_and_compared_with_gasils(store):
    # Training returns put ee_first_exp below ppo_gasil; its mean action is above every GASIL seed's. ppo's records
    # were made before the scripts evaluated (no eval_return); Swimmer has no ppo_gasil to compare with.
    evaluations = {"ppo_gasil": 1000.0, "ee_first_exp": 3000.0}
    for agent, final in [("ppo_gasil", 900.0), ("ee_first_exp", 800.0), ("ppo", 300.0)]:
        write_cell(store, "Hopper-v5", agent, final + np.arange(1.0, 6.0))
        for seed in report.SEEDS[:4 if agent == "ee_first_exp" else 5]:  # ee_first_exp's seed 5: not evaluated
            path = store / "Hopper-v5" / agent / f"seed{seed}.json"
            record = json.loads(path.read_text())
            if agent in evaluations:
                record.update(eval_return=evaluations[agent] + 10.0 * seed, eval_episodes=10)
            path.write_text(json.dumps(record))
    write_cell(store, "Swimmer-v5", "ee_interval", np.zeros(5))
    for seed in report.SEEDS:
        path = store / "Swimmer-v5" / "ee_interval" / f"seed{seed}.json"
        path.write_text(json.dumps({**json.loads(path.read_text()), "eval_return": 50.0, "eval_episodes": 10}))
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    section = doc.split("## The final policy's mean action: deterministic evaluation")[1].split("\n## ")[0]
    assert "| task | agent | seeds evaluated | final return (training) | evaluation (mean action) | " \
           "P(> ppo_gasil), evaluation |" in section
    # Seeds 1-5 add 1-5 to a final (std 1.6) and 10-50 to an evaluation (std 15.8); ee_first_exp's four: 1-4 and
    # 10-40 (std 1.3 and 12.9), too few seeds for a CI.
    assert ("| Hopper-v5 | ppo | 0 | — | not evaluated | — |\n"
            "| Hopper-v5 | ppo_gasil | 5 | 903.0 ± 1.6 | 1030.0 ± 15.8 | — |\n"
            "| Hopper-v5 | ee_first_exp | 4 | 802.5 ± 1.3 | 3025.0 ± 12.9 | 1.00 (no CI: <5 seeds) |\n"
            "| Swimmer-v5 | ee_interval | 5 | 0.0 ± 0.0 | 50.0 ± 0.0 | no evaluated runs of ppo_gasil |\n") in section
    assert "Walker2d-v5" not in section  # no runs there: no rows


def test_claim_c_shows_how_each_agent_fails_where_its_policy_stands_at_1m(store):
    # Seed k: entropy k - 3 at 1M, the buffer's best 10 k (ppo_gasil only), 100k steps over 100 k episodes.
    for agent in ("ppo", "ppo_gasil"):
        write_cell(store, "Ant-v5", agent, np.full(5, -300.0))
        for seed in report.SEEDS:
            path = store / "Ant-v5" / agent / f"seed{seed}.json"
            record = json.loads(path.read_text())
            record["curves"]["entropy"] = [5.0] * 9 + [seed - 3.0]
            if agent == "ppo_gasil":
                record["curves"]["buffer_return_max"] = [0.0] * 9 + [10.0 * seed]
            record["final_episodes"] = 100 * seed
            path.write_text(json.dumps(record))
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    lengths = np.array([1000.0 / seed for seed in report.SEEDS])
    assert (f"| task | agent | entropy at 1000k | buffer's best at 1000k | steps an episode, last 10% |\n"
            f"|---|---|---|---|---|\n"
            f"| Ant-v5 | ppo | 0.00 ± 1.58 | none logged | {lengths.mean():.0f} ± {lengths.std(ddof=1):.0f} |\n"
            f"| Ant-v5 | ppo_gasil | 0.00 ± 1.58 | 30.0 ± 15.8 | {lengths.mean():.0f} ± {lengths.std(ddof=1):.0f} |\n"
            ) in claim(doc, "c")
    assert "| Humanoid-v5 |" not in claim(doc, "c")  # no runs there: no rows


def claim_a_store(store, gasil_on_walker):
    """Claim (a)'s cells on the main tasks, seeds 1-5 a spread of one: both EE agents above ppo and ppo_rnd, and
    ppo_gasil at 120 but on Walker2d, where it is at gasil_on_walker; the records, loaded."""
    for env in report.MAIN_TASKS:
        for agent, level in [("ppo", 100), ("ppo_rnd", 110), ("ee_interval", 1000), ("ee_first_exp", 1100)]:
            write_cell(store, env, agent, level + np.arange(1.0, 6.0))
        write_cell(store, env, "ppo_gasil", (gasil_on_walker if env == "Walker2d-v5" else 120) + np.arange(1.0, 6.0))
    return report.load_records(store)[0]


@pytest.mark.parametrize("gasil_on_walker, answer", [
    (120.0, "yes"),  # every EE seed above every baseline seed
    (2000.0, "no"),  # GASIL above both EE agents on Walker2d: P(EE > GASIL) = 0
    (1000.0, "unclear"),  # GASIL level with ee_interval on Walker2d: P(ee_interval > GASIL) = 0.5
])
def test_claim_a_is_yes_no_or_unclear_by_its_rule(store, gasil_on_walker, answer):
    records = claim_a_store(store, gasil_on_walker)
    assert answered(report.SEC_5_2, "a", report.Page(records))[0] == answer


def test_a_complete_figs_4_5_store_where_the_paper_is_right_answers_yes_to_issue_14s_claims(store):
    write_figs_4_5(store)
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    assert "- **Fig. 4: the exploration-stage ablations**: 45 of 45 runs, complete." in doc
    assert "- **Fig. 5: direct mixing, beta 1 to 16**: 90 of 90 runs, complete." in doc
    assert doc.index("\n## Claims (paper Sec. 5.2)") < doc.index("\n## Claims of Figs. 4 and 5") \
        < doc.index("\n## Fig. 3: ")
    for letter in "abcd":
        assert "Answer: **yes**." in claim(doc, letter, issue=14), claim(doc, letter, issue=14)
    assert "| Walker2d-v5 | ee_first_exp | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] |" in claim(doc, "a", issue=14)
    assert "| Walker2d-v5 | ee_random_exp | — | 1.00 [1.00, 1.00] |" in claim(doc, "a", issue=14)
    assert "- HalfCheetah-v5: margin ±82.6: 20% of |ppo_gasil's mean final return 123.0 - random's -290.0|" \
        in claim(doc, "b", issue=14)
    assert "- Hopper-v5: mean final return direct_b1 123.0; direct_b2 113.0; direct_b4 103.0; direct_b8 83.0; " \
           "direct_b16 93.0; pairs of betas with the larger beta's mean above: 1 of 10" in claim(doc, "c", issue=14)
    assert "| Hopper-v5 | ee_first_exp | " + " | ".join(["1.00 [1.00, 1.00]"] * 5) + " |" in claim(doc, "d", issue=14)
    assert "Answer: **pending (30 of 75 runs)**." in claim(doc, "a")  # Sec. 5.2 claim (a): only ee_first_exp, ppo_gasil in


@pytest.mark.parametrize("changes, answers", [
    ({("Hopper-v5", "ee_no_exp"): 900}, "no yes yes yes"),  # no exp beats random exp on one task
    ({("Walker2d-v5", "ee_random_exp"): 1100}, "unclear yes yes yes"),  # random exp level with EE_first_exp
    ({("Hopper-v5", "direct_b1"): 300}, "yes no yes yes"),  # beta 1 far above GASIL on one task
    ({("Hopper-v5", "direct_b1"): 60}, "yes no no yes"),  # ... or far below, and below beta 16
    ({("HalfCheetah-v5", "direct_b2"): 95}, "yes yes unclear yes"),  # two pairs out of order: b2 below b4 and b16
    ({("Walker2d-v5", "direct_b16"): 1200}, "yes yes no no"),  # beta 16 above beta 1 and above EE_first_exp
    ({("Walker2d-v5", "direct_b4"): 1100}, "yes yes unclear unclear"),  # beta 4 level with EE_first_exp
])
def test_issue_14s_claims_are_yes_no_or_unclear_by_their_rules(store, changes, answers):
    write_figs_4_5(store, changes)
    records, _ = report.load_records(store)
    page = report.Page(records, {env: RANDOM[env][0] for env in RANDOM})
    got = [answered(report.FIGS_4_5, claim_id, page) for claim_id in "abcd"]
    assert [answer for answer, _, _ in got] == answers.split()


def test_issue_14s_claims_are_pending_until_their_own_cells_are_in(store):
    write_figs_4_5(store, {("Hopper-v5", "ee_no_exp"): [], ("HalfCheetah-v5", "direct_b16"): [90.0, 91.0, 92.0]})
    records, _ = report.load_records(store)
    page = report.Page(records, {env: RANDOM[env][0] for env in RANDOM})
    assert answered(report.FIGS_4_5, "a", page)[0] == "pending (40 of 45 runs)"
    assert answered(report.FIGS_4_5, "b", page)[0] == "yes"  # its cells are in
    answer, _, evidence = answered(report.FIGS_4_5, "c", page)
    assert answer == "pending (73 of 75 runs)"
    assert "| HalfCheetah-v5 | direct_b1 | 1.00 (no CI: <5 seeds) |" in evidence
    assert "- HalfCheetah-v5: mean final return direct_b1 123.0; direct_b2 113.0; direct_b4 103.0; direct_b8 83.0; " \
           "direct_b16 91.0; pairs of betas with the larger beta's mean above: 1 of 10" in evidence
    assert answered(report.FIGS_4_5, "d", page)[0] == "pending (88 of 90 runs)"


@pytest.mark.parametrize("adaptive, answer", [
    ([1100.0] * 3, "beats it"),
    ([300.0] * 3, "falls short of it"),
    ([1100.0, 300.0, 500.0], "level: no difference shown"),  # above on one task, below on one, level on one
])
def test_issue_15s_question_is_answered_over_the_three_tasks_by_its_rule(store, adaptive, answer):
    for env, level in zip(report.MAIN_TASKS, adaptive):
        write_cell(store, env, "ee_adaptive", level + np.arange(1.0, 6.0))
        write_cell(store, env, "ee_first_exp", 500 + np.arange(1.0, 6.0))
    records, _ = report.load_records(store)
    got, _, evidence = answered(report.ADAPTIVE, "ee_first_exp", report.Page(records))
    assert got == answer
    assert evidence[0].startswith("- P(ee_adaptive > ee_first_exp) over the three tasks: ")
    assert evidence[0].endswith(" (3 tasks × 5 vs 5 seeds)")
    assert answered(report.ADAPTIVE, "ee_interval", report.Page(records))[0] == "pending (15 of 30 runs)"
    del records[("HalfCheetah-v5", "ee_adaptive", 5)]
    answer, _, evidence = answered(report.ADAPTIVE, "ee_first_exp", report.Page(records))
    assert (answer, evidence) == ("pending (29 of 30 runs)", [])


def test_the_page_shows_one_interval_for_adaptives_probability_of_improvement(store):
    # Overlapping seeds on each task, so that the interval depends on which seeds the bootstrap draws.
    finals = np.random.default_rng(0).normal(500.0, 100.0, size=(3, 3, 5))
    for env, task_finals in zip(report.MAIN_TASKS, finals):
        for agent, agent_finals in zip(["ee_adaptive", "ee_first_exp", "ppo_gasil"], task_finals):
            write_cell(store, env, agent, agent_finals + (1000.0 if agent == "ppo_gasil" else 0.0))
    made, doc = make_doc(store)
    assert made.returncode == 0, made.stderr
    answer = doc.split("- P(ee_adaptive > ee_first_exp) over the three tasks: ")[1].split(" (3 tasks")[0]
    aggregate = doc.split("| P(improvement over ee_first_exp) | ee_adaptive | 3 × 5 vs 5 | ")[1].split(" 95% CI")[0]
    assert answer == aggregate.replace(" | ", " ") and "[0." in answer


def test_each_adaptive_seed_says_whether_it_explored_again_late_and_where_it_ended(store):
    write_cell(store, "Hopper-v5", "ee_first_exp", [418.0] * 5)  # 400 above Hopper's random 18: the scale
    stages = {1: [1, 1, 0, 0, 0, 0, 0, 0, 0, 0], 2: [1, 1, 0, 0, 0, 0, 0, 0, 1, 0], 3: [1, 0, 0, 0, 0, 0, 1, 1, 0, 0]}
    for seed, nu in stages.items():  # seed 2 explores again after 800k; seed 3 explores again, before it
        write_record(store, "Hopper-v5", "ee_adaptive", seed, {1: 818.0, 2: 218.0, 3: 418.0}[seed], nu=nu,
                     steps=report.STEPS)
    records, _ = report.load_records(store)
    lines = report.late_exploration(records, {env: value for env, (value, _) in RANDOM.items()})
    assert "| task | seed | steps exploring | explores after 800k | final | on ee_first_exp's scale |" in lines
    assert "| Hopper-v5 | 1 | 20% | no | 818.0 | 2.00 |" in lines
    assert "| Hopper-v5 | 2 | 30% | yes | 218.0 | 0.50 |" in lines
    assert "| Hopper-v5 | 3 | 30% | no | 418.0 | 1.00 |" in lines
    assert lines[-2:] == ["- Seeds that explore after 800k: 1, mean score 0.50",
                          "- Seeds that do not explore after 800k: 2, mean score 1.50"]


@pytest.mark.parametrize("bad, message", [("no store", "error: no such folder: "),
                                          ("empty record", "seed1.json is not a record of scripts/records.py"),
                                          ("started over without its step", "started_over.json is not a list of "
                                           "{env, agent, seeds, lost_at_step, commit} (KeyError: 'lost_at_step')")])
def test_bad_input_is_a_one_line_error(store, bad, message):
    if bad == "no store":
        store.rmdir()
    elif bad.startswith("started over"):
        (store / "started_over.json").write_text(json.dumps(
            [{"env": "Ant-v5", "agent": "ppo", "seeds": [1], "commit": "abcdef0"}]))
    else:
        (store / "Hopper-v5" / "ppo").mkdir(parents=True)
        (store / "Hopper-v5" / "ppo" / "seed1.json").write_text("{}")
    made, doc = make_doc(store)
    assert made.returncode == 1 and message in made.stderr and len(made.stderr.splitlines()) == 1 and not doc


def test_the_campaign_plan_runs_each_cell_of_the_grids_once_in_its_order(tmp_path):
    dry_run = sweep("--plan", str(REPO / "scripts" / "campaign.plan"), "--seeds", "1 2 3 4 5", "--seeds-per-process",
                    "5", "--out", str(tmp_path), "--dry-run")
    assert dry_run.returncode == 0, dry_run.stderr
    planned = [(line.split(" --env ")[1].split()[0], line.split(" --exp-name ")[1].split()[0])
               for line in dry_run.stdout.splitlines()]
    cells = {(env, agent) for grid in report.GRIDS.values() for env in grid.tasks for agent in grid.agents}
    assert len(planned) == len(set(planned)) and set(planned) == cells
    assert planned[:3] == [("Hopper-v5", "ppo"), ("Hopper-v5", "ppo_rnd"), ("Hopper-v5", "ppo_gasil")]
    assert all("--seed 1 --num-seeds 5" in line for line in dry_run.stdout.splitlines())


def test_records_of_several_commits_say_what_changed_in_the_agent_code_between_them(tmp_path):
    def commit(files: dict[str, str]) -> str:
        for name, text in files.items():
            (tmp_path / name).write_text(text)
        subprocess.run(["git", "-C", str(tmp_path), "add", "-A"], check=True)
        subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c"],
                       check=True)
        return subprocess.run(["git", "-C", str(tmp_path), "rev-parse", "--short=7", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()

    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    first = commit({"ppo.py": "a\n", "ee_ppo.py": "b\n", "README.md": "x\n"})
    docs_only = commit({"README.md": "y\n"})
    agent_change = commit({"ee_ppo.py": "b\nc\n"})
    said = report.agent_changes([first, docs_only, agent_change, "1234567"], repo=tmp_path)
    assert f"From `{first}` to `{docs_only}` the agent scripts and wrappers.py are the same." in said
    assert f"From `{first}` to `{agent_change}` the agent scripts and wrappers.py change in: ee_ppo.py (+1 -0)" in said
    assert "`1234567` is not in this clone's history" in said


# ======== The 3M-step grid (results/3m, its own page) ===================================================
LATER_STAGES = [(1_000_000, 1_250_000), (2_000_000, 2_250_000)]  # ee_interval's, at ee_ppo.py's defaults
# ee_interval's nu over its 3M steps' 300 bins: 1 in each exploration stage, as NuSchedule logs it
INTERVAL_NU = [float(any(start < end <= stop for start, stop in [(0, 250_000), *LATER_STAGES]))
               for end in 10_000 * np.arange(1, 301)]


def curve_3m(level: float, seed: int, spans: dict | None = None) -> list[float]:
    """A 3M-step record's curve in records.py's 10k-step bins: level + seed (a spread of one a seed), and
    value + seed in the bins of each (start, end] of spans."""
    ends, curve = 10_000 * np.arange(1, 301), np.full(300, level + seed, dtype=float)
    for (start, end), value in (spans or {}).items():
        curve[(ends > start) & (ends <= end)] = value + seed
    return curve.tolist()


def write_cell_3m(store, env, agent, level, spans=None, seeds=report.SEEDS):
    """An agent's 3M-step records on a task in the 3M grid's store, ending at level + seed (ee_interval's with its
    nu)."""
    for seed in seeds:
        write_record(store / report.STORE_3M, env, agent, seed, level + seed, steps=report.STEPS_3M,
                     provenance=MACHINE, curve=curve_3m(level, seed, spans),
                     nu=INTERVAL_NU if agent == "ee_interval" else None)


def records_3m(store):
    return report.load_records(store / report.STORE_3M, report.GRIDS_3M, report.STEPS_3M)[0]


def page(doc_path):
    return doc_path.read_text(encoding="utf-8") if doc_path.exists() else ""


def question(doc, heading):
    """The text of the 3M page's question whose heading starts so, from its heading to the next."""
    return doc.split(f"\n### {heading}")[1].split("\n### ")[0].split("\n## ")[0]


AGAINST_GASIL = "4. The 1M finding at 3M steps: ee_imitate_only against ppo_gasil"


DOWN = 250.0  # the return while exploring: a quarter of the level, 1000


@pytest.mark.parametrize("case, answer, hopper", [
    ("every seed drops in each later stage and climbs after it", "yes", "5 of 5"),
    ("Walker2d's seeds stay down after the last stage", "no", "5 of 5"),
    ("Hopper's seeds drop only in each stage's first 200k, back up in its last 50k", "no", "0 of 5"),
    ("Hopper's seeds 4 and 5 do not drop", "unclear", "3 of 5"),
    ("HalfCheetah's seed 5 is not in", "pending (14 of 15 runs)", "5 of 5"),
])
def test_question_1_counts_the_seeds_that_drop_in_the_later_stages_and_climb_after_them(store, case, answer, hopper):
    stages = {stage: DOWN for stage in [(0, 250_000), *LATER_STAGES]}
    for env in report.MAIN_TASKS:
        spans = stages
        if case.startswith("Walker2d") and env == "Walker2d-v5":
            spans = {**stages, (2_000_000, 3_000_000): DOWN}
        if case.startswith("Hopper's seeds drop only") and env == "Hopper-v5":
            spans = {(start, end - 50_000): DOWN for start, end in LATER_STAGES}
        seeds = report.SEEDS[:4] if case.startswith("HalfCheetah") and env == "HalfCheetah-v5" else report.SEEDS
        write_cell_3m(store, env, "ee_interval", 1000.0, spans, seeds)
    if case.startswith("Hopper's seeds 4"):
        write_cell_3m(store, "Hopper-v5", "ee_interval", 1000.0, seeds=[4, 5])
    write_cell_3m(store, "Swimmer-v5", "ee_interval", 50.0)  # never drops: shown, not in the answer
    got, rule, evidence = answered(report.QUESTIONS_3M, "1", report.Page(records_3m(store)))
    assert got == answer
    assert "the 50k steps before the stage starts" in rule and "at least 4 of its 5 seeds" in rule
    assert any(line.startswith(f"- Hopper-v5: {hopper} seeds drop and climb in every later stage (1M-1.25M: ")
               for line in evidence)
    assert evidence[3].endswith("**does not show it** (not in the answer)")  # Swimmer, after the three tasks
    # Seed 1 on Hopper: 1001 before the stage, 251 over its last 50k (1001 where it drops only early), 1001 after.
    late, shown = ("1001.0", "no | no") if case.startswith("Hopper's seeds drop only") else ("251.0", "yes | yes")
    assert f"| Hopper-v5 | 1 | 1M-1.25M | 1001.0 | {late} | 1001.0 | {shown} |" in evidence


@pytest.mark.parametrize("interval_on_walker, answer", [
    (1000.0, "yes"),  # ee_first_exp (1100) above every ee_interval seed
    (1200.0, "no"),  # ee_interval above every ee_first_exp seed on Walker2d
    (1101.0, "unclear"),  # one above, seed for seed: P = 0.32, its CI across 0.5
])
def test_question_2_is_the_1m_rule_of_claim_d_on_the_three_tasks_with_swimmer_shown_not_counted(
        store, interval_on_walker, answer):
    for env in report.MAIN_TASKS:
        write_cell_3m(store, env, "ee_first_exp", 1100.0)
        write_cell_3m(store, env, "ee_interval", interval_on_walker if env == "Walker2d-v5" else 1000.0)
    write_cell_3m(store, "Swimmer-v5", "ee_first_exp", 10.0)  # far below ee_interval: not counted
    write_cell_3m(store, "Swimmer-v5", "ee_interval", 50.0)
    got, _, evidence = answered(report.QUESTIONS_3M, "2", report.Page(records_3m(store)))
    assert got == answer
    assert evidence[0].startswith("- P(ee_first_exp > ee_interval) over the three tasks: ")
    assert "| Swimmer-v5 | ee_first_exp | 0.00 [0.00, 0.00] |" in evidence


@pytest.mark.parametrize("gasil_on_cheetah, answer", [(1200.0, "yes"), (3000.0, "no")])
def test_question_3_is_claim_a_against_ppo_and_gasil_without_ppo_rnd(store, gasil_on_cheetah, answer):
    for env in report.MAIN_TASKS:
        for agent, level in [("ppo", 100.0), ("ppo_gasil", gasil_on_cheetah if env == "HalfCheetah-v5" else 1200.0),
                             ("ee_interval", 2000.0), ("ee_first_exp", 2100.0)]:
            write_cell_3m(store, env, agent, level)
    got, rule, table = answered(report.QUESTIONS_3M, "3", report.Page(records_3m(store)))
    assert got == answer  # not pending: this grid has no ppo_rnd
    assert "over each of ppo and ppo_gasil has a 95% CI above 0.5" in rule
    assert table[0] == "| task | agent | P(> ppo) | P(> ppo_gasil) |"


@pytest.mark.parametrize("at_1m, at_3m, answer", [
    (2000.0, 2000.0, "holds"),  # above ee_first_exp (1000) at 1M and at 3M, as in the 1M grid
    (2000.0, 500.0, "changes"),  # above it at 1M, below at 3M
])
def test_question_4_sets_the_3m_answer_beside_the_1m_grids_and_reads_1m_over_900k_to_1m(store, at_1m, at_3m, answer):
    for env in report.MAIN_TASKS:
        write_cell(store, env, "ee_imitate_only", 2000.0 + np.arange(1.0, 6.0))  # the 1M grid: beats ee_first_exp
        write_cell(store, env, "ee_first_exp", 1000.0 + np.arange(1.0, 6.0))
        write_cell_3m(store, env, "ee_first_exp", 1000.0)
        # Low but in the 100k steps before 1M, so that only those bins make its answer at 1M.
        write_cell_3m(store, env, "ee_imitate_only", at_3m, {(0, 900_000): 0.0, (900_000, 1_000_000): at_1m,
                                                             (1_000_000, 2_700_000): 0.0})
    one_m = report.load_records(store)[0]
    def question_4(baseline, records_1m):
        page = report.Page(records_3m(store), records_1m=records_1m, page_1m="results.md")
        return answered(report.QUESTIONS_3M, f"4 {baseline}", page)

    got, rule, evidence = question_4("ee_first_exp", one_m)
    assert got == answer
    assert "2/3 of its start" in rule
    assert evidence[0].startswith(f"- At 3M steps (final returns): **{'beats it' if at_3m > 1000 else 'falls short of it'}**")
    assert evidence[1].startswith("- At 1M within these runs (each seed's bins over 900,000-1,000,000): **beats it**")
    assert evidence[2].startswith("- The 1M grid ([results.md](results.md#imitation-from-the-first-step-ees-reward-or-"
                                  "its-staged-start-ours), its final returns): **beats it**")
    assert question_4("ee_first_exp", {})[0] == "pending (the 1M grid: 0 of 30 runs)"
    assert question_4("ppo_gasil", one_m)[0] == "pending (15 of 30 runs)"


def test_with_no_3m_records_the_3m_page_says_0_of_75_and_every_answer_pending_with_its_rule(store):
    write_cell(store, "Hopper-v5", "ppo", [100.0] * 5)
    made, _ = make_doc(store)
    assert made.returncode == 0, made.stderr
    doc = page(store.parent / "docs" / "results_3m.md")
    assert "- **Fig. 3 at 3M steps on Hopper, Walker2d and HalfCheetah**: 0 of 75 runs.\n" in doc
    assert "- **Fig. 3 at 3M steps on Swimmer (run last, if the machine has the time)**: 0 of 25 runs.\n" in doc
    assert ": 0 of the grid below (seeds 1-5, 3,000,000 steps, episodic reward;" in doc and "- No records yet." in doc
    for heading, runs, rule in [("1. ", 15, "for each seed of ee_interval"), ("2. ", 30, "the 1M rule of claim (d)'s"),
                                ("3. ", 60, "the 1M rule of claim (a)"), ("4. ", 30, "the 1M question's rule"),
                                (AGAINST_GASIL, 30, "the 1M question's rule")]:
        text = question(doc, heading)
        assert f"Answer: **pending (0 of {runs} runs)**." in text and f"Rule: {rule}" in text, text
    assert doc.endswith("## Fig. 3 at 3M steps: the five agents, both schedules' exploration stages shaded\n\n"
                        "No runs yet.\n")
    assert all("3M steps" in line for line in doc.splitlines() if line.startswith("#"))
    assert "No runs of ee_interval yet." in question(doc, "1. ")
    assert not (store.parent / "docs" / "results" / "fig3_3m.png").exists()


def test_the_3m_records_stay_on_their_own_page_and_the_1m_records_on_theirs(store):
    for env in report.MAIN_TASKS:
        for agent, level in [("ppo", 100.0), ("ppo_gasil", 1200.0), ("ee_interval", 2000.0), ("ee_first_exp", 2100.0),
                             ("ee_imitate_only", 2200.0)]:
            write_cell(store, env, agent, level + np.arange(1.0, 6.0))  # the 1M grid's
    made, _ = make_doc(store)
    assert made.returncode == 0, made.stderr
    alone = page(store.parent / "docs" / "results.md")
    stages = {stage: DOWN for stage in [(0, 250_000), *LATER_STAGES]}
    for env in report.MAIN_TASKS:
        for agent, level in [("ppo", 10.0), ("ppo_gasil", 1200.0), ("ee_interval", 3000.0), ("ee_first_exp", 3100.0),
                             ("ee_imitate_only", 30.0)]:
            interval = agent == "ee_interval"
            write_cell_3m(store, env, agent, level, stages if interval else None)
    # A 3M run in the 1M store, and a 1M run in the 3M store, each of a cell of the other's grid: both left out.
    write_record(store, "Swimmer-v5", "ppo", 1, 1.0, steps=report.STEPS_3M)
    write_record(store / report.STORE_3M, "Swimmer-v5", "ppo", 1, 1.0, steps=report.STEPS)
    made, _ = make_doc(store)
    assert made.returncode == 0, made.stderr
    assert page(store.parent / "docs" / "results.md") == alone.replace("and 0 others left out", "and 1 others left out")
    assert "[results_3m.md](results_3m.md)" in alone
    doc = page(store.parent / "docs" / "results_3m.md")
    assert ": 75 of the grid below (seeds 1-5, 3,000,000 steps, episodic reward;" in doc and "and 1 others left out" in doc
    assert "- **Fig. 3 at 3M steps on Hopper, Walker2d and HalfCheetah**: 75 of 75 runs, complete." in doc
    assert "Answer: **yes**." in question(doc, 1) and "Answer: **yes**." in question(doc, 2)
    assert "Answer: **yes**." in question(doc, 3)
    # ee_imitate_only falls short of both at 3M, where it beat them in the 1M grid
    for heading in ("4. ", AGAINST_GASIL):
        text = question(doc, heading)
        assert "Answer: **changes**." in text and "- At 3M steps (final returns): **falls short of it**" in text
    figure = store.parent / "docs" / "results" / "fig3_3m"
    assert figure.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    assert "![Fig. 3 at 3M steps](results/fig3_3m.png)" in doc and figure.with_suffix(".md").read_text() in doc
    assert "| Hopper-v5 | ee_interval | 5 | 3003.0 ± 1.6 |" in doc  # its 3M final returns, not the 1M grid's
    assert "- Hopper-v5 ee_interval: all 5 seeds: ↓260k ↑1.01M ↓1.26M ↑2.01M ↓2.26M" in doc  # its stages, from nu
    assert "- **Fig. 3 at 3M steps on Swimmer (run last, if the machine has the time)**: 0 of 25 runs." in doc
    assert all("3M steps" in line for line in doc.splitlines() if line.startswith("#"))


def test_the_3m_plan_runs_the_3m_grid_once_claim_d_first_swimmer_last_to_its_own_store(tmp_path):
    plan = REPO / "scripts" / "campaign_3m.plan"
    header = " ".join(line.lstrip("# ").rstrip("\\ ") for line in plan.read_text().splitlines()[3:5])
    assert header == ('scripts/sweep.sh --plan scripts/campaign_3m.plan --seeds "1 2 3 4 5" --seeds-per-process 5 '
                      f"--workers 2 --results results/{report.STORE_3M} --out ~/campaign/grid3m -- "
                      f"--total-timesteps {report.STEPS_3M} --env-backend envpool")
    dry_run = sweep("--plan", str(plan), "--seeds", "1 2 3 4 5", "--seeds-per-process", "5", "--out", str(tmp_path),
                    "--dry-run", "--", "--total-timesteps", str(report.STEPS_3M), "--env-backend", "envpool")
    assert dry_run.returncode == 0, dry_run.stderr
    lines = dry_run.stdout.splitlines()
    planned = [(line.split(" --env ")[1].split()[0], line.split(" --exp-name ")[1].split()[0]) for line in lines]
    cells = [(env, agent) for grid in report.GRIDS_3M.values() for env in grid.tasks for agent in grid.agents]
    assert len(planned) == len(set(planned)) == 20 and set(planned) == set(cells)
    assert {agent for _, agent in planned[:6]} == {"ee_interval", "ee_first_exp"}
    assert [agent for _, agent in planned[12:15]] == ["ppo"] * 3 and {env for env, _ in planned[15:]} == {"Swimmer-v5"}
    assert all(line.endswith(f" --total-timesteps {report.STEPS_3M} --env-backend envpool") for line in lines)


@pytest.mark.parametrize("gasil_on_walker, answer", [
    # 2 below ee_interval's seeds (1001-1005 against 999-1003): P 0.82, its lower bound 0.52 under seed 0, on both
    # sides of 0.5 over the 20 seeds
    (998.0, "at the rule's edge (yes, or unclear)"),
    (120.0, "yes"),  # every EE seed above every GASIL seed: no bound near 0.5
])
def test_an_answer_whose_bound_crosses_its_threshold_with_the_bootstrap_seed_is_at_the_rules_edge(
        store, gasil_on_walker, answer):
    records = claim_a_store(store, gasil_on_walker)
    got = report.claim_a(records, report.BASELINES)
    assert got.answer == answer
    edge = [line for line in got.evidence if "edge" in line or line.startswith("- So the answer")]
    if answer == "yes":
        assert not edge and set(got.by_seed) == {"yes"}
        return
    assert "| Walker2d-v5 | ee_interval | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] | 0.82 [0.52, 1.00] |" in got.evidence
    assert edge[0].startswith("- At the rule's edge: the lower bound of the 95% CI of P(ee_interval > ppo_gasil) on "
                              "Walker2d-v5, 0.520 as printed (bootstrap seed 0), is 0.480-0.520 over 20 bootstrap "
                              "seeds of 2,000 resamples each, on both sides of the rule's 0.5.")
    yes = got.by_seed.count("yes")
    assert got.by_seed[0] == "yes" and 0 < yes < 20 and set(got.by_seed) == {"yes", "unclear"}
    assert edge[1].startswith(f"- So the answer is **yes** under {yes} and **unclear** under {20 - yes} of the 20 "
                              "seeds (yes under seed 0's, the intervals printed)")


def test_question_4_is_at_the_rules_edge_where_the_1m_grids_answer_is(store):
    # The 1M grid: ee_imitate_only level with ppo_gasil seed for seed on two tasks, above every seed on the third:
    # P 0.67, its lower bound 0.49 under seed 0 (level) and above 0.5 under other seeds (beats it).
    for env in report.MAIN_TASKS:
        write_cell(store, env, "ppo_gasil", 1000.0 + np.arange(1.0, 6.0))
        write_cell(store, env, "ee_imitate_only", (1005.0 if env == "HalfCheetah-v5" else 1000.0) + np.arange(1.0, 6.0))
        write_cell_3m(store, env, "ppo_gasil", 1000.0)
        write_cell_3m(store, env, "ee_imitate_only", 1000.0)  # at 3M: the same as GASIL, level under every seed
    page = report.Page(records_3m(store), records_1m=report.load_records(store)[0], page_1m="results.md")
    got, _, evidence = answered(report.QUESTIONS_3M, "4 ppo_gasil", page)
    one_m = [line for line in evidence if line.startswith("- The 1M grid")][0]
    assert ("**at the rule's edge (level: no difference shown, or beats it)**; P(ee_imitate_only > ppo_gasil) over "
            "the three tasks: 0.67 [0.49, 0.83]") in one_m
    assert got == "at the rule's edge (holds, or changes)"
    assert any(line.startswith("  - At the rule's edge: the lower bound of the 95% CI of P(ee_imitate_only > "
                               "ppo_gasil) over the three tasks, 0.493 as printed") for line in evidence)
    assert any(line.startswith("- So the answer is **holds** under ") for line in evidence)


# ======== The exploration grid's page: scripts/grid_explore.py's questions, answered by their rules ==========
CARTPOLE, PENDULUM, CHEETAH = grid_explore.TASKS


def write_explore(store, levels=None, missing=()):
    """The exploration grid's records, every (task, agent) cell at level 10 + seeds 1-5's spread of one, but where
    levels maps it to another level or to its 5 seeds' (final return, final success rate); missing: (task, agent,
    seed)s left out. A seed's success rate is its return over 1,000, unless levels gives it. The records, loaded."""
    for task in grid_explore.TASKS:
        for agent in grid_explore.AGENTS:
            level = (levels or {}).get((task, agent), 10.0)
            seeds = level if isinstance(level, list) else [(level + seed, (level + seed) / 1000) for seed in report.SEEDS]
            for seed, (final, success) in zip(report.SEEDS, seeds):
                if (task, agent, seed) not in missing:
                    write_record(store / grid_explore.STORE, task, agent, seed, final, steps=grid_explore.STEPS,
                                 provenance=MACHINE, success=success)
    return report.load_records(store / grid_explore.STORE, {"explore": report.EXPLORE}, grid_explore.STEPS)[0]


def everywhere(agent, level):
    return {(task, agent): level for task in grid_explore.TASKS}


@pytest.mark.parametrize("question, levels, answer", [
    ("Q2", {}, "unclear"),  # every cell level: no P away from 0.5
    ("Q2", {(PENDULUM, "ee_first_exp"): 100.0}, "yes"),  # one schedule above all three baselines on one task
    ("Q2", {(PENDULUM, "ee_first_exp"): 100.0, (PENDULUM, "ppo_gasil"): 200.0}, "unclear"),  # beaten by one there
    ("Q2", everywhere("ppo_rnd", 100.0), "no"),  # RND above both schedules on every task
    ("Q3", {}, f"holds on {CARTPOLE}, {PENDULUM} and {CHEETAH}"),
    ("Q3", {(PENDULUM, "ee_interval"): 100.0},
     f"holds on {CARTPOLE} and {CHEETAH}; stops holding on {PENDULUM}"),  # imitation short of one schedule
    ("Q3", {(PENDULUM, "ee_imitate_only"): 100.0}, f"holds on {CARTPOLE}, {PENDULUM} and {CHEETAH}"),  # above both
    ("Q4", {(CHEETAH, "ee_interval"): 100.0}, "yes"),
    ("Q4", everywhere("ee_first_exp", 100.0), "no"),
    ("Q4", {**everywhere("ee_first_exp", 100.0), (CARTPOLE, "ee_first_exp"): 10.0}, "unclear"),  # level on one
    ("Q5", {(CARTPOLE, "ee_first_exp"): 100.0}, "yes"),
    ("Q5", {(CARTPOLE, "ee_first_exp"): 100.0, (CHEETAH, "ee_random_exp"): 100.0}, "unclear"),  # yes and no
    ("Q5", everywhere("ee_random_exp", 100.0), "no"),
])
def test_the_exploration_grids_comparisons_are_answered_by_their_rules(store, question, levels, answer):
    got = report.per_task_answer(write_explore(store, levels), report.EXPLORE_ANSWERS[question])
    assert got.answer == answer
    assert len([line for line in got.evidence if line.startswith("- ")]) == 3  # each task's answer, then the table


def test_each_task_answers_when_its_runs_are_in_and_the_grid_when_all_are(store):
    records = write_explore(store, {(CARTPOLE, "ee_first_exp"): 100.0}, missing=[(CHEETAH, "ee_random_exp", 5)])
    got = report.per_task_answer(records, report.EXPLORE_ANSWERS["Q5"])
    assert got.answer == "pending (29 of 30 runs)"
    assert got.evidence[:3] == [f"- {CARTPOLE}: **yes**", f"- {PENDULUM}: **unclear**",
                                f"- {CHEETAH}: **pending (9 of 10 runs)**"]
    assert f"| {CARTPOLE} | ee_first_exp | 1.00 [1.00, 1.00] |" in got.evidence
    assert got.evidence[4:7] == ["| task | agent | P(> ee_random_exp) |", "|---|---|---|",
                                 f"| {CARTPOLE} | ee_first_exp | 1.00 [1.00, 1.00] |"]
    assert got.evidence[-1] == f"| {CHEETAH} | ee_first_exp | 0.60 (no CI: <5 seeds) |"  # 5 against ee_random_exp's 4
    assert report.per_task_answer(records, report.EXPLORE_ANSWERS["Q2"]).answer == "yes"  # its cells are all in


def test_question_1_counts_the_seeds_that_find_the_reward_and_solve_the_task_by_its_thresholds(store):
    records = write_explore(store, {
        (CARTPOLE, "ppo_rnd"): [(500.0, 0.9), (500.5, 0.9), (900.0, 1.0), (499.9, 0.9), (0.0, 0.0)],  # 3 solve
        (CARTPOLE, "ee_first_exp"): [(499.9, 0.5), (400.0, 0.4), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)],  # 1 finds
        (PENDULUM, "ppo"): [(800.0, 0.9)] * 2 + [(0.0, 0.0)] * 3},  # 2 of 5 solve: not the agent
        missing=[(CHEETAH, "ppo", 1)])
    got = report.solvers(records, SPARSE_RANDOM)
    assert got.answer == (f"{CARTPOLE}: solved by ppo_rnd, the reward not found by "
                          "ppo, ppo_gasil, ee_interval, ee_imitate_only and ee_random_exp; "
                          f"{PENDULUM}: solved by none, the reward not found by ppo_rnd, ppo_gasil, ee_interval, "
                          "ee_first_exp, ee_imitate_only and ee_random_exp; "
                          f"{CHEETAH}: pending (34 of 35 runs)")
    table = "\n".join(got.evidence)
    assert "| ppo_rnd | 5 | 480.1 ± 319.4 | 0.74 ± 0.42 | 4 | 3 | solves it |" in table
    assert "| ee_first_exp | 5 | 180.0 ± 249.0 | 0.18 ± 0.25 | 1 | 0 | does not solve it |" in table
    assert "| ppo | 4 | 13.5 ± 1.3 | 0.01 ± 0.00 | 0 | 0 | 4 of 5 seeds in |" in table
    assert "| stand-still policy | — | not stored | — | — | — | — |" in table.split(f"{PENDULUM}:")[0]  # cartpole's
    assert "| stand-still policy | — | 9.0 ± 1.5 (100 episodes) | 0.20 | — | — | — |" in table.split(f"{PENDULUM}:")[1]
    assert "| random policy | — | 1.0 ± 4.0 (100 episodes) | 0.02 | — | — | — |" in table.split(f"{CHEETAH}:")[1]


def test_a_sparse_tasks_record_without_its_success_rate_is_a_one_line_error_not_a_failed_seed(store):
    records = write_explore(store)
    del records[(PENDULUM, "ppo_rnd", 2)]["final_success_rate"]
    with pytest.raises(SystemExit) as stopped:
        report.solvers(records, SPARSE_RANDOM)
    assert str(stopped.value).startswith(f"error: the records of ppo_rnd on {PENDULUM}, seeds 2, have no "
                                         "final_success_rate")


def test_the_exploration_grids_page_prints_its_data_every_rule_and_a_figure_per_task(store):
    write_explore(store, {(CARTPOLE, "ee_first_exp"): 100.0}, missing=[(CHEETAH, "ee_random_exp", 5)])
    write_record(store / grid_explore.STORE, CARTPOLE, "ppo", 6, 1.0, steps=grid_explore.STEPS)  # not of the grid
    (store / grid_explore.STORE / "started_over.json").write_text(json.dumps(
        [{"env": CARTPOLE, "agent": "ppo", "seeds": [1, 2, 3, 4, 5], "lost_at_step": 102400, "commit": "86b0b77"}]))
    made, _ = make_doc(store)
    assert made.returncode == 0, made.stderr
    doc = page(store.parent / "docs" / "results_explore.md")
    assert f"under `{store / grid_explore.STORE}`: 104 of the grid below" in doc and "and 1 others left out" in doc
    assert f"- **{report.EXPLORE.title}**: 104 of 105 runs; missing or short of seeds" in doc
    assert f"  - {CHEETAH}: ee_random_exp: 1 2 3 4" in doc
    assert f"- Started over from step 0: 5 runs. " in doc and f"{CARTPOLE} ppo seeds 1 2 3 4 5, the first run " \
        "stopped at step 102,400 (at `86b0b77`)" in doc
    assert "Terms the rules share (the project's, as on the MuJoCo pages):\n- a seed's final return" in doc
    for question in grid_explore.QUESTIONS:  # each in the data's order, its rule with the data's values
        section = doc.split(f"\n### {question['id']}. {question['heading']}\n")[1].split("\n### ")[0]
        assert "Rule: " + question["rule"].format(**grid_explore.RULE_VALUES) in section
    assert "final return >= 500" in doc and "{" not in doc.split("## Questions")[1].split("## A figure")[0]
    assert doc.split("### Q4. ")[1].split("Answer: **")[1].startswith("unclear**.")  # no on cartpole, else unclear
    assert doc.split("### Q5. ")[1].split("Answer: **")[1].startswith("pending (29 of 30 runs)**.")
    for task in grid_explore.TASKS:
        name = f"explore_{task.replace('/', '+')}"
        assert f"![{task}](results/{name}.png)" in doc
        assert (store.parent / "docs" / "results" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"


def test_the_exploration_grids_data_names_what_the_page_answers():
    assert [q["id"] for q in grid_explore.QUESTIONS] == sorted(report.EXPLORE_ANSWERS)  # a rule for each question
    assert grid_explore.SEEDS == report.SEEDS and set(grid_explore.EE_AGENTS + grid_explore.BASELINES) <= set(
        grid_explore.AGENTS)
