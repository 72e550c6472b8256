"""scripts/plot.py: learning curves, the per-task and across-task tables, and the EE agents' stage switches, from
synthetic event files and records."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.colors import to_hex

from conftest import REPO, TASKS, sweep, write_record, write_run, write_scores

sys.path.insert(0, str(REPO / "scripts"))
import plot  # noqa: E402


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


def write_random_returns(path, envs):
    path.write_text(json.dumps({env: {"return": TASKS[env][0]} for env in envs}))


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
        return plot.across_tasks(plot.load_runs([folder]), list(agents), "ppo",
                                 plot.random_returns(randoms, list(TASKS)), randoms)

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


def test_a_panels_std_band_is_clipped_to_the_range_its_metric_can_take(tmp_path, monkeypatch):
    bands, fill_between = [], plot.plt.Axes.fill_between

    def band_kept(ax, x, low, high, **style):  # each band's lowest and highest point, as drawn
        bands.append((np.min(low), np.max(high)))
        return fill_between(ax, x, low, high, **style)

    def runs(rates):
        return [(seed, steps, np.full(10, rate), [], [], rate) for seed, rate in enumerate(rates, 1)]

    monkeypatch.setattr(plot.plt.Axes, "fill_between", band_kept)
    steps = np.arange(10) * 100.0 + 50  # a point in each of the 10 bins
    by_agent = {"ppo": runs([0.0, 1.0, 1.0]), "ppo_rnd": runs([0.0, 0.0, 1.0])}  # 0.67 and 0.33, +- 0.47
    panels = [("success rate", "success rate", by_agent, (0, 1)), ("unclipped", None, by_agent, None)]
    plot.draw_panels(panels, ["ppo", "ppo_rnd"], tmp_path / "figure", 10, "title")
    assert np.round(bands, 2).tolist() == [[0.2, 1.0], [0.0, 0.80], [0.2, 1.14], [-0.14, 0.8]]


def test_a_figure_of_six_tasks_is_two_rows_of_three_in_the_given_order(tmp_path):
    records = tmp_path / "results"
    tasks = ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Swimmer-v5", "Ant-v5", "Humanoid-v5"]
    for env in tasks:
        for seed in (1, 2):
            write_record(records, env, "ppo", seed, 100.0)
            write_record(records, env, "ee_first_exp", seed, 200.0, nu=[1, 1, 1, 0, 0, 0, 0, 0, 0, 0])
    randoms = {env: 0.0 for env in tasks}
    drawn, real_subplots = [], plot.plt.subplots

    def subplots(*args, **kwargs):  # the real one, keeping its axes to look at
        figure, axes = real_subplots(*args, **kwargs)
        drawn.append(axes)
        return figure, axes

    plot.plt.subplots = subplots
    try:
        lines = plot.write_plot(plot.load_runs([records]), ["ppo", "ee_first_exp"], tmp_path / "fig", 10, "", "ppo",
                                randoms, tmp_path / "random.json", [], leave_out_unscaled=True, envs=tasks)
    finally:
        plot.plt.subplots = real_subplots
    (axes,) = drawn
    assert axes.shape == (2, 3)
    assert [ax.get_title() for ax in axes.flat] == tasks
    assert [line.split(" | ")[0].lstrip("| ") for line in lines[2:2 + 12:2]] == tasks  # the table in that order
    spans = [(patch.get_x(), patch.get_x() + patch.get_width()) for patch in axes[0, 0].patches]
    assert spans == [(0, 30_000)] and axes[0, 0].patches[0].get_label() == "exploration stage: ee_first_exp"
    assert (tmp_path / "fig.png").read_bytes()[:4] == b"\x89PNG"


def test_a_one_panel_figure_widens_to_hold_its_legend(tmp_path):
    records = tmp_path / "results"
    for agent, nu in [("ee_interval", [1, 1, 0, 0, 0, 1, 1, 0, 0, 0]), ("ee_first_exp", [1, 1, 1, 0, 0, 0, 0, 0, 0, 0])]:
        for seed in (1, 2):
            write_record(records, "Hopper-v5", agent, seed, 200.0, nu=nu)
    closed, real_close = [], plot.plt.close
    plot.plt.close = lambda figure: closed.append(figure)  # keep the drawn figure to look at
    try:
        plot.write_plot(plot.load_runs([records]), ["ee_interval", "ee_first_exp"], tmp_path / "fig", 10, "", "ppo",
                        {}, tmp_path / "no_randoms.json", [], envs=["Hopper-v5"])
    finally:
        plot.plt.close = real_close
    (figure,) = closed
    renderer, inside = figure.canvas.get_renderer(), figure.bbox
    legends = figure.legends
    assert len(legends) == 2 and figure.get_figwidth() > 4.0  # the stage marks' row is wider than one panel
    assert all(inside.x0 <= legend.get_window_extent(renderer).x0 and legend.get_window_extent(renderer).x1 <= inside.x1
               for legend in legends)
    real_close(figure)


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
