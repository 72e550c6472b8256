"""docs/results.md from the results store: the paper's Figs. 3-5, adaptive nu and imitation from the first step.

    python scripts/report.py results --out docs/results.md

The results pipeline, of which this script is the last stage:

    run directory: an agent script's TensorBoard events, RUNS/{env}__{agent}__{seed}__{time}/
        |
        |  scripts/records.py RUNS --out STORE (scripts/sweep.sh --results STORE: each run as it ends)
        v
    a store of compact records, STORE/{env}/{agent}/seed{S}.json, committed:
    results/ (the 1M grids), results/3m/ (the 3M grid), results/envpool/ (envpool), results/parity/ (CleanRL)
        |
        +-> scripts/report.py results ----> docs/results.md, docs/results_3m.md, and through plot.py
        |                                   docs/results/{grid}.png, .md, .csv, _aggregate.csv
        +-> scripts/plot.py FOLDER -------> OUT.png, .md, .csv, _aggregate.csv (run directories too)
        +-> scripts/same_learning.py A B -> a table: do two stores learn the same? (docs/speed.md's)
        +-> scripts/parity.py table ------> docs/parity.md's tables (run directories too)

Written once, imported by every stage: scripts/records.py holds what a record is (RUN_NAME, record_path,
record_paths) and the final-return rule (FINAL_SHARE, final_return, final_start); scripts/stats.py the
statistics (bootstrap_ci, probability_of_improvement, probability_with_ci, iqm, interval, welch). The claims'
rules are data here: each page's table of claims (SEC_5_2, FIGS_4_5, ADAPTIVE and IMITATE for the 1M page,
QUESTIONS_3M for the 3M page), each row the claim's heading, its rule's text (the thresholds it applies
formatted in from the constants, RULE_VALUES) and the function that answers it; the page prints from the table.

Reads the compact records (scripts/records.py) in the store's layout, STORE/{env}/{agent}/seed{S}.json, and
keeps those of a grid below: one of its agents on one of its tasks, seeds 1-5, 1,000,000 steps, episodic
reward. Any other record is counted as left out; records a folder deeper, as results/parity/ holds, belong to
another study and are not read. For each grid with records, scripts/plot.py draws its figure and writes its
tables next to --out (results/{grid}.png, .md, .csv), the across-task scores normalised by ppo_gasil's runs
(REFERENCE, below) as there. --out then holds:
- how it was made: this command, and the commits and CPUs of the records used (the grids are to be run
  on one commit of the code, so more than one, a resumed run's included, is said, with what git
  finds changed between them in the agent scripts and wrappers.py), which runs were stopped and resumed, and
  which were started over from step 0 (STORE/started_over.json, below);
- each grid's progress: runs done of its total, and the (task, agent) cells missing or short of seeds,
  with the seeds present;
- the paper's Sec. 5.2 claims, then those of its Figs. 4 and 5, each answered yes, no or unclear by the rule
  stated beside it (its row of SEC_5_2 or FIGS_4_5), from the numbers present, and `pending (k of n runs)` until
  every run the claim needs is in; then our question of adaptive nu (does ee_adaptive match ee_first_exp and
  ee_interval?) the same way, and ours of ee_imitate_only (EE's imitation reward from the first step,
  --explore-steps 0: does it match ee_first_exp, and beat ppo_gasil?), which tells EE's reward from its staged
  start;
- each agent's final policy taking its mean action (the scripts' deterministic evaluation) beside its training
  return, with P(> ppo_gasil) by evaluation: whether an answer hangs on how wide each policy is;
- each grid's figure and plot.py's tables; for the two grids of ours (adaptive, imitate), also the probability
  of improvement over their baselines task by task.

STORE/started_over.json, written by hand when it happens, lists the runs begun again from step 0: a stopped
run whose checkpoint stayed on a machine that went away (run directories live outside the checkout, and a
session on a new machine goes on from the committed records), as a JSON list of {"env", "agent", "seeds",
"lost_at_step", "commit"}, lost_at_step null where no step was kept (the machine took the run's console with
it), and optionally "about_step" and "noted_in" (a step known only roughly, and the commit whose message says
it) and "env_backend" (what stepped the lost run). A record never shows this (the second run knows nothing of
the first), and a careful experimenter reports every repeated run, so the page names them.

The 3M-step grid (Fig. 3's agents but ppo_rnd, on Hopper, Walker2d and HalfCheetah, then Swimmer; seeds 1-5,
3,000,000 steps; scripts/campaign_3m.plan) has its own store, STORE/3m/{env}/{agent}/seed{S}.json, and its own
page beside --out, OUT_3m.md (docs/results_3m.md), made by the same command: its provenance (it is to be run on
one frozen commit of its own), progress, figure (results/fig3_3m.png) and the five questions it is run for, each
answered by the rule stated beside it. Its records never enter the 1M page, nor the 1M records its page, but
for one line of the last question, which quotes the 1M grid's answer beside the 3M one, labelled so. A page of
its own rather than a part of results.md: the two grids' provenance, progress and answers then cannot be read
as one, and the 1M page stays as it was but for the line linking the 3M one.

The exploration grid (EE on sparse-reward tasks ppo.py cannot solve: 3 tasks x 7 agents x seeds 1-5, 2,000,000
steps; scripts/campaign_explore.plan) is a grid of data, scripts/grid_explore.py: its tasks, agents, seeds, steps,
store (STORE/explore) and its questions, each with its rule's text, committed before its first run. Its page,
OUT_explore.md (docs/results_explore.md), is drawn from that data by page_explore: provenance, progress, the terms
the rules share, each question's rule and answer (EXPLORE_ANSWERS: how each rule reads the records, by the
question's id), and a figure per task (return and success rate; results/explore_{task}.png).
"""

import argparse
import json
import shlex
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import grid_explore  # noqa: E402  the exploration grid, as data: its tasks, agents, questions and rules
import plot  # noqa: E402
from records import final_start, final_steps, record_paths  # noqa: E402
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from wrappers import file_safe_id  # noqa: E402
from stats import (MIN_SEEDS_FOR_CI, RESAMPLES, Estimate, interval, may_cross, probability_with_ci,  # noqa: E402
                   redrawn_bounds, resampled, welch)

SEEDS = [1, 2, 3, 4, 5]
STEPS = 1_000_000
POINTS = 50  # step bins per curve: 20k steps each
# 1 on the normalised scale across tasks (0 is the random policy), plot.py's --reference. Not plot.py's default,
# ppo: with the episode's reward paid at its end, ppo ends below the random policy on HalfCheetah-v5 (it gives
# that task no scale, and plot.py would leave it out of every aggregate). ppo_gasil, the strongest baseline, is
# run on every task of every grid and, on the tasks where an agent learns at all, beats random; 1 is then GASIL's
# level, the bar claim (a) sets. Chosen before HalfCheetah's ppo_gasil runs were in.
REFERENCE = "ppo_gasil"
REPO = Path(__file__).resolve().parents[1]
AGENT_FILES = ["ppo.py", "ppo_rnd.py", "ppo_gasil.py", "ee_ppo.py", "wrappers.py"]  # the code a run's numbers depend on
MAIN_TASKS = ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5"]  # where the paper claims EE wins
SWIMMER, FAILING_TASKS = "Swimmer-v5", ["Ant-v5", "Humanoid-v5"]  # claims (b) and (c)
FIG3_TASKS = MAIN_TASKS + [SWIMMER] + FAILING_TASKS


class Grid(NamedTuple):
    title: str
    agents: list[str]
    tasks: list[str]
    baselines: list[str]  # what each EE agent not among them is compared with across tasks, where plotted


GRIDS = {
    "fig3": Grid("Fig. 3: the five agents on the six tasks", plot.FIGURES["3"], FIG3_TASKS, plot.BASELINES),
    "fig4": Grid("Fig. 4: the exploration-stage ablations", plot.FIGURES["4"], MAIN_TASKS, plot.BASELINES),
    "fig5": Grid("Fig. 5: direct mixing, beta 1 to 16", plot.FIGURES["5"], MAIN_TASKS, plot.BASELINES),
    "adaptive": Grid("Adaptive nu beside the paper's schedules (ours)",
                     ["ee_adaptive", "ee_first_exp", "ee_interval"], MAIN_TASKS, ["ee_first_exp", "ee_interval"]),
    "imitate": Grid("Imitation from the first step: EE's reward without its exploration stage (ours)",
                    ["ee_imitate_only", "ee_first_exp", "ppo_gasil"], FIG3_TASKS, ["ee_first_exp", "ppo_gasil"]),
}
OURS = {"adaptive": "ee_adaptive", "imitate": "ee_imitate_only"}  # grids not in the paper -> the agent each is for
EE_AGENTS, BASELINES = ["ee_interval", "ee_first_exp"], plot.BASELINES  # claims (a), (b) and (d)
ORDER_TASKS = MAIN_TASKS + [SWIMMER]  # claim (d): where the paper's agents learn, so an order of finals means something
EQUIVALENCE_MARGIN = 0.2  # claim (b): "about GASIL's level" is within 20% of GASIL's gain over the random policy
RANDOM_STDS = 2  # claim (c): failing is ending below the random return + 2 of its episodes' stds
# The claims of Figs. 4 and 5, on MAIN_TASKS: the Fig. 4 ablations in the paper's order, best first, and the Fig. 5 betas.
ABLATIONS = ["ee_first_exp", "ee_random_exp", "ee_no_exp"]
DIRECT = ["direct_b1", "direct_b2", "direct_b4", "direct_b8", "direct_b16"]  # beta 1 to 16, rising
MAX_PAIRS_OUT_OF_ORDER = 1  # Figs. 4-5 claim (c): of the ten pairs of betas, how many may have the larger beta's mean above

# The 3M-step grid: its own store (STORE/3m, a folder deeper than the 1M grids', so that their loader never reads
# it), steps, agents and tasks; Swimmer's cells are run last, if the machine has the time, and answer nothing.
STORE_3M, STEPS_3M = "3m", 3_000_000
POINTS_3M = 150  # step bins per curve: 20k steps each, as the 1M figures' 50
BASELINES_3M = ["ppo", "ppo_gasil"]  # claim (a)'s baselines that the grid runs (not ppo_rnd)
AGENTS_3M = BASELINES_3M + EE_AGENTS + ["ee_imitate_only"]
GRIDS_3M = {
    "main": Grid("Fig. 3 at 3M steps on Hopper, Walker2d and HalfCheetah", AGENTS_3M, MAIN_TASKS, BASELINES_3M),
    "swimmer": Grid("Fig. 3 at 3M steps on Swimmer (run last, if the machine has the time)", AGENTS_3M, [SWIMMER],
                    BASELINES_3M),
}
# Question 1, EE_interval's later exploration stages: a seed's return in a window is the mean of its record's
# (10k-step) bins there; a task shows the drop and climb with at least SHOWS of its 5 seeds, not with at most
# SHOWS_NOT. With no effect, five exchangeable windows (before, stage 1's end, between, stage 2's end, the run's
# end), a seed shows both stages' drop and climb in 16 of the 120 orders of five values, 2 times in 15, and 4 or
# more of 5 seeds do 1 time in 700; a schedule that drops and climbs as the paper says ("an obvious performance
# drop") would rarely fail a seed, and 2 or 3 seeds are neither.
WINDOW, SHOWS, SHOWS_NOT = 50_000, 4, 1

Records = dict[tuple[str, str, int], dict]  # (env, agent, seed) -> record


# ======== The claims: each page's table of them, every rule as data ====================================
class Page(NamedTuple):
    """What a page's claims are answered from: its grids' records, each task's random-policy return and the std of
    its episodes' returns, and on the 3M page the 1M grid's records and page, which its question 4 quotes."""
    records: Records
    randoms: dict[str, float] = {}
    stds: dict[str, float] = {}
    records_1m: Records = {}
    page_1m: str = ""


class Answer(NamedTuple):
    """A claim's answer (yes, no, unclear, `pending (k of n runs)`, or a question's own words), the evidence the
    page shows below its rule, what its rule's text quotes of the answer (claim (d): its second part's), and,
    where the answer reads bootstrap intervals, what it is under each bootstrap seed of EDGE_SEEDS (by_seed)."""
    answer: str
    evidence: list[str]
    quoted: dict[str, str] = {}
    by_seed: tuple[str, ...] = ()


class Claim(NamedTuple):
    """A row of a page's table of claims. The page prints `heading`, then the answer, then `rule`: its text with
    each {NAME} filled from RULE_VALUES (the constants `answer` applies), from `terms`, from the page (page_1m) and
    from what the answer quotes."""
    id: str  # its name in its table: the claim's letter, the question's number, or the baseline it is asked against
    heading: str  # the claim in the paper's words (our question, for ours), as the page heads it
    rule: str
    answer: Callable[[Page], Answer]
    terms: dict[str, str] = {}  # the agents the rule's text names, where one rule serves several claims


# The constants the rules' texts name, by the names they use there: formatted into each rule as the page prints it,
# from the same constants the answers apply (WINDOW as the page writes steps).
RULE_VALUES = {"EQUIVALENCE_MARGIN": EQUIVALENCE_MARGIN, "RANDOM_STDS": RANDOM_STDS,
               "MAX_PAIRS_OUT_OF_ORDER": MAX_PAIRS_OUT_OF_ORDER, "WINDOW": f"{WINDOW // 1000}k", "SHOWS": SHOWS,
               "SHOWS_NOT": SHOWS_NOT, "STEPS": STEPS, "FINAL_START": final_start(STEPS)}


def and_list(names: list[str]) -> str:
    """'a, b and c' ('a' alone)."""
    return f"{', '.join(names[:-1])} and {names[-1]}" if len(names) > 1 else names[0]


AT_OR_ABOVE = ("no if any task's P(ee_first_exp > ee_interval) has a 95% CI below 0.5; yes if none does and every "
               "estimate is at least 0.5; else unclear.")  # at_or_above's rule
CLAIM_A_RULE = ("yes if, on each of Hopper, Walker2d and HalfCheetah, both EE agents' P(EE > baseline) over each of "
                "{baselines} has a 95% CI above 0.5; no if any has a CI below 0.5; else unclear.")
EQUIVALENCE_RULE = ("yes if, {who}, the Welch 95% CI of mean final return (agent) - (ppo_gasil) {where} lies within the "
                    "margin, ±{EQUIVALENCE_MARGIN:.0%} of ppo_gasil's gain over the random policy there; no if any "
                    "lies wholly outside it (a clear gap); else unclear.")
VERSUS_RULE = ("over Hopper, Walker2d and HalfCheetah together, P({agent} > {baseline}) (the chance that a seed of "
               "{agent} ends above a seed of it on the same task, averaged over the tasks): beats it if its 95% CI "
               "lies above 0.5, falls short of it if below 0.5, else level: no difference shown (which at 5 seeds a "
               "task does not rule out a modest one either way). Task by task, the table at the end of this page.")

SEC_5_2 = [  # the 1M page: the paper's Sec. 5.2
    Claim("a", "(a) EE beats PPO, PPO+RND and PPO+GASIL on Walker2d, Hopper and HalfCheetah", CLAIM_A_RULE,
          lambda page: claim_a(page.records, BASELINES), {"baselines": and_list(BASELINES)}),
    Claim("b", "(b) EE is about GASIL's level on Swimmer", EQUIVALENCE_RULE,
          lambda page: equivalence(page.records, page.randoms, EE_AGENTS, [SWIMMER]),
          {"who": "for both EE agents", "where": "on Swimmer"}),
    Claim("c", "(c) Every agent fails on Ant and Humanoid",
          "an agent fails on a task if its mean final return is below the random policy's return + {RANDOM_STDS} "
          "stds of the random policy's episode returns (results/random_returns.json): the level a random policy's "
          "episodes often reach. yes if every agent's 95% CI (of the mean over its seeds) lies below that on both "
          "Ant and Humanoid; no if any agent's lies wholly above it; else unclear.",
          lambda page: claim_c(page.records, page.randoms, page.stds)),
    Claim("d", "(d) EE_interval drops in its exploration stage, and EE_first_exp ends at or above EE_interval",
          "two parts. EE_interval drops in its exploration stage: unclear in these runs. At 1M steps the interval "
          "schedule (ee_ppo.py's period 1M, duty 0.25) holds one period, exploring 0-250k and imitating 250k-1M, so "
          "there is no exploration stage after an imitation stage to drop in; that needs runs past 1M steps. "
          "EE_first_exp ends at or above EE_interval: **{second_part}**, by the rule: on Hopper, Walker2d, "
          "HalfCheetah and Swimmer (where the paper's agents learn; on Ant and Humanoid an order of failures says "
          "nothing), " + AT_OR_ABOVE + " The claim: no if the second part is no, else unclear, as the first cannot "
          "be seen (pending while the second part is).",
          lambda page: claim_d(page.records)),
]
FIGS_4_5 = [  # the 1M page: the paper's Figs. 4 and 5 (Secs. 5.3-5.4)
    Claim("a", "(a) EE_first_exp beats random exploration, which beats none (Fig. 4)",
          "yes if, on each of Hopper, Walker2d and HalfCheetah, P(ee_first_exp > ee_random_exp), "
          "P(ee_random_exp > ee_no_exp) and P(ee_first_exp > ee_no_exp) all have 95% CIs above 0.5; no if any has a "
          "CI below 0.5; else unclear.",
          lambda page: ablation_claim_a(page.records)),
    Claim("b", "(b) Direct mixing with beta = 1 is about GASIL's level (Fig. 5)", EQUIVALENCE_RULE,
          lambda page: equivalence(page.records, page.randoms, ["direct_b1"], MAIN_TASKS),
          {"who": "for direct_b1", "where": "on each of Hopper, Walker2d and HalfCheetah"}),
    Claim("c", "(c) The larger beta, the worse direct mixing gets (Fig. 5)",
          "yes if, on each of Hopper, Walker2d and HalfCheetah, P(direct_b1 > direct_b16) has a 95% CI above 0.5 and "
          "the five means fall as beta rises (1, 2, 4, 8, 16) but for at most {MAX_PAIRS_OUT_OF_ORDER} of the ten "
          "pairs of betas, where the larger beta's mean is above the smaller's; no if on any task "
          "P(direct_b1 > direct_b16) has a CI below 0.5 (direct_b16 clearly above direct_b1); else unclear.",
          lambda page: direct_claim_c(page.records)),
    Claim("d", "(d) Every direct variant is below EE_first_exp (Figs. 3 and 5)",
          "yes if, on each of Hopper, Walker2d and HalfCheetah, P(ee_first_exp > direct_bX) has a 95% CI above 0.5 "
          "for every beta X in 1, 2, 4, 8, 16; no if any has a CI below 0.5; else unclear.",
          lambda page: direct_claim_d(page.records)),
]


def versus(agent: str, baseline: str) -> Claim:
    """Our question of an agent, against one baseline (versus_answer)."""
    return Claim(baseline, f"Against {baseline}", VERSUS_RULE, lambda page: versus_answer(page.records, agent, baseline),
                 {"agent": agent, "baseline": baseline})


ADAPTIVE = [versus("ee_adaptive", baseline) for baseline in GRIDS["adaptive"].baselines]  # the 1M page: ours
IMITATE = [versus("ee_imitate_only", baseline) for baseline in GRIDS["imitate"].baselines]  # the 1M page: ours


def holds_at_3m(agent: str, baseline: str) -> Claim:
    """Question 4 of the 3M page, against one baseline (imitation_holds)."""
    return Claim(
        f"4 {baseline}", f"4. The 1M finding at 3M steps: {agent} against {baseline}",
        "the 1M question's rule ([{page_1m}]({page_1m})): over Hopper, Walker2d and HalfCheetah together, "
        "P({agent} > {baseline}), the chance that a seed of {agent} ends above a seed of {baseline} on the same "
        "task, averaged over the tasks: beats it if its 95% CI lies above 0.5, falls short of it if below 0.5, else "
        "level: no difference shown. Asked of the 3M runs' final returns (their last 10% of steps), of the same runs "
        "at 1M (each seed's mean of its 10k-step bins over {FINAL_START:,}-{STEPS:,}, the steps a 1M run's final "
        "return covers) and, quoted, of the 1M grid. The finding holds if the 3M answer is the 1M grid's, else it "
        "changes. The answer at 1M within these runs says what is not the longer training's: a 3M run at 1M is not "
        "a 1M run at its end. Its learning rate anneals over 3M steps, so at 1M it is still 2/3 of its start (2e-4 "
        "of 3e-4) where a 1M run's has reached 0, and over the first 1M steps it averages 5/6 of the start against a "
        "1M run's 1/2: larger policy steps throughout, and none of the small last ones that end a 1M run (RND's "
        "predictor and GASIL's discriminator keep their rates in both). Where the runs' flags say envpool stepped "
        "them (the 1M grid ran on Gymnasium's envs), the backend differs too "
        "([speed.md](speed.md#does-the-envpool-backend-learn-the-same)). Where the answer at 1M within these runs "
        "is not the 1M grid's, the schedule or the backend moved it, and the 3M answer is to be read against the "
        "former.",
        lambda page: imitation_holds(page.records, page.records_1m, agent, baseline, page.page_1m),
        {"agent": agent, "baseline": baseline})


QUESTIONS_3M = [  # the 3M page
    Claim("1", "1. (d), first part, at 3M steps: EE_interval drops in its later exploration stages and climbs after "
          "each",
          "for each seed of ee_interval and each exploration stage after its first (the steps its record's nu curve "
          "spends mostly exploring, as the figure shades them; at ee_ppo.py's --period 1M and --duty 0.25, the "
          "stages 1M-1.25M and 2M-2.25M), its return in a window "
          "of steps is the mean of its record's 10k-step bins there, each bin the mean return of the episodes that "
          "end in it. The seed drops in the stage if its return over the stage's last {WINDOW} steps is below its "
          "return over the {WINDOW} steps before the stage starts, and climbs after it if its return over the "
          "{WINDOW} steps before the next stage starts (after the last stage, the run's last {WINDOW}) is above the "
          "stage's last {WINDOW}; a window without episodes shows neither. A seed shows the claim if it drops and "
          "climbs in every later stage; a task shows it if at least {SHOWS} of its 5 seeds do, does not if at most "
          "{SHOWS_NOT} does, else it is unclear. yes if Hopper, Walker2d and HalfCheetah each show it; no if any of "
          "them does not; else unclear. With no effect (the five windows' returns exchangeable) a seed shows it 2 "
          "times in 15, and {SHOWS} or more of 5 seeds 1 time in 700. Swimmer's seeds, once in, are counted below "
          "and not in the answer.",
          lambda page: interval_drops(page.records)),
    Claim("2", "2. (d), second part, at 3M steps: EE_first_exp ends at or above EE_interval",
          "the 1M rule of claim (d)'s second part, on the 3M runs' final returns (their last 10% of steps), on "
          "Hopper, Walker2d and HalfCheetah: " + AT_OR_ABOVE + " The 1M rule took Swimmer as well; here its row, "
          "once its runs are in, is shown and not counted, so that the answer waits only for the three tasks. Beside "
          "it, P over the three tasks together (the per-task chances averaged), with its CI.",
          lambda page: first_exp_at_or_above_3m(page.records)),
    Claim("3", "3. (a) at 3M steps: EE beats PPO and PPO+GASIL on Walker2d, Hopper and HalfCheetah",
          "the 1M rule of claim (a), on the 3M runs' final returns (their last 10% of steps), against the two "
          "baselines this grid runs (not ppo_rnd): " + CLAIM_A_RULE,
          lambda page: claim_a(page.records, BASELINES_3M), {"baselines": and_list(BASELINES_3M)}),
    *[holds_at_3m("ee_imitate_only", baseline) for baseline in GRIDS["imitate"].baselines],
]


def answered(claim: Claim, page: Page) -> tuple[str, str, list[str]]:
    """A claim's answer from the page's records, its rule as the page prints it, and its evidence."""
    answer, evidence, quoted, _ = claim.answer(page)
    return answer, claim.rule.format(**RULE_VALUES, **claim.terms, page_1m=page.page_1m, **quoted), evidence


def load_records(store: Path, grids: dict[str, Grid] = GRIDS, steps: int = STEPS) -> tuple[Records, int]:
    """The records of the grids (of runs this many steps long), and how many other records the store holds."""
    cells = {(env, agent) for grid in grids.values() for env in grid.tasks for agent in grid.agents}
    records, left_out = {}, 0
    for path in record_paths(store):
        try:
            record = json.loads(path.read_text())
            key, flags = (record["env"], record["agent"], record["seed"]), record["flags"]
            in_grid = key[:2] in cells and key[2] in SEEDS and flags["total_timesteps"] == steps and flags["episodic"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            sys.exit(f"error: {path} is not a record of scripts/records.py ({type(error).__name__}: {error})")
        if in_grid:
            records[key] = record
        else:
            left_out += 1
    return records, left_out


def cell_records(records: Records, env: str, agent: str) -> list[dict]:
    """The records of an agent's seeds on a task, in seed order."""
    return [records[(env, agent, seed)] for seed in SEEDS if (env, agent, seed) in records]


def finals(records: Records, env: str, agent: str, at: int | None = None) -> np.ndarray:
    """The final returns of an agent's seeds on a task, in seed order; with `at`, each seed's return at that step
    instead (span_return: over the last 10% of its first `at` steps)."""
    group = cell_records(records, env, agent)
    return np.array([record["final_return"] if at is None else span_return(record, at) for record in group])


def runs_done(records: Records, agents: list[str], tasks: list[str]) -> tuple[int, int]:
    """(runs in, runs of the cells) for these agents on these tasks, seeds 1-5."""
    done = sum((env, agent, seed) in records for env in tasks for agent in agents for seed in SEEDS)
    return done, len(tasks) * len(agents) * len(SEEDS)


def pending(records: Records, agents: list[str], tasks: list[str]) -> str:
    """`pending (k of n runs)` while any run a claim needs is missing, else the empty string."""
    done, total = runs_done(records, agents, tasks)
    return f"pending ({done} of {total} runs)" if done < total else ""


def with_ci(estimate: float, low: float, high: float, digits: int) -> str:
    """An estimate and its CI, or why it has none (a CI is nan below 5 seeds)."""
    ci = f"[{low:.{digits}f}, {high:.{digits}f}]" if not np.isnan(low) else "(no CI: <5 seeds)"
    return f"{estimate:.{digits}f} {ci}"


def mean_std(values: np.ndarray, digits: int) -> str:
    """mean ± std (ddof 1) over seeds; the mean alone for one seed."""
    return f"{values.mean():.{digits}f} ± {values.std(ddof=1):.{digits}f}" if len(values) > 1 else f"{values.mean():.{digits}f}"


def improvement(records: Records, env: str, agent: str, baseline: str,
                at: int | None = None) -> tuple[float, float, float] | None:
    """P(a seed of agent ends above a seed of baseline) on the task (plot.py's probability of improvement on one
    task: ties half), with its 95% stratified-bootstrap CI where each has 5 seeds (else nan); None without runs
    of both. With `at`, their returns at that step (finals) in place of their final returns."""
    x, y = finals(records, env, agent, at)[:, None], finals(records, env, baseline, at)[:, None]
    return edge_label(probability_with_ci(x, y), f"P({agent} > {baseline}) on {env}") if x.size and y.size else None


def improvement_table(records: Records, tasks: list[str], agents: list[str], baselines: list[str],
                      at: int | None = None) -> tuple[list, list]:
    """Each agent's P(agent > baseline) on each task, as (estimate, low, high) or None, and the table showing them;
    an agent is not compared with itself (— in the table, nothing in the list). With `at`, at that step."""
    lines = ["| task | agent | " + " | ".join(f"P(> {baseline})" for baseline in baselines) + " |",
             "|---|---|" + "---|" * len(baselines)]
    found = []
    for env in tasks:
        for agent in agents:
            row = [improvement(records, env, agent, baseline, at) if baseline != agent else "—"
                   for baseline in baselines]
            found += [p for p in row if p != "—"]
            lines.append(f"| {env} | {agent} | " + " | ".join(p if p == "—" else with_ci(*p, 2) if p else "no runs"
                                                              for p in row) + " |")
    return found, lines


def above_half(found: list[tuple[float, float, float]]) -> str:
    """yes if every P(A > B) has a 95% CI above 0.5, no if any has one below 0.5, else unclear (each with a CI)."""
    return ("yes" if all(low > 0.5 for _, low, _ in found) else
            "no" if any(high < 0.5 for _, _, high in found) else "unclear")


# ======== Answers at a rule's edge: a bound within its bootstrap's own noise of the rule's threshold ========
# Each interval is printed from one bootstrap, RESAMPLES resamples under seed 0. A rule's bound that lies within that
# bootstrap's noise of its threshold (stats.may_cross) is drawn again under each of these seeds, and the rule
# answered again; where the answers differ the page says "at the rule's edge" with each reading, rather than
# drawing more resamples for that bound: scripts/bootstrap_noise.py measures, for every bound drawn again, how far
# it moves at larger counts, and the records' one bound at the edge needs far more than a page can afford.
EDGE_SEEDS = range(20)
NEAR_BOUNDS: list | None = None  # set to a list (scripts/bootstrap_noise.py), seed_answers adds each bound it redraws
EDGE_TEXT = (f"Where a bound a rule reads lies within its bootstrap's own noise of the rule's threshold, so that "
             f"drawn again under {len(EDGE_SEEDS)} bootstrap seeds (seed 0 the one printed) it falls on both sides, "
             "the answer says **at the rule's edge** and gives each reading with the seeds that give it.")


def edge_label(estimate: Estimate, label: str) -> Estimate:
    """The estimate, named for the page's line where its bound is at the rule's edge."""
    estimate.label = label
    return estimate


def seed_answers(rule: Callable[[list], str], found: list, thresholds: list[float] | None = None
                 ) -> tuple[list[str], list[str]]:
    """The rule's answer of found ((estimate, low, high) each; an Estimate's bounds can be drawn again) under each
    seed of EDGE_SEEDS, seed 0's first: a bound that stats.may_cross its threshold (0.5, or thresholds' item) is
    drawn again under every seed, any other is kept, as no seed would put it past the threshold. Also a line for
    each bound that lies on both sides of its threshold over the seeds."""
    redrawn, lines = [], []
    for i, chance in enumerate(found):
        threshold, bounds = 0.5 if thresholds is None else thresholds[i], None
        if isinstance(chance, Estimate) and not np.isnan(chance[1]):
            values = resampled(chance.statistic, *chance.scores, seed=EDGE_SEEDS[0])
            if may_cross(values, "low", threshold) or may_cross(values, "high", threshold):
                if NEAR_BOUNDS is not None:
                    NEAR_BOUNDS.append((chance, threshold))
                bounds = np.vstack([[chance[1], chance[2]],
                                    redrawn_bounds(chance.statistic, *chance.scores, seeds=EDGE_SEEDS[1:])])
                for side, moved in (("lower", bounds[:, 0]), ("upper", bounds[:, 1])):
                    past = moved > threshold if side == "lower" else moved < threshold  # the rule's reading
                    if 0 < past.sum() < len(moved):
                        lines.append(f"- At the rule's edge: the {side} bound of the 95% CI of "
                                     f"{getattr(chance, 'label', 'an estimate')}, {moved[0]:.3f} as printed (bootstrap "
                                     f"seed 0), is {moved.min():.3f}"
                                     f"-{moved.max():.3f} over {len(EDGE_SEEDS)} bootstrap seeds of {RESAMPLES:,} "
                                     f"resamples each, on both sides of the rule's {threshold:g}.")
        redrawn.append(bounds)
    answers = [rule([chance if bounds is None else (chance[0], *bounds[seed])
                     for chance, bounds in zip(found, redrawn)]) for seed in range(len(EDGE_SEEDS))]
    return answers, lines


def read(answers: list[str], lines: list[str]) -> tuple[str, list[str]]:
    """The page's answer of a rule's answers under each bootstrap seed (seed_answers'): the answer where they agree;
    else "at the rule's edge" with each reading, and lines saying which bound moves and how many seeds give each."""
    readings = Counter(answers)
    if len(readings) == 1:
        return answers[0], []
    said = " and ".join(f"**{reading}** under {count}" for reading, count in readings.items())
    return (f"at the rule's edge ({', or '.join(readings)})",
            [*lines, f"- So the answer is {said} of the {len(answers)} seeds ({answers[0]} under seed 0's, the "
                     "intervals printed): the bootstrap's own noise decides between them, and each reading stands."])


def by_rule(rule: Callable[[list], str], found: list, waiting: str, evidence: list[str],
            thresholds: list[float] | None = None) -> Answer:
    """A claim's Answer by its rule of found: `waiting` (pending) where runs are missing, else the rule's answer, or
    at the rule's edge (read) with its lines after the evidence."""
    if waiting:
        return Answer(waiting, evidence)
    answers, lines = seed_answers(rule, found, thresholds)
    answer, edge = read(answers, lines)
    return Answer(answer, [*evidence, *([""] if edge and evidence else []), *edge], {}, tuple(answers))


def claim_a(records: Records, baselines: list[str]) -> Answer:
    found, table = improvement_table(records, MAIN_TASKS, EE_AGENTS, baselines)
    return by_rule(above_half, found, pending(records, EE_AGENTS + baselines, MAIN_TASKS), table)  # all with CIs


def equivalence(records: Records, randoms: dict[str, float], agents: list[str], tasks: list[str]) -> Answer:
    """Is each agent about ppo_gasil's level on each task: the Welch 95% CI of the difference of mean final returns
    within ±EQUIVALENCE_MARGIN of ppo_gasil's gain over the random policy there?"""
    answer, lines, within, outside = pending(records, agents + ["ppo_gasil"], tasks), [], [], []
    for env in tasks:
        gasil = finals(records, env, "ppo_gasil")
        if len(gasil) < 2:  # Welch's interval needs two seeds a side
            lines.append(f"- {env}: ppo_gasil has {len(gasil)} seeds, too few for Welch's interval")
            continue
        margin = EQUIVALENCE_MARGIN * abs(gasil.mean() - randoms[env])
        lines.append(f"- {env}: margin ±{margin:.1f}: {EQUIVALENCE_MARGIN:.0%} of |ppo_gasil's mean final return "
                     f"{gasil.mean():.1f} - random's {randoms[env]:.1f}|")
        for agent in agents:
            ends = finals(records, env, agent)
            if len(ends) < 2:
                lines.append(f"  - {agent} - ppo_gasil: {len(ends)} seeds of {agent}, too few for Welch's interval")
                continue
            diff, low, high, p = welch(ends, gasil)
            within.append(-margin <= low and high <= margin)
            outside.append(low > margin or high < -margin)
            lines.append(f"  - {agent} - ppo_gasil: mean final return {diff:+.1f}, Welch 95% CI [{low:+.1f}, "
                         f"{high:+.1f}], p = {p:.2f} ({len(ends)} vs {len(gasil)} seeds)")
    if not answer:
        answer = "yes" if all(within) else "no" if any(outside) else "unclear"
    return Answer(answer, lines)


def claim_c(records: Records, randoms: dict[str, float], stds: dict[str, float]) -> Answer:
    lines, found, thresholds = [], [], []  # each CI with a threshold to lie below, or wholly above
    for env in FAILING_TASKS:
        threshold = randoms[env] + RANDOM_STDS * stds[env]
        cells = []
        for agent in plot.FIGURES["3"]:
            ends = finals(records, env, agent)
            if not len(ends):
                cells.append(f"{agent} no runs")
                continue
            low = high = float("nan")
            if len(ends) >= MIN_SEEDS_FOR_CI:
                low, high, _ = interval(ends)
                found.append(edge_label(Estimate((ends.mean(), low, high), "mean", (ends[:, None],)),
                                        f"the mean final return of {agent} on {env}"))
                thresholds.append(threshold)
            cells.append(f"{agent} {with_ci(ends.mean(), low, high, 1)}")
        lines.append(f"- {env}: fails below {threshold:.1f} (random {randoms[env]:.1f} + {RANDOM_STDS} × "
                     f"{stds[env]:.1f}); mean final return [95% CI]: " + "; ".join(cells))
    table = standing_at_end(records, FAILING_TASKS, plot.FIGURES["3"])
    if table:  # how an agent fails: as wide as it started, or narrow about a costly mean; living long or falling
        lines += ["", f"Where each stands at {STEPS // 1000}k, as in the table of where each policy stands below: its "
                  "entropy, its buffer's best and how many steps its episodes last in the last 10%.", "", *table]
    def rule(cis: list) -> str:
        below = [high < threshold for (_, _, high), threshold in zip(cis, thresholds)]
        return ("yes" if all(below) else "no" if any(low > threshold for (_, low, _), threshold in zip(cis, thresholds))
                else "unclear")
    return by_rule(rule, found, pending(records, plot.FIGURES["3"], FAILING_TASKS), lines, thresholds)


def at_or_above(found: list[tuple[float, float, float]]) -> str:
    """Claim (d)'s second part: no if any P(ee_first_exp > ee_interval) has a 95% CI below 0.5, yes if none does
    and every estimate is at least 0.5, else unclear."""
    return ("no" if any(high < 0.5 for _, _, high in found) else
            "yes" if all(estimate >= 0.5 for estimate, _, _ in found) else "unclear")


def claim_d(records: Records) -> Answer:
    found, table = improvement_table(records, ORDER_TASKS, ["ee_first_exp"], ["ee_interval"])
    waiting = pending(records, EE_AGENTS, ORDER_TASKS)
    if waiting:
        return Answer(waiting, table, {"second_part": waiting})
    orders, lines = seed_answers(at_or_above, found)  # the second part's; the first cannot be seen at 1M
    order, edge = read(orders, lines)
    answers = ["no" if each == "no" else "unclear" for each in orders]
    return Answer(read(answers, lines)[0], [*table, *([""] + edge if edge else [])], {"second_part": order},
                  tuple(answers))


def ablation_claim_a(records: Records) -> Answer:
    found, table = improvement_table(records, MAIN_TASKS, ABLATIONS[:-1], ABLATIONS[1:])
    return by_rule(above_half, found, pending(records, ABLATIONS, MAIN_TASKS), table)


def direct_claim_c(records: Records) -> Answer:
    found, table = improvement_table(records, MAIN_TASKS, [DIRECT[0]], [DIRECT[-1]])
    lines, out_of_order = [], []
    for env in MAIN_TASKS:
        ends = [finals(records, env, agent) for agent in DIRECT]
        means = [cell.mean() if len(cell) else None for cell in ends]
        cells = "; ".join(f"{agent} {mean:.1f}" if mean is not None else f"{agent} no runs"
                          for agent, mean in zip(DIRECT, means))
        if None in means:
            lines.append(f"- {env}: mean final return {cells}")
            continue
        pairs = [(i, j) for i in range(len(DIRECT)) for j in range(i + 1, len(DIRECT))]
        out_of_order.append(sum(means[j] > means[i] for i, j in pairs))
        lines.append(f"- {env}: mean final return {cells}; pairs of betas with the larger beta's mean above: "
                     f"{out_of_order[-1]} of {len(pairs)}")
    def rule(cis: list) -> str:
        ends_apart = above_half(cis)
        return ("yes" if ends_apart == "yes" and max(out_of_order) <= MAX_PAIRS_OUT_OF_ORDER else
                "no" if ends_apart == "no" else "unclear")
    return by_rule(rule, found, pending(records, DIRECT, MAIN_TASKS), [*lines, "", *table])


def direct_claim_d(records: Records) -> Answer:
    found, table = improvement_table(records, MAIN_TASKS, ["ee_first_exp"], DIRECT)
    return by_rule(above_half, found, pending(records, ["ee_first_exp"] + DIRECT, MAIN_TASKS), table)


def over_main_tasks(records: Records, agent: str, baseline: str, at: int | None = None) -> tuple[float, float, float]:
    """P(agent > baseline) over Hopper, Walker2d and HalfCheetah together (rliable's probability of improvement: the
    per-task chances averaged over the tasks), with its 95% stratified-bootstrap CI over 3 tasks x 5 v 5 seeds; with
    `at`, of their returns at that step (finals). Every seed of both must be in."""
    # Tasks in plot.py's (sorted) order: the same resamples as its aggregate's, so the page shows one CI for this P.
    x, y = (np.array([finals(records, env, who, at) for env in sorted(MAIN_TASKS)]).T for who in (agent, baseline))
    return edge_label(probability_with_ci(x, y), f"P({agent} > {baseline}) over the three tasks")


def versus_answer(records: Records, agent: str, baseline: str, at: int | None = None) -> Answer:
    """A question of ours (ee_adaptive's; ee_imitate_only's), against one baseline: over_main_tasks' P(agent >
    baseline) and its CI (with `at`, at that step)."""
    waiting = pending(records, [agent, baseline], MAIN_TASKS)
    if waiting:
        return Answer(waiting, [])
    together = over_main_tasks(records, agent, baseline, at)
    def rule(cis: list) -> str:
        (_, low, high), = cis
        return "beats it" if low > 0.5 else "falls short of it" if high < 0.5 else "level: no difference shown"
    return by_rule(rule, [together], waiting,
                   [f"- P({agent} > {baseline}) over the three tasks: {with_ci(*together, 2)} (3 tasks × 5 vs 5 "
                    "seeds)"])


def window_return(record: dict, start: int, end: int) -> float:
    """The mean of a run's episodic-return bins over steps (start, end] (nan with none), each bin the mean return of
    the episodes that end in it: bins start // size to end // size - 1, the window itself where the bin width
    divides its ends (the records' 10k steps, the windows' 50k and 100k)."""
    size = record["bin_steps"]
    values = [v for v in record["curves"]["episodic_return"][start // size:end // size] if v is not None]
    return float(np.mean(values)) if values else float("nan")


def span_return(record: dict, end: int) -> float:
    """The mean of a run's episodic-return bins over the last 10% of its first `end` steps (nan with none)."""
    return window_return(record, final_start(end), end)


def bin_ending_at(record: dict, name: str, end: int) -> float:
    """A record's curve's value in the bin ending at step `end`; nan where the curve or the bin has none."""
    value = record["curves"].get(name, [])[end // record["bin_steps"] - 1:][:1]
    return float(value[0]) if value and value[0] is not None else float("nan")


def standing(group: list[dict], ends: tuple[int, ...]) -> str:
    """A cell's table cells of where its policies stand: the entropy in the bins ending at each of `ends`, then the
    buffer's best at each, then how many steps an episode lasts over the run's last 10% (mean ± std over the seeds;
    `none logged` where no seed has the value)."""
    values = [np.array([bin_ending_at(r, name, end) for r in group]) for name in ("entropy", "buffer_return_max")
              for end in ends]
    lengths = np.array([final_steps(r["flags"]["total_timesteps"]) / r["final_episodes"] for r in group])
    return " | ".join(["none logged" if np.isnan(v).all() else mean_std(v, digits)
                       for v, digits in zip(values, [2] * len(ends) + [1] * len(ends))] + [mean_std(lengths, 0)])


def standing_at_end(records: Records, tasks: list[str], agents: list[str]) -> list[str]:
    """A table of where each agent's policies stand at the end (entropy, buffer's best, steps an episode) on these
    tasks, a row per cell with records; none where no cell has any."""
    rows = [f"| {env} | {agent} | {standing(group, (STEPS,))} |" for env in tasks for agent in agents
            if (group := cell_records(records, env, agent))]
    return [f"| task | agent | entropy at {STEPS // 1000}k | buffer's best at {STEPS // 1000}k | steps an episode, "
            "last 10% |", "|---|---|---|---|---|", *rows] if rows else []


def imitation_time(records: Records) -> list[str]:
    """ee_first_exp (and Fig. 4's ablations) after their imitation stage beside ppo_gasil after the same number of
    steps: did the exploration stage pay for the steps it took from imitation? With the buffer's best at the
    switch, rows per main task. The switch is the runs' own --explore-steps, so the table follows a changed default."""
    stages = {r["flags"]["explore_steps"] for env in MAIN_TASKS for agent in ABLATIONS
              for r in cell_records(records, env, agent)}
    if len(stages) > 1:
        raise SystemExit(f"error: the staged EE runs on the main tasks explore for different numbers of steps "
                         f"({', '.join(map(str, sorted(stages)))}); the same-imitation-time table needs one")
    if not stages:
        return ["## The same time in imitation: EE beside ppo_gasil", "", "No runs of ee_first_exp yet."]
    (switch,) = stages
    steps = STEPS - switch
    lines = [f"## The same time in imitation: EE at 1M beside ppo_gasil at {steps // 1000}k", "",
             f"Why claim (a) falls as it does. ee_first_exp explores for its first {switch:,} steps and imitates for "
             f"the other {steps:,}; ppo_gasil imitates from its first step. Were the exploration stage only a delay, "
             f"ee_first_exp at {STEPS:,} would be at ppo_gasil's level at {steps:,} (P near 0.5); above it, exploring "
             "bought more than the steps it cost. Fig. 4's ablations explore as long without RND (ee_no_exp: r_ext "
             "alone; ee_random_exp: uniformly random actions) and imitate as ee_first_exp does: beside it, they say "
             "how much of what the stage bought is RND's; ee_imitate_only imitates as they do from its first step, "
             f"so at {steps:,} it has imitated as long as they have at {STEPS:,}. The buffer's best "
             "(`charts/buffer_return_max`: the "
             f"external return of the best episode in the top-k buffer, in the bin ending at {switch:,}) says which "
             "filled the buffer better in those first steps. A return here is the mean of the records' 10k-step bins "
             "of `charts/episodic_return` over the span's last 10% (each bin the mean of its episodes), mean ± std "
             "over the seeds; P(A > B) as in the claims, with its 95% CI (rliable) where each has 5 seeds.", "",
             f"| task | agent | buffer's best at {switch // 1000}k | return after {steps // 1000}k steps of imitation "
             f"(ppo_gasil and ee_imitate_only: at {steps // 1000}k; staged EE: at {STEPS // 1000}k) "
             f"| P(> ppo_gasil at {steps // 1000}k) |",
             "|---|---|---|---|---|"]
    for env in MAIN_TASKS:
        gasil = cell_records(records, env, "ppo_gasil")
        gasil_return = np.array([span_return(r, steps) for r in gasil])[:, None]
        for agent, group, end in [("ppo_gasil", gasil, steps),
                                  ("ee_imitate_only", cell_records(records, env, "ee_imitate_only"), steps)] + [
                                     (a, cell_records(records, env, a), STEPS) for a in ABLATIONS]:
            if not group:
                continue
            at_switch = np.array([bin_ending_at(r, "buffer_return_max", switch) for r in group])
            agent_return = np.array([span_return(r, end) for r in group])[:, None]
            against = ("—" if agent == "ppo_gasil" else "no runs of ppo_gasil" if not gasil else
                       with_ci(*probability_with_ci(agent_return, gasil_return), 2))
            lines.append(f"| {env} | {agent} | {mean_std(at_switch, 1)} | {mean_std(agent_return[:, 0], 1)} | {against} |")
    lines += ["", "Where each policy stands at the switch and at the end: how wide it is, its entropy (`losses/entropy`, "
              "nats, of the Gaussian over the task's action dimensions); how good its buffer is, the buffer's best; "
              f"both the mean of the bins ending at {switch // 1000}k and at {STEPS // 1000}k. And how long its "
              "episodes last at the end: about the run's last 10% of steps over the count of episodes ending in them "
              "(Hopper and Walker2d end an episode when the body falls, at 1000 steps otherwise; HalfCheetah's all "
              "last 1000). Mean ± std over the seeds. A policy's entropy moves only by its gradient here (no entropy bonus), and a "
              "wider one pays more control cost (a term of every task's reward). `none logged`: no such value in "
              "that bin (no buffer in ppo and ppo_rnd; no policy update in ee_random_exp's exploration stage, its "
              "policy does not train while its actions are random, so it starts imitating at its first width, a std "
              "of 1 a joint).", "",
              f"| task | agent | entropy at {switch // 1000}k | at {STEPS // 1000}k | buffer's best at {switch // 1000}k "
              f"| at {STEPS // 1000}k | steps an episode, last 10% |", "|---|---|---|---|---|---|---|"]
    for env in MAIN_TASKS:  # every grid's agents: is EE's width in imitation RND's, its reward's, or its start's?
        for agent in dict.fromkeys(agent for grid in GRIDS.values() for agent in grid.agents):  # each agent once
            group = cell_records(records, env, agent)
            if group:
                lines.append(f"| {env} | {agent} | {standing(group, (switch, STEPS))} |")
    return lines


def evaluated_records(records: Records, env: str, agent: str) -> list[dict]:
    """The records of an agent's seeds on a task that hold the scripts' evaluation after training, in seed order."""
    return [record for record in cell_records(records, env, agent) if "eval_return" in record]


def evaluation(records: Records) -> list[str]:
    """Each agent's final policy taking its mean action: the scripts' deterministic evaluation after training beside
    its training episodes' final return, and P(> ppo_gasil) by evaluation, on every task of the grids. The claims
    are answered on training returns, as the paper's curves are drawn, and those pay for a policy's width (the
    table of where each policy stands, above, has the agents ending nats apart): would an answer move on the policy's mean?"""
    lines = ["## The final policy's mean action: deterministic evaluation", "",
             "Each run ends with `--eval-episodes` (10) episodes of its final policy taking its mean action, no "
             "sampling (the agent scripts' evaluation after training, from seeds 10,000 + i). The claims above read "
             "the training episodes, whose return pays for the policy's width: its sampled actions' noise and their "
             "control cost. Here, per seed the mean return of its evaluation episodes, mean ± std over the seeds "
             "evaluated, beside the final return of the same seeds' training; P(> ppo_gasil) compares evaluations, "
             "with its 95% CI (rliable) where each has 5 seeds evaluated. `not evaluated`: records of runs made "
             "before the scripts evaluated.", "",
             "| task | agent | seeds evaluated | final return (training) | evaluation (mean action) | "
             "P(> ppo_gasil), evaluation |", "|---|---|---|---|---|---|"]
    agents = dict.fromkeys(agent for grid in GRIDS.values() for agent in grid.agents)  # each agent once
    for env in GRIDS["fig3"].tasks:  # every grid's tasks
        gasil = np.array([r["eval_return"] for r in evaluated_records(records, env, REFERENCE)])
        for agent in agents:
            if not cell_records(records, env, agent):
                continue
            group = evaluated_records(records, env, agent)
            if not group:
                lines.append(f"| {env} | {agent} | 0 | — | not evaluated | — |")
                continue
            evaluated = np.array([r["eval_return"] for r in group])
            against = ("—" if agent == REFERENCE else "no evaluated runs of ppo_gasil" if not gasil.size else
                       with_ci(*probability_with_ci(evaluated[:, None], gasil[:, None]), 2))
            lines.append(f"| {env} | {agent} | {len(group)} | {mean_std(np.array([r['final_return'] for r in group]), 1)} "
                         f"| {mean_std(evaluated, 1)} | {against} |")
    return lines


def claim_section(title: str, intro: str, claims: list[Claim], page: Page) -> list[str]:
    """A heading and its paragraph, then each claim's heading, answer, rule and evidence."""
    lines = [f"## {title}", "", intro]
    for claim in claims:
        answer, rule, evidence = answered(claim, page)
        lines += ["", f"### {claim.heading}", "", f"Answer: **{answer}**.", "", f"Rule: {rule}", "", *evidence]
    return lines


def claims(records: Records, randoms: dict[str, float], stds: dict[str, float]) -> list[str]:
    intro = ("Each answer follows the rule stated with it, from the records above; it is `pending (k of n runs)` "
             "until every run the claim needs (its agents × tasks × seeds 1-5) is in, though its evidence shows what "
             "is in. P(A > B) is the probability of improvement on the task: the chance that a seed of A ends above "
             "a seed of B (ties half), with its 95% stratified-bootstrap CI (rliable, 2,000 resamples) where each "
             f"has 5 seeds. {EDGE_TEXT} Where an answer differs from the paper, [docs/discussion.md](discussion.md) "
             "(written by hand, not made here) says what the runs show and what could explain it.")
    page = Page(records, randoms, stds)
    return [*claim_section("Claims (paper Sec. 5.2)", intro, SEC_5_2, page), "", *imitation_time(records), "",
            *claim_section("Claims of Figs. 4 and 5 (paper Secs. 5.3-5.4)",
                           "As above, on Hopper, Walker2d and HalfCheetah; ee_first_exp and ppo_gasil are the "
                           "Fig. 3 grid's runs, not run again.", FIGS_4_5, page), "",
            *claim_section("Adaptive nu: does it match the paper's schedules without their constants? (ours)",
                           "ee_ppo.py --schedule adaptive (ours; not in the paper) beside the Fig. 3 grid's runs of "
                           "the two schedules, on Hopper, Walker2d and HalfCheetah.", ADAPTIVE, page), "",
            *claim_section("Imitation from the first step: EE's reward, or its staged start? (ours)",
                           "ee_ppo.py --schedule first_exp --explore-steps 0 (ee_imitate_only; not in the paper): "
                           "EE's imitation stage from the first step, nu = 0 throughout, its reward r_im alone (Eq. 7), "
                           "from the policy GASIL starts from, beside the Fig. 3 grid's runs. EE's imitation stage "
                           "differs from ppo_gasil in two ways, its reward (r_im alone, against GASIL's r_ext + alpha r_im, Eq. 6) "
                           "and its start (a policy that explored for 300k steps); this agent keeps the first and drops "
                           "the second. Level with ee_first_exp: the staged start adds nothing these runs can see; "
                           "short of it: the start matters. Against ppo_gasil: whether the reward alone beats GASIL's. "
                           "Answered on the three tasks of claim (a), where EE is said to win; its runs on Fig. 3's "
                           "other three tasks are in its figure and per-task table at the end of this page.",
                           IMITATE, page), "",
            *evaluation(records)]


def provenance(records: Records) -> list[str]:
    """Lines naming the commits and CPUs of the records, with their counts."""
    made = [record["provenance"] for record in records.values()]
    commits = Counter(where.get("commit", "unknown")[:7] for where in made)
    dirty = Counter(where.get("commit", "unknown")[:7] for where in made if where.get("dirty"))
    cpus = Counter(where.get("cpu", "unknown") for where in made)
    lines = ["- Commits: " + ", ".join(f"`{commit}` ({count} runs"
                                       + (f", {dirty[commit]} from a dirty tree" if dirty[commit] else "") + ")"
                                       for commit, count in commits.most_common()),
             "- Machines (CPU): " + ", ".join(f"{cpu} ({count} runs)" for cpu, count in cpus.most_common())]
    resumed_at = [resume["commit"][:7] for record in records.values() for resume in record.get("resumes", [])]
    every_commit = [commit for commit, _ in commits.most_common()]
    every_commit += sorted(set(resumed_at) - set(every_commit))
    if len(every_commit) > 1:
        lines.append("- More than one commit: the grids are to be run on one commit of the code. "
                     + agent_changes(every_commit))
    return lines + resumed_runs(records)


def cell_seeds(env: str, agent: str, seeds: list[int]) -> str:
    """'Hopper-v5 ppo seeds 1 2 3': a cell and some of its seeds, as the provenance lines name them."""
    return f"{env} {agent} seed{'s' if len(seeds) > 1 else ''} {' '.join(map(str, seeds))}"


def resumed_runs(records: Records) -> list[str]:
    """Lines naming the runs that were stopped and went on from their checkpoints (a cell's seeds together where
    they resumed at the same steps and commits), and how many records predate records.py noting it."""
    resumed = {}  # (env, agent, where) -> seeds
    for (env, agent, seed), record in sorted(records.items()):
        if record.get("resumes"):
            where = ", then ".join(f"{resume['step']:,} (at `{resume['commit'][:7]}`"
                                   + (", dirty tree" if resume["dirty"] else "") + ")" for resume in record["resumes"])
            resumed.setdefault((env, agent, where), []).append(seed)
    runs = sum(len(seeds) for seeds in resumed.values())
    lines = [f"- Stopped and resumed from their checkpoints: {runs} of {len(records)} runs" + (
        ". A resumed run's training state goes on, but its environments start afresh, so its episodes after the "
        "resume are not an uninterrupted run's: " + "; ".join(
            f"{cell_seeds(env, agent, seeds)} at step {where}"
            for (env, agent, where), seeds in resumed.items()) if runs else "")]
    unnoted = sum("resumes" not in record for record in records.values())
    if unnoted:
        lines.append(f"- {unnoted} records were made before scripts/records.py noted resumes: whether those runs "
                     "were stopped and resumed is not in them.")
    return lines


def started_over(store: Path) -> list[str]:
    """The line naming the runs begun again from step 0 (STORE/started_over.json), or none if the file is absent."""
    path = store / "started_over.json"
    if not path.exists():
        return []
    try:
        entries = json.loads(path.read_text())
        lost = [(entry["env"], entry["agent"], [int(seed) for seed in entry["seeds"]],
                 stopped_at(entry, str(entry["commit"])[:7])) for entry in entries]
    except (ValueError, KeyError, TypeError) as error:
        sys.exit(f"error: {path} is not a list of {{env, agent, seeds, lost_at_step, commit}} "
                 f"({type(error).__name__}: {error})")
    runs = sum(len(seeds) for _, _, seeds, _ in lost)
    return [f"- Started over from step 0: {runs} runs. Each was stopped with its checkpoint on a machine that went "
            "away, and ran again from the start on the next; the first run's steps are lost, and its record, if "
            "any, is the second run's: " + "; ".join(
                f"{cell_seeds(env, agent, seeds)}, the first run stopped {stopped}"
                for env, agent, seeds, stopped in lost)]


def stopped_at(entry: dict, commit: str) -> str:
    """Where a started-over run's first run stopped, what stepped it and at which commit, as started_over says it."""
    step, about = entry["lost_at_step"], entry.get("about_step")
    said = (f"at step {int(step):,}" if step is not None else f"at about step {int(about):,}" if about is not None
            else "at a step not recorded")
    backend = f" on {entry['env_backend']}'s envs" if "env_backend" in entry else ""
    noted = (f"; the exact step was not kept, the message of commit `{str(entry['noted_in'])[:7]}` gives it"
             if step is None and about is not None else "")
    return f"{said}{backend} (at `{commit}`{noted})"


def agent_changes(commits: list[str], repo: Path = REPO) -> str:
    """What `git diff --numstat` (in this repo) finds changed in the agent scripts and wrappers.py between the
    most common commit and each other one, so that a reader sees whether the runs are of the same code."""
    said = []
    for other in commits[1:]:
        diff = subprocess.run(["git", "-C", str(repo), "diff", "--numstat", commits[0], other, "--", *AGENT_FILES],
                              capture_output=True, text=True)
        if diff.returncode != 0:
            said.append(f"`{other}` is not in this clone's history: compare it with `{commits[0]}` by hand.")
            continue
        changed = [f"{path} (+{added} -{removed})" for added, removed, path in
                   (line.split("\t") for line in diff.stdout.splitlines())]
        said.append(f"From `{commits[0]}` to `{other}` the agent scripts and wrappers.py "
                    + (f"change in: {', '.join(changed)} (`git diff {commits[0]} {other} -- {' '.join(AGENT_FILES)}`)."
                       if changed else "are the same."))
    return " ".join(said)


def progress(records: Records, grid: Grid) -> list[str]:
    """A grid's runs done of its total, and its cells missing or short of seeds, a line per task."""
    done, total = runs_done(records, grid.agents, grid.tasks)
    if done in (0, total):
        return [f"- **{grid.title}**: {done} of {total} runs" + (", complete." if done else ".")]
    lines = [f"- **{grid.title}**: {done} of {total} runs; missing or short of seeds (agent: seeds present):"]
    for env in grid.tasks:
        seeds = {agent: [seed for seed in SEEDS if (env, agent, seed) in records] for agent in grid.agents}
        short = [f"{agent}: " + (" ".join(map(str, present)) or "none")
                 for agent, present in seeds.items() if len(present) < len(SEEDS)]
        if not any(seeds.values()):
            lines.append(f"  - {env}: no runs")
        elif short:
            lines.append(f"  - {env}: " + "; ".join(short))
    return lines


LATE = 0.8  # adaptive nu's write-up: a seed of ee_adaptive that explores (nu > 0.5 in a bin) after 80% of its steps


def late_exploration(records: Records, randoms: dict[str, float]) -> list[str]:
    """Each ee_adaptive seed on the main tasks: how much of the run it explored, whether it went back to
    exploring in the run's last 20%, and where it ended on the scale of 0 = the random policy, 1 = ee_first_exp's
    mean there; then the mean of that score for the seeds that did and those that did not. A split made after
    looking at the curves, to read them by: not a test."""
    lines = ["", f"Each ee_adaptive seed: the share of its steps spent exploring (bins of nu > 0.5), whether it explored "
             f"again after {LATE:.0%} of its steps, and its final return, also as (final - random) / (ee_first_exp's "
             "mean final - random) on its task (1 is ee_first_exp's level). A split made after looking at the "
             "curves, to read them by, not a test.", "",
             f"| task | seed | steps exploring | explores after {int(LATE * STEPS) // 1000}k | final | on ee_first_exp's scale |",
             "|---|---|---|---|---|---|"]
    scores = {True: [], False: []}
    for env in MAIN_TASKS:
        reference = finals(records, env, "ee_first_exp")
        for seed in SEEDS:
            if (env, "ee_adaptive", seed) not in records or not reference.size:
                continue
            record = records[(env, "ee_adaptive", seed)]
            score = (record["final_return"] - randoms[env]) / (reference.mean() - randoms[env])
            stages = "- | -"  # a record without a nu curve: not in the split
            if "nu" in record["curves"]:
                nu = np.array(record["curves"]["nu"], dtype=float)
                late = bool(np.nanmax(nu[int(LATE * len(nu)):]) > 0.5)
                scores[late].append(score)
                stages = f"{np.nanmean(nu > 0.5):.0%} | {'yes' if late else 'no'}"
            lines.append(f"| {env} | {seed} | {stages} | {record['final_return']:.1f} | {score:.2f} |")
    lines += [""] + [f"- Seeds that {'explore' if late else 'do not explore'} after {int(LATE * STEPS) // 1000}k: "
                     + (f"{len(scores[late])}, mean score {np.mean(scores[late]):.2f}" if scores[late] else "none")
                     for late in (True, False)]
    return lines


def grid_section(records: Records, name: str, grid: Grid, out: Path, random_path: Path,
                 randoms: dict[str, float]) -> list[str]:
    """A grid's figure and tables, drawn by scripts/plot.py into out.parent/results/."""
    lines = ["", f"## {grid.title}", ""]
    done, total = runs_done(records, grid.agents, grid.tasks)
    if not done:
        return lines + ["No runs yet."]
    every_run = {}  # (env, agent) -> runs, on the grid's tasks: the reference's too, to normalise by
    for (env, agent, _), record in sorted(records.items()):
        if env in grid.tasks:
            every_run.setdefault((env, agent), []).append(plot.record_run(record))
    title = (f"{grid.title}: {done} of {total} runs (seeds 1-5, 1M steps, episodic reward); "
             "mean and one std over the seeds")
    lines += [f"![{grid.title}](results/{name}.png)", ""]
    lines += plot.write_plot(every_run, grid.agents, out.parent / "results" / name, POINTS, title, REFERENCE, randoms,
                             random_path, grid.baselines, leave_out_unscaled=True, envs=grid.tasks)
    if name in OURS:  # does our agent match (or beat) the baselines it is for? task by task
        lines += ["", "Per task, the probability of improvement (95% CI where each has 5 seeds):", ""]
        lines += improvement_table(records, grid.tasks, [OURS[name]], grid.baselines)[1]
    if name == "adaptive":
        lines += late_exploration(records, randoms)
    if name == "imitate" and (table := standing_at_end(records, [env for env in grid.tasks if env not in MAIN_TASKS],
                                                       grid.agents)):
        lines += ["", f"On the other tasks, where each policy stands at {STEPS // 1000}k (on the main tasks: the table "
                  "of where each policy stands, above):", "", *table]
    return lines


# ======== The 3M-step grid's page: its five questions, its figure ========================================
def later_stages(record: dict) -> list[tuple[int, int, int]]:
    """An interval run's exploration stages after its first, as (start, end, following), read from its record's nu
    curve as the figures shade them (plot.exploring_spans): the stages its NuSchedule logged, so that the square
    wave is computed in one place, ee_ppo.py. following is the next stage's start, or after the last stage the run's
    end (its last bin's); a stage the run's end cuts short is none."""
    spans = plot.exploring_spans(*plot.record_curve(record, "nu"))
    run_end = record["bin_steps"] * len(record["curves"]["episodic_return"])
    return [(start, end, following) for (start, end), following in zip(spans[1:], [s for s, _ in spans[2:]] + [run_end])
            if end < run_end]


def interval_drops(records: Records) -> Answer:
    """Question 1, claim (d)'s first part: seed by seed, does ee_interval's return drop in each later exploration
    stage and climb after it?"""
    window = RULE_VALUES["WINDOW"]
    rows, counts, verdicts = [], [], {}
    for env in MAIN_TASKS + [SWIMMER]:
        group = cell_records(records, env, "ee_interval")
        shown, stage_counts = 0, {}  # stage -> [seeds that drop, seeds that climb]
        for record in group:
            seen = []
            for start, end, following in later_stages(record):
                before, late, after = (window_return(record, edge - WINDOW, edge) for edge in (start, end, following))
                drops, climbs = bool(late < before), bool(after > late)  # False where a window is nan
                stage = f"{plot.steps_text(start)}-{plot.steps_text(end)}"
                stage_counts.setdefault(stage, [0, 0])
                stage_counts[stage][0] += drops
                stage_counts[stage][1] += climbs
                seen.append(drops and climbs)
                rows.append(f"| {env} | {record['seed']} | {stage} | " + " | ".join(
                    "no episodes" if np.isnan(value) else f"{value:.1f}" for value in (before, late, after))
                    + f" | {'yes' if drops else 'no'} | {'yes' if climbs else 'no'} |")
            shown += bool(seen) and all(seen)
        if not group:
            continue
        verdict = ("shows it" if shown >= SHOWS else "does not show it" if shown <= SHOWS_NOT else "unclear")
        verdict = verdict if len(group) == len(SEEDS) else f"{len(group)} of {len(SEEDS)} seeds in"
        counts.append(f"- {env}: {shown} of {len(group)} seeds drop and climb in every later stage ("
                      + "; ".join(f"{stage}: {drop} drop, {climb} climb after" for stage, (drop, climb)
                                  in stage_counts.items()) + f"): **{verdict}**"
                      + (" (not in the answer)" if env not in MAIN_TASKS else ""))
        verdicts[env] = verdict
    answer = pending(records, ["ee_interval"], MAIN_TASKS)
    if not answer:
        main = [verdicts[env] for env in MAIN_TASKS]
        answer = ("yes" if all(v == "shows it" for v in main) else
                  "no" if "does not show it" in main else "unclear")
    table = [f"| task | seed | stage | return, the {window} before it | its last {window} | the {window} before the "
             "next stage (or the run's end) | drops | climbs after |", "|---|---|---|---|---|---|---|---|", *rows]
    return Answer(answer, [*counts, "", *table] if rows else ["No runs of ee_interval yet."])


def first_exp_at_or_above_3m(records: Records) -> Answer:
    """Question 2, claim (d)'s second part at 3M: the 1M rule (at_or_above) on the three tasks, with Swimmer's row
    shown once in, and P over the three tasks together."""
    found, table = improvement_table(records, MAIN_TASKS, ["ee_first_exp"], ["ee_interval"])
    if any(cell_records(records, SWIMMER, agent) for agent in EE_AGENTS):
        table += improvement_table(records, [SWIMMER], ["ee_first_exp"], ["ee_interval"])[1][2:]
    waiting, lines = pending(records, EE_AGENTS, MAIN_TASKS), []
    if not waiting:
        together = with_ci(*over_main_tasks(records, "ee_first_exp", "ee_interval"), 2)
        lines = [f"- P(ee_first_exp > ee_interval) over the three tasks: {together} (3 tasks × 5 vs 5 seeds)", ""]
    return by_rule(at_or_above, found, waiting, [*lines, *table])


def imitation_holds(records: Records, records_1m: Records, agent: str, baseline: str, page_1m: str) -> Answer:
    """Question 4 against one baseline: our 1M finding's question (versus_answer) at 3M, at 1M within the 3M runs,
    and, quoted, the 1M grid's answer (page_1m, its page, linked); does the 3M answer keep the 1M grid's?"""
    asked = [("At 3M steps (final returns)", versus_answer(records, agent, baseline)),
             (f"At 1M within these runs (each seed's bins over {final_start(STEPS):,}-{STEPS:,})",
              versus_answer(records, agent, baseline, at=STEPS)),
             (f"The 1M grid ([{page_1m}]({page_1m}#imitation-from-the-first-step-ees-reward-or-its-staged-start-ours)"
              ", its final returns)", versus_answer(records_1m, agent, baseline))]
    (at_3m, *_), _, (in_1m, *_) = (said for _, said in asked)
    lines = []
    for label, (said, evidence, _, _) in asked:  # each answer, its P, and where it is at the edge, why
        lines += [f"- {label}: **{said}**" + (f"; {evidence[0][2:]}" if evidence else ""),
                  *(f"  {line}" for line in evidence[2:])]
    if at_3m.startswith("pending"):
        answer = at_3m
    elif in_1m.startswith("pending"):
        answer = f"pending (the 1M grid: {in_1m.removeprefix('pending (')}"
    else:  # seed by seed: the 3M answer under a bootstrap seed against the 1M grid's under the same seed
        answer, edge = read(["holds" if now == then else "changes" for now, then in zip(asked[0][1].by_seed,
                                                                                       asked[2][1].by_seed)], [])
        if edge:  # an answer above is at its rule's edge: the finding is, under the seeds that put it either way
            lines += ["- At the rule's edge: under each bootstrap seed the finding holds where the 3M answer is the 1M "
                      "grid's under that seed, and changes where it is not.", *edge]
        lines += grids_differ(records, records_1m, [agent, baseline])
    if not at_3m.startswith("pending"):
        lines += ["", f"| task | P({agent} > {baseline}) at 3M | at 1M within these runs |", "|---|---|---|"]
        lines += [f"| {env} | {with_ci(*improvement(records, env, agent, baseline), 2)} | "
                  f"{with_ci(*improvement(records, env, agent, baseline, at=STEPS), 2)} |" for env in MAIN_TASKS]
    return Answer(answer, lines)


PROVENANCE = ["cpu", "python", "torch", "numpy", "gymnasium", "mujoco", "envpool"]  # what a record says made it


def grids_differ(records: Records, records_1m: Records, agents: list[str]) -> list[str]:
    """A line naming what else, by their records (provenance and --env-backend), the 3M runs of these agents on the
    main tasks differ in from the 1M grid's, beside the learning-rate schedule question 4's rule names."""
    def made(store: Records) -> dict[str, set[str]]:
        group = [record for env in MAIN_TASKS for agent in agents for record in cell_records(store, env, agent)]
        said = {key: {str(record["provenance"].get(key, "not recorded")) for record in group} for key in PROVENANCE}
        return {"env backend": {record["flags"].get("env_backend", "gymnasium") for record in group}, **said}
    then, now = made(records_1m), made(records)
    apart = [f"{key} {', '.join(sorted(then[key]))} against {', '.join(sorted(now[key]))}" for key in now
             if then[key] != now[key]]
    return [f"- Besides the learning-rate schedule, the 1M grid's runs of {and_list(agents)} on the three tasks and "
            f"these differ, by their records, in: {'; '.join(apart)}. Where the answer at 1M within these runs is not "
            "the 1M grid's, any of them may have moved it."] if apart else []


def figure_3m(records: Records, out: Path, randoms: dict[str, float], random_path: Path) -> list[str]:
    """The 3M grid's figure and plot.py's tables, drawn into out.parent/results/fig3_3m*: Fig. 3's layout, its
    tasks three panels a row, the exploration stages of both schedules shaded (plot.py shades an agent's where all
    its seeds explore over the same steps)."""
    lines = ["", "## Fig. 3 at 3M steps: the five agents, both schedules' exploration stages shaded", ""]
    (main, main_total), (swimmer, swimmer_total) = (runs_done(records, grid.agents, grid.tasks)
                                                    for grid in GRIDS_3M.values())
    if not main + swimmer:
        return lines + ["No runs yet."]
    every_run = {}  # (env, agent) -> runs
    for (env, agent, _), record in sorted(records.items()):
        every_run.setdefault((env, agent), []).append(plot.record_run(record))
    title = (f"Fig. 3 at 3M steps: {main} of {main_total} runs on Hopper, Walker2d and HalfCheetah, {swimmer} of "
             f"{swimmer_total} on Swimmer (seeds 1-5, 3M steps, episodic reward); mean and one std over the seeds")
    lines += ["![Fig. 3 at 3M steps](results/fig3_3m.png)", "",
              "Shaded: the exploration stages, ee_interval's 0-250k, 1M-1.25M and 2M-2.25M and ee_first_exp's 0-300k "
              "at the scripts' defaults, read from the runs' nu. The 1M grid's Fig. 3, other runs, is another file "
              "(results/fig3.png), with its steps to 1M.", ""]
    return lines + plot.write_plot(every_run, AGENTS_3M, out.parent / "results" / "fig3_3m", POINTS_3M, title,
                                   REFERENCE, randoms, random_path, BASELINES_3M, leave_out_unscaled=True,
                                   envs=MAIN_TASKS + [SWIMMER])


def page_3m(store: Path, records: Records, left_out: int, out: Path, page_1m: str, randoms: dict[str, float],
            random_path: Path, records_1m: Records, command: str) -> list[str]:
    """The 3M grid's page (out: its path, beside the 1M page named page_1m) from its records, read from store
    (left_out: the others there): every heading names the horizon."""
    lines = ["# Results at 3M steps: Fig. 3's agents over the interval schedule's three periods", "",
             f"Made by `{command}`, which writes [{page_1m}]({page_1m}) (the 1M grids) and this page beside it, from "
             f"the compact records (scripts/records.py) under `{store}`: {len(records)} of the grid below (seeds 1-5, "
             f"{STEPS_3M:,} steps, episodic reward; scripts/campaign_3m.plan), and {left_out} others left out (other "
             "agents, tasks, seeds or run lengths). The 1M grids' records are not read here, but for the 1M grid's "
             "answer that question 4 quotes, nor these there. These are new runs, not the 1M grid's extended: the "
             "learning rate anneals to 0 over a run's own length, so a 3M run's first 1M steps are not a 1M run's.", ""]
    backends = Counter(record["flags"].get("env_backend", "gymnasium") for record in records.values())
    lines += (provenance(records) + ["- Environments stepped by (the runs' --env-backend): " + ", ".join(
        f"{backend} ({count} runs)" for backend, count in backends.most_common())] if records else
              ["- No records yet."]) + started_over(store)
    lines += ["", "## Progress at 3M steps", ""]
    for grid in GRIDS_3M.values():
        lines += progress(records, grid)
    intro = ("Each rule was written before the grid's first run. Each answer follows its rule from the records above, "
             "and is `pending (k of n runs)` until every run it needs (its agents × Hopper, Walker2d and HalfCheetah "
             "× seeds 1-5) is in, though its evidence shows what is in. P(A > B) is the probability of improvement, "
             f"as on [{page_1m}]({page_1m}): the chance that a seed of A ends above a seed of B on the task (ties "
             f"half), with its 95% stratified-bootstrap CI (rliable, 2,000 resamples) where each has 5 seeds. "
             f"{EDGE_TEXT} What the longer runs change in the 1M answers: [discussion.md](discussion.md#at-3m-steps), "
             "written by hand.")
    lines += ["", *claim_section("Questions at 3M steps", intro, QUESTIONS_3M,
                                 Page(records, records_1m=records_1m, page_1m=page_1m))]
    return lines + figure_3m(records, out, randoms, random_path)


# ======== A grid drawn from its data: the exploration grid's page (scripts/grid_explore.py) ================
# Its tasks, agents, seeds, steps, questions and rules' texts are scripts/grid_explore.py's, committed before its
# first run; what is here is how each question's rule reads the records (EXPLORE_ANSWERS, by the question's id),
# and the page that every such grid gets: provenance, progress, its terms, each question's rule and answer, and a
# figure per task. The questions but Q1 compare agents pair by pair on each task (P(A > B) with its CI, as the
# other pages), answer each task by the rule, then the grid from the tasks' answers (PerTask).
EXPLORE = Grid("The exploration grid: EE and its baselines on three sparse-reward tasks", grid_explore.AGENTS,
               grid_explore.TASKS, grid_explore.BASELINES)
POINTS_EXPLORE = grid_explore.STEPS // 20_000  # step bins per curve: 20k steps each, as the other figures'


class PerTask(NamedTuple):
    """A question answered task by task: on each task P(agent > baseline) for each agent and baseline (improvement_table's
    order: by agent, then baseline) and `on_task` of them; then `over_tasks` of the tasks' answers (task -> answer)."""
    agents: list[str]
    baselines: list[str]
    on_task: Callable[[list], str]
    over_tasks: Callable[[dict[str, str]], str]


def reading(chance: tuple[float, float, float]) -> str:
    """A P(A > B)'s reading by the grid's terms: above 0.5 (A beats B), below (B beats A), or neither."""
    return "above" if chance[1] > 0.5 else "below" if chance[2] < 0.5 else "neither"


def beats_every_baseline(cis: list) -> str:
    """Q2 on a task: yes if a schedule's P over each baseline is above 0.5, no if each schedule is below on one."""
    three = len(grid_explore.BASELINES)  # cis: each schedule's P over each baseline, schedule by schedule
    per_schedule = [[reading(ci) for ci in cis[i:i + three]] for i in range(0, len(cis), three)]
    return ("yes" if any(all(r == "above" for r in rs) for rs in per_schedule) else
            "no" if all("below" in rs for rs in per_schedule) else "unclear")


def yes_no_unclear(cis: list) -> str:
    """One P on a task: yes above 0.5, no below, else unclear (Q4 and Q5)."""
    return {"above": "yes", "below": "no", "neither": "unclear"}[reading(cis[0])]


def yes_on_one_task(answers: dict[str, str]) -> str:
    """Q2 and Q4 over the tasks: yes if yes on at least one, no if no on every one, else unclear."""
    said = list(answers.values())
    return "yes" if "yes" in said else "no" if all(a == "no" for a in said) else "unclear"


def yes_and_no_apart(answers: dict[str, str]) -> str:
    """Q5 over the tasks: yes if yes on one and no on none, no if no on one and yes on none, else unclear."""
    said = set(answers.values())
    return "yes" if "yes" in said and "no" not in said else "no" if "no" in said and "yes" not in said else "unclear"


def tasks_of_each(answers: dict[str, str]) -> str:
    """Q3 over the tasks: the tasks where the finding holds and those where it stops holding."""
    return "; ".join(f"{verdict} on {and_list(tasks)}" for verdict in ("holds", "stops holding")
                     if (tasks := [task for task, said in answers.items() if said == verdict]))




def per_task_answer(records: Records, question: PerTask) -> Answer:
    """A PerTask question's answer: each task's (pending while its runs are not all in, at its rule's edge where the
    bootstrap's noise decides it), then the grid's from them under each bootstrap seed, and the table of P."""
    lines, table, by_seed = [], [], {}
    for env in EXPLORE.tasks:
        found, rows = improvement_table(records, [env], question.agents, question.baselines)
        said = by_rule(question.on_task, found, pending(records, question.agents + question.baselines, [env]), [])
        lines += [f"- {env}: **{said.answer}**", *(f"  {line}" for line in said.evidence)]
        table = (table or rows[:2]) + rows[2:]  # the header once, then each task's rows
        if said.by_seed:
            by_seed[env] = said.by_seed
    waiting = pending(records, question.agents + question.baselines, EXPLORE.tasks)
    if waiting:
        return Answer(waiting, [*lines, "", *table])
    answer, edge = read([question.over_tasks({env: by_seed[env][seed] for env in EXPLORE.tasks})
                         for seed in range(len(EDGE_SEEDS))], [])  # edge: how many seeds give each reading
    return Answer(answer, [*lines, *edge, "", *table])


def success_rates(records: Records, env: str, agent: str) -> np.ndarray:
    """The final success rates of an agent's seeds on a task, in seed order; a record without one (made before
    records.py kept it) ends the program with a one-line error, rather than counting as a seed that never found it."""
    group = cell_records(records, env, agent)
    if missing := [record["seed"] for record in group if "final_success_rate" not in record]:
        sys.exit(f"error: the records of {agent} on {env}, seeds {' '.join(map(str, missing))}, have no "
                 "final_success_rate: remake them with scripts/records.py, which keeps a sparse task's success rate")
    return np.array([record["final_success_rate"] for record in group])


def solvers(records: Records, randoms: dict) -> Answer:
    """Q1: on each task, each agent's seeds that find the reward and that solve the task, and what the agent does by
    the rule; the random and stand-still policies' figures beside them."""
    find, solve, enough = (grid_explore.RULE_VALUES[name] for name in ("FIND_RATE", "SOLVE_RETURN", "SOLVING_SEEDS"))
    answers, lines = [], []
    for env in EXPLORE.tasks:
        lines += ["", f"{env}:", "", "| agent | seeds | final return, mean ± std | final success rate, mean ± std | "
                  "seeds that find the reward | seeds that solve it | the agent |", "|---|---|---|---|---|---|---|"]
        said = {}
        for agent in EXPLORE.agents:
            ends, rates = finals(records, env, agent), success_rates(records, env, agent)
            if not len(ends):
                lines.append(f"| {agent} | 0 | — | — | — | — | no runs |")
                continue
            found, solved = int((rates >= find).sum()), int((ends >= solve).sum())
            said[agent] = ("solves it" if solved >= enough else "fails to find the reward" if not found else
                           "does not solve it")
            lines.append(f"| {agent} | {len(ends)} | {mean_std(ends, 1)} | {mean_std(rates, 2)} | {found} | {solved} | "
                         + (said[agent] if len(ends) == len(SEEDS) else f"{len(ends)} of {len(SEEDS)} seeds in") + " |")
        for name, figures in (("random policy", randoms[env]), ("stand-still policy", randoms[env].get("zero"))):
            lines.append(f"| {name} | — | " + (f"{figures['return']:.1f} ± {figures['std']:.1f} ({figures['episodes']} "
                                                f"episodes) | {figures['success_rate']:.2f} | — | — | — |"
                                                if figures else "not stored | — | — | — | — |"))
        waiting = pending(records, EXPLORE.agents, [env])
        solving, missing = ([agent for agent, verdict in said.items() if verdict == wanted]
                            for wanted in ("solves it", "fails to find the reward"))
        answers.append(f"{env}: " + (waiting or ("solved by " + (and_list(solving) if solving else "none"))
                                     + (f", the reward not found by {and_list(missing)}" if missing else "")))
    return Answer("; ".join(answers), lines[1:])


EXPLORE_ANSWERS: dict[str, PerTask | Callable] = {  # by the question's id
    "Q1": solvers,
    "Q2": PerTask(grid_explore.EE_AGENTS, grid_explore.BASELINES, beats_every_baseline, yes_on_one_task),
    "Q3": PerTask(["ee_imitate_only"], grid_explore.EE_AGENTS,
                  lambda cis: "stops holding" if "below" in map(reading, cis) else "holds", tasks_of_each),
    "Q4": PerTask(["ee_interval"], ["ee_first_exp"], yes_no_unclear, yes_on_one_task),
    "Q5": PerTask(["ee_first_exp"], ["ee_random_exp"], yes_no_unclear, yes_and_no_apart),
}


def terms() -> list[str]:
    """The terms the grid's rules share, as scripts/grid_explore.py's docstring words them (committed with them)."""
    text = grid_explore.__doc__.split("Terms the rules share")[1]
    return ["Terms the rules share" + text.rstrip()]


def explore_figures(records: Records, out: Path) -> list[str]:
    """A figure per task, drawn into out.parent/results/explore_{task}.png: return and success rate beside each
    other, each agent's mean and one std over its seeds (clipped to the metric's range: returns of 0 or more, rates
    of 0 to 1), and the EE agents' exploration stages shaded where all their seeds explore over the same steps
    (read from the runs' nu: ee_ppo.py's NuSchedule, the square wave's one place)."""
    lines = ["", "## A figure per task: return and success rate", "",
             "Each curve is an agent's mean over its seeds, with a band of one std clipped to what its metric can take "
             "(a return of 0 or more, a rate from 0 to 1).", ""]
    for env in EXPLORE.tasks:
        by_agent = {agent: cell_records(records, env, agent) for agent in EXPLORE.agents}
        done, total = runs_done(records, EXPLORE.agents, [env])
        lines += [f"### {env}", ""]
        if not done:
            lines += ["No runs yet.", ""]
            continue
        panels = [(label, label, {agent: [plot.record_run(r, curve, final) for r in group]
                                  for agent, group in by_agent.items() if group}, band_range)
                  for label, curve, final, band_range in (
                      ("episodic return", "episodic_return", "final_return", (0, None)),  # every reward is 0 or more
                      ("success rate", "success_rate", "final_success_rate", (0, 1)))]
        name = f"explore_{file_safe_id(env)}"
        title = (f"{env}: {done} of {total} runs (seeds 1-5, {grid_explore.STEPS // 1_000_000}M steps, episodic "
                 "reward); mean and one std over the seeds")
        _, switches = plot.draw_panels(panels, EXPLORE.agents, out.parent / "results" / name, POINTS_EXPLORE, title)
        prefix = "- episodic return "  # draw_panels names a switch by its panel's title: each agent's once here
        switches = [line.replace(prefix, "- ") for line in switches if line.startswith(prefix)]
        lines += [f"![{env}](results/{name}.png)", "",
                  *(["Stage switches (explore -> imitate ↓, imitate -> explore ↑; where nu crosses 0.5, to 10k "
                     "steps), the stages shaded where all of an agent's seeds share them:", *switches, ""]
                    if switches else [])]
    return lines


def page_explore(store: Path, records: Records, left_out: int, out: Path, page_1m: str, randoms: dict,
                 command: str) -> list[str]:
    """The exploration grid's page from its records (read from store; left_out: the others there), every part drawn
    from scripts/grid_explore.py's data."""
    lines = [f"# Results: {EXPLORE.title}", "",
             f"Made by `{command}`, which writes [{page_1m}]({page_1m}) (the 1M grids) and this page beside it, from "
             f"the compact records (scripts/records.py) under `{store}`: {len(records)} of the grid below (seeds "
             f"{SEEDS[0]}-{SEEDS[-1]}, {grid_explore.STEPS:,} steps, episodic reward; scripts/campaign_explore.plan), "
             f"and {left_out} others left out. Its tasks, agents, questions and rules are scripts/grid_explore.py's, "
             "committed before the grid's first run; its plan, scripts/campaign_explore.plan, says how it was priced "
             "and why it steps Gymnasium's environments.", ""]
    lines += (provenance(records) if records else ["- No records yet."]) + started_over(store)
    lines += ["", "## Progress", "", *progress(records, EXPLORE), "", "## Questions", "", *terms(),
              "", f"Each answer follows its rule from the records above; it is `pending (k of n runs)` until every run "
              f"it needs is in, though its evidence shows what is in. {EDGE_TEXT} What these tasks change in the "
              "story: [discussion.md](discussion.md#where-exploration-is-the-problem), written by hand."]
    for question in grid_explore.QUESTIONS:
        answer = EXPLORE_ANSWERS[question["id"]]
        answer, evidence, *_ = (per_task_answer(records, answer) if isinstance(answer, PerTask) else
                                answer(records, randoms))
        lines += ["", f"### {question['id']}. {question['heading']}", "", f"Answer: **{answer}**.", "",
                  "Rule: " + question["rule"].format(**grid_explore.RULE_VALUES), "", *evidence]
    return lines + explore_figures(records, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", type=Path, help="the results store, e.g. results/")
    parser.add_argument("--out", type=Path, default=Path("docs/results.md"), help="the document to write")
    parser.add_argument("--random-returns", type=Path, default=Path("results/random_returns.json"),
                        help="each task's random-policy return and std (from scripts/random_policy.py --out)")
    args = parser.parse_args()
    if not args.store.is_dir():
        sys.exit(f"error: no such folder: {args.store}")

    tasks = sorted({env for grid in GRIDS.values() for env in grid.tasks})
    # Before anything is written: a missing random-policy return ends the program here.
    random_table = plot.random_entries(args.random_returns, tasks + EXPLORE.tasks, ("return", "std"))
    randoms, stds = ({env: float(random_table[env][key]) for env in tasks} for key in ("return", "std"))
    randoms_explore = {env: random_table[env] for env in EXPLORE.tasks}
    records, left_out = load_records(args.store)
    records_3m, left_out_3m = load_records(args.store / STORE_3M, GRIDS_3M, STEPS_3M)
    command = shlex.join(["python", "scripts/report.py", *sys.argv[1:]])
    out_3m = args.out.with_name(f"{args.out.stem}_3m{args.out.suffix}")  # the 3M grid's page, beside this one
    out_explore = args.out.with_name(f"{args.out.stem}_explore{args.out.suffix}")  # the exploration grid's
    lines = ["# Results: the paper's Figs. 3-5, adaptive nu and imitation from the first step", "",
             f"Made by `{command}` from the compact records (scripts/records.py) under `{args.store}`: "
             f"{len(records)} of the grids below (seeds 1-5, {STEPS:,} steps, episodic reward), and {left_out} others "
             "left out (other agents, tasks, seeds or run lengths; records in a sub-folder, such as parity/, are "
             "another study's and not read).", "",
             f"The 3M-step grid, its records under `{args.store / STORE_3M}`, has its own page made by the same "
             f"command: [{out_3m.name}]({out_3m.name}). So has the exploration grid (sparse-reward tasks, "
             f"{grid_explore.STEPS // 1_000_000}M steps), its records under `{args.store / grid_explore.STORE}`: "
             f"[{out_explore.name}]({out_explore.name}).", ""]
    lines += (provenance(records) if records else ["- No records yet."]) + started_over(args.store)
    lines += ["", "## Progress", "", "Each grid counts the runs it shares with Fig. 3's (ee_first_exp, ee_interval and "
              "ppo_gasil on Hopper, Walker2d and HalfCheetah), which are run once.", ""]
    for grid in GRIDS.values():
        lines += progress(records, grid)
    lines += ["", *claims(records, randoms, stds)]
    for name, grid in GRIDS.items():
        lines += grid_section(records, name, grid, args.out, args.random_returns, randoms)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out}: {len(records)} runs of the grids, {left_out} other records left out")
    lines_3m = page_3m(args.store / STORE_3M, records_3m, left_out_3m, out_3m, args.out.name, randoms,
                       args.random_returns, records, command)
    out_3m.write_text("\n".join(lines_3m) + "\n", encoding="utf-8")
    print(f"wrote {out_3m}: {len(records_3m)} runs of the 3M grid, {left_out_3m} other records left out")
    store_explore = args.store / grid_explore.STORE
    records_explore, left_out_explore = load_records(store_explore, {"explore": EXPLORE}, grid_explore.STEPS)
    lines_explore = page_explore(store_explore, records_explore, left_out_explore, out_explore, args.out.name,
                                 randoms_explore, command)
    out_explore.write_text("\n".join(lines_explore) + "\n", encoding="utf-8")
    print(f"wrote {out_explore}: {len(records_explore)} runs of the exploration grid, {left_out_explore} other "
          "records left out")


if __name__ == "__main__":
    main()
