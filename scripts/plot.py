"""Learning curves and a results table from TensorBoard logs, in the layout of the paper's Figures 3-5.

    python scripts/plot.py sweeps/main/runs --out docs/fig3 --figure 3    # the five agents
    python scripts/plot.py sweeps/main/runs --out docs/fig4 --figure 4    # the exploration-stage ablations
    python scripts/plot.py sweeps/main/runs --out docs/fig5 --figure 5    # direct mixing, beta 1..16
    python scripts/plot.py runs --out docs/mine --agents ppo ee_first_exp # any agents, in this order

Reads every run directory under the given folders (named `{env}__{agent}__{seed}__{time}`, as the
agent scripts name them; the agent is the run's --exp-name, which scripts/sweep.sh sets) and every
compact record (`*.json`, from scripts/records.py), groups runs by (env, agent), and averages
`charts/episodic_return` over the episodes that end in each of --points equal bins of steps, carrying
the last value over an empty bin (a record's curve is already binned: its bins are read as episodes at
their ends). One panel per env, three to a row (in the order of --envs, else by name), shows, per agent, the
mean over seeds with a band of one std, and one legend below the panels serves them all. It writes
OUT.png, and OUT.csv and OUT.md with, per env and agent: the seed count, the final return (each seed's
mean over the episodes in its last 10% of steps) as mean ± std (ddof 1) over seeds, each seed's final,
and an interval where one means something: with 5 or more seeds a 95% stratified-bootstrap CI of the
mean (rliable, 2,000 resamples, fixed random state); with 2 to 4 the range of the seeds, labelled so,
as a bootstrap of so few values is no 95% interval; with 1 none.

Stage switches of the EE agents (the paper's Fig. 3 marks them): a run's switches are where its nu curve
(`charts/nu`, each rollout's fraction of exploration-stage transitions; a record's `curves.nu`, its bins
read at their ends) crosses 0.5 between consecutive logged points, at the first point on the new side:
explore -> imitate (↓) from >= 0.5 to < 0.5, imitate -> explore (↑) the other way. On the agent's panel:
where all its seeds switch at the same steps (the interval and first_exp schedules), its exploration stages
are shaded, each logged point standing for the steps since the one before it (a record's bin, a rollout), so
that first_exp's stage ends at 300k, not at the first point past it; in the agent's colour, or in grey
where several agents explore over the same steps (Fig. 4's three). Where its seeds differ (adaptive), a tick
near the panel's bottom edge for each switch of each seed, in its colour. OUT.md says the switches, below
the per-task table: a line per env and agent that switches, its steps to 10k, once for all seeds where they
are the same.

Across tasks (OUT.md's second table, OUT_aggregate.csv), with runs on two or more tasks: per agent, the
IQM of its normalised scores over its tasks and seeds, and for each EE agent (`ee_*`) not among the
--baselines its probability of improvement over each baseline plotted with it (ppo, ppo_rnd, ppo_gasil by
default; e.g. `--baselines ee_first_exp` to compare ee_adaptive with it), with a 95% stratified-bootstrap
CI (rliable, 2,000 resamples, fixed random state) when each of its tasks has 5 or more seeds of each
agent compared (else the interval is omitted, and said so, as per env). A seed's normalised score on a task is
(final - random) / (reference - random): random is the uniformly random policy's return on the task
(--random-returns: the table `scripts/random_policy.py --out` writes, which results/random_returns.json
is for the MuJoCo tasks), reference the mean final return of the --reference agent (ppo) on the task in
the data read, plotted or not. So 0 is random and 1 is our PPO: a scale that is the same in every
figure, as no other agent moves it (a best-agent reference would rescale everyone when an agent is added,
and pin the best near 1), taken from runs of the same length, reward setting and code, which published
reference scores are not. (scripts/report.py passes ppo_gasil: episodic PPO ends below random on
HalfCheetah-v5.) The IQM drops the top and bottom quarter of scores, so a task where PPO only
just beats random (a large scale) does not swamp it, and the probability of improvement compares seeds
task by task, where no scale enters. A task without the reference's runs is left out, and said so; one
where the reference does not beat random has no scale: an error (scripts/report.py, which reports whatever
runs are in, leaves it out and says so). Where an agent's seed counts differ
across its tasks, each task gives its lowest n seeds, n the smallest count, as the bootstrap needs as
many runs on each task.
"""

import argparse
import csv
import json
import sys
import textwrap
from collections import defaultdict
from pathlib import Path

import matplotlib
import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

matplotlib.use("Agg")  # headless: no display needed
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_hex  # noqa: E402
from matplotlib.ticker import EngFormatter, MaxNLocator  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from records import RUN_NAME, env_id_of, final_return  # noqa: E402
from stats import MIN_SEEDS_FOR_CI, bootstrap_ci, interval, iqm, probability_of_improvement  # noqa: E402

TAG = "charts/episodic_return"
NU = "charts/nu"  # the EE agents' fraction of exploration per rollout: 1 exploring, 0 self-imitation
# The agents of the paper's figures, by the names scripts/sweep.sh gives them.
FIGURES = {
    "3": ["ppo", "ppo_rnd", "ppo_gasil", "ee_interval", "ee_first_exp"],
    "4": ["ee_first_exp", "ee_no_exp", "ee_random_exp"],
    "5": ["ppo_gasil", "direct_b1", "direct_b2", "direct_b4", "direct_b8", "direct_b16"],
}
# What the EE agents (`ee_*`) are compared with across tasks, where plotted (--baselines' default).
BASELINES = ["ppo", "ppo_rnd", "ppo_gasil"]
# Each named agent keeps its colour in every figure; direct mixing's betas go dark to light as beta rises.
# Any other agent takes the next colour of matplotlib's cycle not used here.
COLOURS = {"ppo": "tab:gray", "ppo_rnd": "tab:brown", "ppo_gasil": "tab:green", "ee_interval": "tab:orange",
           "ee_first_exp": "tab:blue", "ee_no_exp": "tab:purple", "ee_random_exp": "tab:olive",
           "ee_adaptive": "tab:pink", "ee_imitate_only": "tab:red",
           **{f"direct_b{beta}": matplotlib.colormaps["plasma"](shade)
              for beta, shade in zip((1, 2, 4, 8, 16), (0.0, 0.25, 0.5, 0.68, 0.82))}}
COLUMNS = 3  # panels a row: six tasks make 2 x 3, readable at page width
SHARED_STAGE = "tab:cyan"  # an exploration stage that several agents share: no agent's colour (ppo's is grey)


Switches = list[tuple[int, str]]  # a run's stage switches: (step, "↓" explore -> imitate or "↑" imitate -> explore)
Spans = list[tuple[int, int]]  # the step ranges of a run's exploration stages: (first step, last step)


def record_curve(record: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A record's curve as (steps, values): its bins read at their ends, empty bins left out (none if it has
    no such curve)."""
    curve = record["curves"].get(name, [])
    ends = record["bin_steps"] * np.arange(1, len(curve) + 1)
    kept = [i for i, value in enumerate(curve) if value is not None]
    return ends[kept], np.array(curve, dtype=float)[kept]


def scalar_curve(events: EventAccumulator, tag: str) -> tuple[np.ndarray, np.ndarray]:
    """A run's logged scalar as (steps, values) (none if the run does not log it)."""
    scalars = events.Scalars(tag) if tag in events.Tags()["scalars"] else []
    return np.array([s.step for s in scalars], dtype=int), np.array([s.value for s in scalars], dtype=float)


def stage_switches(steps: np.ndarray, nu: np.ndarray) -> Switches:
    """Where nu crosses 0.5 between consecutive logged points, at the first point on the new side. A rollout
    that straddles a switch logs a value in between, so 0.5 splits "mostly exploring" from "mostly imitating"."""
    exploring = np.asarray(nu) >= 0.5
    firsts = np.flatnonzero(exploring[1:] != exploring[:-1]) + 1  # each first point on the new side
    return [(int(steps[i]), "↑" if exploring[i] else "↓") for i in firsts]


def exploring_spans(steps: np.ndarray, nu: np.ndarray) -> Spans:
    """The step ranges a run spent mostly exploring (nu >= 0.5): each logged point stands for the steps since the
    one before it (from step 0 for the first), and consecutive exploring points make one range."""
    spans, starts = [], np.concatenate([[0], np.asarray(steps)[:-1]])
    for start, end, exploring in zip(starts, steps, np.asarray(nu) >= 0.5):
        if not exploring:
            continue
        if spans and spans[-1][1] == start:
            spans[-1] = (spans[-1][0], int(end))
        else:
            spans.append((int(start), int(end)))
    return spans


# seed, steps, returns, stage switches, exploration stages, final return
Run = tuple[int, np.ndarray, np.ndarray, Switches, Spans, float]


def record_run(record: dict, curve: str = "episodic_return", final: str = "final_return") -> Run:
    """A compact record as a run of one of its curves and its final value (by default its return; the sparse tasks'
    "success_rate" and "final_success_rate" too); without a nu curve, it has no stage switches."""
    nu = record_curve(record, "nu")
    return (record["seed"], *record_curve(record, curve), stage_switches(*nu), exploring_spans(*nu), record[final])


def load_runs(folders: list[Path]) -> dict[tuple[str, str], list[Run]]:
    """(env, agent) -> its runs, one for every run directory with events and every compact record under the
    folders (a run without a nu curve has no stage switches and no exploration stages)."""
    runs = defaultdict(list)
    for folder in folders:
        for path in sorted(folder.rglob("*.json")):
            record = json.loads(path.read_text())
            runs[(record["env"], record["agent"])].append(record_run(record))
        for run_dir in sorted({path.parent for path in folder.rglob("events.out.tfevents.*")}):
            match = RUN_NAME.match(run_dir.name)
            if not match:
                continue
            events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
            events.Reload()
            if TAG not in events.Tags()["scalars"]:
                continue
            steps, returns = scalar_curve(events, TAG)
            nu = scalar_curve(events, NU)
            runs[(env_id_of(match["env"]), match["agent"])].append((int(match["seed"]), steps, returns, stage_switches(*nu),
                                                         exploring_spans(*nu), final_return(steps, returns)))
    return runs


def steps_text(step: int) -> str:
    """A step count to 10k, as 250k or 1.25M: short enough for a line of many switches."""
    rounded = round(step, -4)
    return f"{rounded / 1e6:g}M" if rounded >= 1_000_000 else f"{rounded // 1000}k"


def mark_switches(ax, by_seed: dict[int, Switches], colour: str, label: str) -> str:
    """Returns one env and agent's stage switches (seed -> switches) as OUT.md says them: the steps said once
    where every seed switches at the same steps (shade_stages then shades its stages), else per seed, each
    switch then drawn as a tick near the panel's bottom edge in the agent's colour (x in data, y in axes
    coordinates, so it stays there as the panel rescales; the first tick carries the legend's label)."""
    if len({tuple(switches) for switches in by_seed.values()}) == 1:
        (seed, switches), *others = by_seed.items()
        said = {f"all {len(by_seed)} seeds" if others else f"seed {seed}": switches}
    else:
        for switches in by_seed.values():
            ax.plot([step for step, _ in switches], [0.03] * len(switches), marker="|", linestyle="none",
                    color=colour, markersize=10, transform=ax.get_xaxis_transform(),
                    label=label if switches and label not in ax.get_legend_handles_labels()[1] else None)
        said = {f"seed {seed}": switches for seed, switches in by_seed.items()}
    return "; ".join(f"{who}: " + (" ".join(direction + steps_text(step) for step, direction in switches) or "none")
                     for who, switches in said.items())


def shade_stages(ax, stages: list[tuple[str, str, Spans]]) -> None:
    """Shades the exploration stages of the agents whose seeds all explore over the same steps, given as
    (agent, colour, spans): in the agent's colour, or once in grey for agents that share the same stages."""
    shared = defaultdict(list)  # spans -> (agent, colour), in the agents' order
    for agent, colour, spans in stages:
        if spans:
            shared[tuple(spans)].append((agent, colour))
    for spans, agents in shared.items():
        colour = agents[0][1] if len(agents) == 1 else SHARED_STAGE
        label = "exploration stage: " + ", ".join(agent for agent, _ in agents)
        for i, (start, end) in enumerate(spans):
            ax.axvspan(start, end, color=colour, alpha=0.15, linewidth=0, label=None if i else label)


def binned_curve(steps: np.ndarray, returns: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The mean return of the episodes that end in each bin; an empty bin repeats the previous value."""
    bins = np.digitize(steps, edges[1:-1])  # bin index of each episode
    curve = np.full(len(edges) - 1, np.nan)
    for index in range(len(curve)):
        in_bin = returns[bins == index]
        curve[index] = in_bin.mean() if len(in_bin) else (curve[index - 1] if index else np.nan)
    return curve


def random_entries(path: Path, envs: list[str], keys: tuple[str, ...] = ("return",)) -> dict[str, dict]:
    """Each env's entry in the table `scripts/random_policy.py --out` writes (its random policy's "return", the
    "std" of its episodes' returns, ...), read once; an env without a number under each of keys ends the program
    with a one-line error naming the command that makes it."""
    try:
        table = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        sys.exit(f"error: cannot read the random-policy returns {path} ({error}); make them with "
                 f"python scripts/random_policy.py --env ENV --out {path}")
    for env in envs:
        for key in keys:
            try:
                float(table[env][key])
            except (KeyError, TypeError, ValueError):
                sys.exit(f"error: no random-policy {key} for {env} in {path}; add it with "
                         f"python scripts/random_policy.py --env {env} --out {path}")
    return {env: table[env] for env in envs}


def random_returns(path: Path, envs: list[str], key: str = "return") -> dict[str, float]:
    """Each env's random-policy return (or, with key "std", the std of its episodes' returns): random_entries's."""
    return {env: float(entry[key]) for env, entry in random_entries(path, envs, (key,)).items()}


def score_matrix(scores: dict[str, dict[int, float]], envs: list[str]) -> np.ndarray:
    """(seeds x envs) of env -> seed -> score: each env's lowest n seeds, n the smallest seed count, as the
    bootstrap needs as many runs on each task."""
    n = min(len(scores[env]) for env in envs)
    return np.array([[scores[env][seed] for seed in sorted(scores[env])[:n]] for env in envs]).T


def aggregate_row(metric: str, agent: str, baseline: str, envs: list[str], statistic,
                  *scores: dict[str, dict[int, float]]) -> dict:
    """A row of the across-task table: the statistic of the agents' normalised scores over the envs (one score
    table, or the agent's and the baseline's), with its interval where every env has enough seeds."""
    row = {"metric": metric, "agent": agent, "baseline": baseline, "tasks": " ".join(envs)}
    matrices = [score_matrix(table, envs) for table in scores] if envs else []
    seeds = " vs ".join(str(len(matrix)) for matrix in matrices)
    if len(envs) < 2:
        nan = float("nan")
        return {**row, "seeds": seeds, "estimate": nan, "interval_low": nan, "interval_high": nan,
                "interval": f"none: the aggregate needs two or more tasks, and it has {len(envs)}"}
    shape = f"{len(envs)} tasks × {seeds} seeds"
    low = high = float("nan")
    method = f"omitted: too few seeds for a CI ({shape}; it needs {MIN_SEEDS_FOR_CI} a task)"
    if min(len(matrix) for matrix in matrices) >= MIN_SEEDS_FOR_CI:
        low, high = bootstrap_ci(statistic, *matrices)
        method = f"95% CI (rliable stratified bootstrap, {shape})"
    return {**row, "seeds": seeds, "estimate": float(statistic(*matrices)[0]), "interval_low": low,
            "interval_high": high, "interval": method}


def across_tasks(runs: dict, agents: list[str], reference: str, randoms: dict[str, float], random_path: Path,
                 baselines: list[str] = BASELINES, leave_out_unscaled: bool = False) -> tuple[list[dict], list[str]]:
    """The across-task rows (each agent's IQM of normalised scores; each EE agent not among the baselines, its
    probability of improvement over each baseline) and the markdown lines that show them, or the line that
    says why there are none. randoms holds the random-policy return of each task with runs of the reference,
    read by the caller from random_path (which the lines name). A task where the reference does not beat random
    is an error, or with leave_out_unscaled left out and said so (for a report made from whatever runs are in)."""
    envs = sorted({env for env, agent in runs if agent in agents})
    if len(envs) < 2:
        return [], [f"Across tasks: none; the aggregate needs two or more tasks, and the data hold one ({envs[0]})."]
    normalised = [env for env in envs if (env, reference) in runs]
    if len(normalised) < 2:
        return [], [f"Across tasks: none; the aggregate needs two or more tasks with runs of {reference} to "
                    f"normalise by, and it has {len(normalised)}."]
    reference_means = {env: float(np.mean([final for *_, final in runs[(env, reference)]])) for env in normalised}
    unscaled = [env for env in normalised if reference_means[env] <= randoms[env]]
    if unscaled and not leave_out_unscaled:
        env = unscaled[0]
        sys.exit(f"error: on {env} {reference}'s mean final return ({reference_means[env]:.1f}) is not above the "
                 f"random policy's ({randoms[env]:.1f}), so it gives no scale; choose another agent with --reference")
    scaled = [env for env in normalised if env not in unscaled]
    if len(scaled) < 2:
        return [], [f"Across tasks: none; the aggregate needs two or more tasks where {reference} beats the random "
                    f"policy, to normalise by, and it has {len(scaled)} (it does not on {' '.join(unscaled)})."]
    scores = defaultdict(lambda: defaultdict(dict))  # agent -> env -> seed -> normalised score
    for env in scaled:
        for agent in agents:
            for seed, *_, final in runs.get((env, agent), []):
                scores[agent][env][seed] = (final - randoms[env]) / (reference_means[env] - randoms[env])

    rows = [aggregate_row("IQM of normalised score", agent, "", sorted(scores[agent]), iqm, scores[agent])
            for agent in agents if scores[agent]]
    rows += [aggregate_row(f"P(improvement over {baseline})", agent, baseline,
                           sorted(scores[agent].keys() & scores[baseline].keys()), probability_of_improvement,
                           scores[agent], scores[baseline])
             for agent in agents if agent.startswith("ee_") and agent not in baselines
             for baseline in baselines if scores[baseline]]
    lines = [f"Across tasks: normalised score = (final return - random) / ({reference}'s mean final return - random) "
             f"per task, where random is the uniformly random policy's return ({random_path}): 0 is random, 1 is "
             f"{reference}'s mean."]
    if left_out := [env for env in envs if env not in normalised]:
        lines.append(f"Left out: {' '.join(left_out)} (no runs of {reference} to normalise by).")
    if unscaled:
        lines.append(f"Left out: {' '.join(unscaled)} ({reference}'s mean final return is not above the random "
                     f"policy's, so it gives no scale).")
    lines += ["", "| metric | agent | tasks × seeds | estimate | interval |", "|---|---|---|---|---|"]
    lines += [f"| {r['metric']} | {r['agent']} | {len(r['tasks'].split())} × {r['seeds'] or '-'} | "
              + ("-" if np.isnan(r["estimate"]) else f"{r['estimate']:.2f}") + " | "
              + (f"[{r['interval_low']:.2f}, {r['interval_high']:.2f}] " if r["interval"].startswith("95%") else "")
              + f"{r['interval']} |" for r in rows]
    return rows, lines


def write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def agent_colours(agents: list[str]) -> dict[str, str]:
    """Each agent's colour: COLOURS' where it names the agent, else the next of matplotlib's cycle that no agent
    here has."""
    taken = {to_hex(COLOURS[agent]) for agent in agents if agent in COLOURS}
    spare = iter([colour for colour in plt.rcParams["axes.prop_cycle"].by_key()["color"] if to_hex(colour) not in taken]
                 + ["black"] * len(agents))
    return {agent: COLOURS[agent] if agent in COLOURS else next(spare) for agent in agents}


# A panel: its title, y label (None: none), each agent's runs, and the range its metric can take, (low, high), either
# None for no bound, to which the std band is clipped (None: not clipped).
Panel = tuple[str, str | None, dict[str, list[Run]], tuple[float | None, float | None] | None]


def draw_panels(panels: list[Panel], agents: list[str], out: Path, points: int, title: str) -> tuple[list, list]:
    """Draws OUT.png, three panels a row, each its agents' mean over seeds with a band of one std (clipped to the
    range its metric can take, where the panel gives one) and their exploration stages shaded (or their switches
    ticked), one legend below them all, the title above; returns the table's rows (each panel's agents' final
    values) and the stage-switch lines, a panel's title naming them."""
    colours = agent_colours(agents)
    columns = min(COLUMNS, len(panels))
    panel_rows = -(-len(panels) // columns)
    with plt.rc_context({"font.size": 12, "axes.titlesize": 14, "legend.fontsize": 12.5}):
        figure, axes = plt.subplots(panel_rows, columns, figsize=(4.0 * columns, 3.2 * panel_rows), squeeze=False)
        rows, switch_lines = [], []
        for i, (ax, (env, ylabel, by_agent, band_range)) in enumerate(zip(axes.flat, panels)):
            stages = []  # (agent, colour, spans) of the agents whose seeds explore over the same steps
            max_step = 0
            for agent in agents:
                if agent not in by_agent:
                    continue
                group = sorted(by_agent[agent], key=lambda run: run[0])
                edges = np.linspace(0, min(steps.max() for _, steps, *_ in group), points + 1)
                curves = np.array([binned_curve(steps, returns, edges) for _, steps, returns, *_ in group])
                centres = (edges[:-1] + edges[1:]) / 2
                max_step = max(max_step, edges[-1])
                mean, std = np.nanmean(curves, 0), np.nanstd(curves, 0)
                ax.plot(centres, mean, label=agent, color=colours[agent], linewidth=1.8)
                band = (mean - std, mean + std) if band_range is None else np.clip((mean - std, mean + std), *band_range)
                ax.fill_between(centres, *band, color=colours[agent], alpha=0.18, linewidth=0)
                by_seed = {seed: switches for seed, _, _, switches, *_ in group}
                if any(by_seed.values()):  # an EE agent's: its stages' switches
                    switch_lines.append(f"- {env} {agent}: " + mark_switches(
                        ax, by_seed, colours[agent], f"{agent}: each seed's stage switch"))
                if len({tuple(spans) for *_, spans, _ in group}) == 1:  # every seed explores over the same steps
                    stages.append((agent, colours[agent], group[0][4]))
                finals = np.array([final for *_, final in group])
                low, high, method = interval(finals)
                rows.append({"env": env, "agent": agent, "seeds": len(group), "final_mean": finals.mean(),
                             "final_std": finals.std(ddof=1) if len(finals) > 1 else float("nan"),
                             "finals": " ".join(f"{seed}:{final:.1f}" for (seed, *_), final in zip(group, finals)),
                             "interval_low": low, "interval_high": high, "interval": method})
            shade_stages(ax, stages)
            ax.set_title(env)
            ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 200k, 1M: readable in a narrow panel
            # Round steps only (250k, 500k, 1M), not matplotlib's 800k or 1.6M: the schedules switch at such steps
            ax.xaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
            ax.set_xlim(0, max(ax.get_xlim()[1], max_step))
            ax.grid(alpha=0.3, linewidth=0.5)
            if ylabel:
                ax.set_ylabel(ylabel)
            if i + columns >= len(panels):  # the last panel of its column
                ax.set_xlabel("environment steps")
        for ax in axes.flat[len(panels):]:
            ax.set_visible(False)
        handles = {}  # one legend for every panel: each agent's line, then its stages
        for ax in axes.flat[:len(panels)]:
            for handle, label in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(label, handle)
        # Two rows of legend below the panels: the agents' lines, then the marks of their stages.
        rows_of_labels = [[label for label in agents if label in handles], [label for label in handles if label not in agents]]
        rows_of_labels = [labels for labels in rows_of_labels if labels]
        row_height = 0.34  # inches
        legend_height = row_height * len(rows_of_labels) + 0.1
        title_lines = textwrap.wrap(title, int(9 * figure.get_figwidth())) if title else []
        height = 3.2 * panel_rows + legend_height + 0.25 * len(title_lines)
        figure.set_size_inches(figure.get_figwidth(), height)
        legends = [figure.legend([handles[label] for label in labels], labels, loc="lower center",
                                 bbox_to_anchor=(0.5, row * row_height / height), frameon=False, ncol=len(labels),
                                 handlelength=1.6, columnspacing=1.4, borderaxespad=0.2)
                   for row, labels in enumerate(reversed(rows_of_labels))]
        for legend in legends:
            figure.add_artist(legend)
        # A row wider than the panels (one panel and an EE agent's stage marks) widens the figure, or it is cut.
        renderer = figure.canvas.get_renderer()
        legend_width = max((legend.get_window_extent(renderer).width / figure.dpi for legend in legends), default=0)
        if legend_width + 0.2 > figure.get_figwidth():
            figure.set_size_inches(legend_width + 0.2, height)
        if title:
            figure.suptitle("\n".join(title_lines), fontsize=13)
        figure.tight_layout(rect=(0, legend_height / height, 1, 1))  # it makes room for the title itself
        out.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(out.with_suffix(".png"), dpi=110)
        plt.close(figure)  # a caller drawing several figures keeps one open at a time

    return rows, switch_lines


def write_plot(every_run: dict, agents: list[str], out: Path, points: int, title: str, reference: str,
               randoms: dict[str, float], random_path: Path, baselines: list[str], leave_out_unscaled: bool = False,
               envs: list[str] | None = None) -> list[str]:
    """Draws the agents' runs among every_run ((env, agent) -> runs; the reference agent's too, when it is not
    plotted) and writes OUT.png, OUT.csv, OUT.md and, with an aggregate, OUT_aggregate.csv (across_tasks says
    what randoms and leave_out_unscaled are); returns OUT.md's lines. The panels and the table's rows go in the
    order of envs, where given (then any other env with runs, by name), else by name."""
    runs = {key: value for key, value in every_run.items() if key[1] in agents}
    found = sorted({env for env, _ in runs})
    envs = [env for env in envs or [] if env in found] + [env for env in found if env not in (envs or [])]
    # Before anything is written: bad input to the normalisation ends the program here.
    aggregate, aggregate_lines = across_tasks(every_run, agents, reference, randoms, random_path, baselines,
                                             leave_out_unscaled)
    columns = min(COLUMNS, len(envs))
    panels = [(env, "episodic return" if i % columns == 0 else None,
               {agent: runs[(env, agent)] for agent in agents if (env, agent) in runs}, None) for i, env in enumerate(envs)]
    rows, switch_lines = draw_panels(panels, agents, out, points, title)

    write_csv(out.with_suffix(".csv"), rows)
    lines = ["| env | agent | seeds | final return, mean ± std (ddof 1) | per seed | interval |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['env']} | {r['agent']} | {r['seeds']} | {r['final_mean']:.1f}"
              + (f" ± {r['final_std']:.1f}" if r["seeds"] > 1 else "") + f" | {r['finals'].replace(' ', ', ')} | "
              + (f"[{r['interval_low']:.1f}, {r['interval_high']:.1f}] {r['interval']}" if r["seeds"] > 1 else r["interval"])
              + " |" for r in rows]
    if switch_lines:
        heading = "Stage switches (explore -> imitate ↓, imitate -> explore ↑; where nu crosses 0.5, to 10k steps):"
        lines += ["", heading, *switch_lines]
    if aggregate:
        write_csv(out.with_name(out.name + "_aggregate.csv"), aggregate)
    lines += [""] + aggregate_lines
    out.with_suffix(".md").write_text("\n".join(lines) + "\n", encoding="utf-8")  # the switches' arrows
    print(f"wrote {out.with_suffix('.png')}, .csv" + (", _aggregate.csv" if aggregate else "") + " and .md")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="folders holding run directories")
    parser.add_argument("--out", required=True, type=Path, help="writes OUT.png, OUT.csv and OUT.md")
    choice = parser.add_mutually_exclusive_group()
    choice.add_argument("--agents", nargs="+", help="the agents to show, in this order (default: all found)")
    choice.add_argument("--figure", choices=sorted(FIGURES), help="the agents of the paper's Fig. 3, 4 or 5")
    parser.add_argument("--points", type=int, default=50, help="step bins per curve")
    parser.add_argument("--title", default="", help="a line above the panels (e.g. the machine and run length)")
    parser.add_argument("--reference", default="ppo", help="the agent whose mean final return is 1 across tasks")
    parser.add_argument("--random-returns", type=Path, default=Path("results/random_returns.json"),
                        help="each task's random-policy return, 0 across tasks (from scripts/random_policy.py --out)")
    parser.add_argument("--baselines", nargs="+", default=BASELINES,
                        help="what each EE agent (ee_*) not among them is compared with across tasks, where plotted")
    args = parser.parse_args()
    if missing := [str(f) for f in args.folders if not f.is_dir()]:
        parser.error(f"no such folder: {' '.join(missing)}")
    if args.points < 2:
        parser.error(f"--points must be at least 2, got {args.points}")

    every_run = load_runs(args.folders)
    agents = args.agents or FIGURES.get(args.figure) or sorted({agent for _, agent in every_run})
    if not any(agent in agents for _, agent in every_run):
        sys.exit(f"error: no runs with {TAG} for agents {' '.join(agents)} under {' '.join(map(str, args.folders))}")
    # Before anything is written: with two or more tasks to normalise (across_tasks' least), a task with runs of
    # the reference and no random-policy return ends the program here.
    reference_envs = sorted({env for env, agent in every_run if agent == args.reference})
    randoms = random_returns(args.random_returns, reference_envs) if len(reference_envs) >= 2 else {}
    lines = write_plot(every_run, agents, args.out, args.points, args.title, args.reference, randoms,
                       args.random_returns, args.baselines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
