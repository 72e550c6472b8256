"""The exploration grid: EE on sparse-reward tasks that ppo.py cannot solve, and the questions it is run to answer.

Data, not code: what the grid runs (TASKS x AGENTS x SEEDS, STEPS each; scripts/campaign_explore.plan runs it) and
its questions, each with the rule that answers it (QUESTIONS; a rule's {NAME}s are the constants below). They were
written and committed before the grid's first run, so that no rule was chosen after its numbers were seen; a
change to them after that is a change of the study and is said on its page. Its page, docs/results_explore.md,
made by `python scripts/report.py results --out docs/results.md`, prints each question, its rule and its answer.

Terms the rules share (the project's, as on the MuJoCo pages):
- a seed's final return: the mean dense return of the episodes that end in its run's last 10% of steps
  (scripts/records.py, final_return); its final success rate: the share of those episodes that succeed, by the
  task's success rule (wrappers.py, SUCCESS: an episode succeeds if any of its steps pays a reward);
- P(A > B) on a task: the probability of improvement over the 5 x 5 pairs of A's and B's seeds' final returns
  (a tie counts a half), with its 95% stratified-bootstrap interval (scripts/stats.py, probability_with_ci: rliable's
  method, seeds resampled within each agent). "A beats B" means the interval lies above 0.5, "B beats A" below it;
  otherwise no difference is shown, which at 5 seeds a task is not a finding that they are the same;
- every seed counts: 5 a cell, none left out; a run that fails or is started over is run again from step 0 and
  reported on the page, and a stopped run resumes from its checkpoint (its record lists the resume).
"""

STORE = "explore"  # results/explore/{task}/{agent}/seed{S}.json (the task's file-safe name: wrappers.file_safe_id)
TASKS = ["dm_control/cartpole-swingup_sparse-v0", "dm_control/pendulum-swingup-v0", "ee-rl/SparseHalfCheetah-v5"]
AGENTS = ["ppo", "ppo_rnd", "ppo_gasil", "ee_interval", "ee_first_exp", "ee_imitate_only", "ee_random_exp"]
SEEDS = [1, 2, 3, 4, 5]
STEPS = 2_000_000  # two periods of ee_interval's square wave (1M each), so it has a later exploration stage
EE_AGENTS = ["ee_interval", "ee_first_exp"]
BASELINES = ["ppo", "ppo_rnd", "ppo_gasil"]

# Every task pays at most 1 a step over 1,000-step episodes, so a return is the number of steps spent in the target.
SOLVE_RETURN = 500  # a seed solves a task: final return >= this, half of an episode's steps in the target
FIND_RATE = 0.5  # a seed finds the reward: final success rate >= this, half of its final episodes reach the target
SOLVING_SEEDS = 3  # an agent solves a task: at least this many of its 5 seeds solve it

QUESTIONS = [
    {"id": "Q1", "heading": "Which agents solve each task?",
     "rule": "for each task and agent, the number of its 5 seeds that find the reward (final success rate >= "
             "{FIND_RATE}) and the number that solve the task (final return >= {SOLVE_RETURN}); the agent solves the "
             "task if at least {SOLVING_SEEDS} of its 5 seeds solve it, fails to find it if none finds the reward. "
             "The random and stand-still policies' figures (scripts/random_policy.py) stand beside them."},
    {"id": "Q2", "heading": "Does EE (either schedule) beat PPO, PPO + RND and PPO + GASIL here?",
     "rule": "on each task, a schedule (ee_interval, ee_first_exp) beats the three if P(schedule > B) lies above 0.5 "
             "for each of B = ppo, ppo_rnd, ppo_gasil, and is beaten if any of the three beats it (P below 0.5). "
             "yes on a task if either schedule beats all three; no if both schedules are beaten; else unclear. The "
             "answer is given task by task, and is yes for the grid if it is yes on at least one task, no if it is "
             "no on every task, else unclear."},
    {"id": "Q3", "heading": "Our finding's boundary: does imitation from the first step still match or beat EE here?",
     "rule": "on each task, P(ee_imitate_only > schedule) for each schedule: ee_imitate_only beats the schedule if it "
             "lies above 0.5, falls short of it if below 0.5, else no difference is shown. The finding (on MuJoCo, "
             "imitation alone matches or beats EE) stops holding on a task where ee_imitate_only falls short of "
             "either schedule, and holds where it falls short of neither; the answer names the tasks of each."},
    {"id": "Q4", "heading": "The paper's conjecture: does EE_interval beat EE_first_exp on any of these tasks?",
     "rule": "on each task, P(ee_interval > ee_first_exp): yes if it lies above 0.5 on at least one task; no if it "
             "lies below 0.5 on every task (EE_first_exp beats it everywhere); else unclear."},
    {"id": "Q5", "heading": "Fig. 4 here: does RND's exploration stage beat random actions?",
     "rule": "on each task with ee_random_exp's runs, P(ee_first_exp > ee_random_exp) (the same schedule, its "
             "exploration stage's actions from the policy trained on r_ext + r_exp, or uniformly random): yes on the "
             "task if it lies above 0.5, no if below 0.5 (random actions beat RND), else unclear; yes for the grid "
             "if yes on at least one task and no on none, no if no on at least one task and yes on none, else "
             "unclear."},
]
RULE_VALUES = {"SOLVE_RETURN": SOLVE_RETURN, "FIND_RATE": FIND_RATE, "SOLVING_SEEDS": SOLVING_SEEDS}
