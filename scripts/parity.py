"""Side-by-side learning benchmark: CleanRL's `ppo_continuous_action.py` against our `ppo.py`.

    python scripts/parity.py run --cleanrl ~/cleanrl/cleanrl/ppo_continuous_action.py --out ~/parity \\
        --envs Hopper-v5 Walker2d-v5 --seeds 1 2 3 4 5 --workers 2              # episodic tasks
    python scripts/parity.py run ... --dense --envs Hopper-v5                    # the dense task
    python scripts/parity.py run ... --variants ppo ppo_clip10 --no-cleanrl      # our ablations only
    python scripts/parity.py table ~/parity --out docs/parity_table.md           # the tables
    python scripts/parity.py scale                                                # what each reward scaler pays
    python scripts/records.py ~/parity --out results/parity                       # compact records, to commit
    python scripts/parity.py table results/parity                                 # the tables from them

CleanRL's file is run from the path given, unchanged (its code stays outside this repo), under three
shims that let its Gymnasium-0.29 code run on Gymnasium 1.x with the semantics it was written for:
SyncVectorEnv autoresets in the same step (0.29's behaviour; 1.x's default would add a dummy
transition per episode), `infos["final_info"]` is the list of per-env dicts its logging loop reads,
and `TransformObservation` gets the observation space that 1.x requires. On the episodic task our
`wrappers.EpisodicReward` goes right after its `RecordEpisodeStatistics` (so the logged return is the
true dense sum, as in ours). torch runs on one thread in both (the default of 2 stalls on 2 cores).

Our variants are `ppo.py` with one change each, patched in at import (the agent script stays as it
is):
- `ppo`: the script as it is;
- `ppo_cut_sum`: the reward scaler's discounted sum restarts after each episode's end, as ppo.py did
  before this study (CleanRL's is cut only at a terminal step, before its reward; episodic task only);
- `ppo_never_cut`: the discounted sum is never cut, not even at a terminal step;
- `ppo_clip10`: the scaled reward clipped to [-10, 10], as CleanRL's TransformReward does;
- `ppo_per_step_stats`: the reward statistics take in each step before its reward is divided, as
  CleanRL's NormalizeReward does, instead of a rollout at a time;
- `ppo_torch_sampling`: actions drawn with torch (its global RNG) instead of numpy.

Each CleanRL (env, seed) is one subprocess in OUT/cleanrl_ppo/{env}/seed{S}/; each of our (variant,
env) is one subprocess that trains all the seeds side by side (--num-seeds), in
OUT/{variant}/{env}/seeds{A-B}/. Each has its console log; a run that exits 0 leaves a `done` file
there and a restarted call skips it; one of ours that was stopped goes on from its checkpoint (--resume), a
stopped CleanRL run starts again. SIGTERM or SIGUSR1 to `run` goes on to the runs going (ours write
their checkpoint) and starts no more. `table` reads every finished run's `charts/episodic_return` (runs
without their `done` file are left out), takes each seed's final return (the mean over the episodes
that end in its last 10% of steps, scripts/records.py: final_return; or the compact records of them that
scripts/records.py makes), and tabulates per (task, variant) the
seeds, mean ± std (ddof 1) and per-seed finals, and each variant against CleanRL: the difference of
means with Welch's 95% t-interval and p-value (two-sided; with 5 seeds a side only a large gap is
detectable).
"""

import argparse
import importlib
import os
import runpy
import signal
import subprocess
import threading
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from stats import welch  # noqa: E402  (scripts/, this script's folder, is on the path)

VARIANTS = ("ppo", "ppo_cut_sum", "ppo_never_cut", "ppo_clip10", "ppo_per_step_stats", "ppo_torch_sampling")
CLEANRL = "cleanrl_ppo"
RUNNING: set[subprocess.Popen] = set()  # the runs going now, to pass a stop signal on to
STOPPING = threading.Event()  # set by a stop signal: no new run starts


def patch_ppo(variant: str):
    """Import ppo.py with the one change that `variant` names."""
    import ppo
    import torch

    scale = ppo.ReturnScaler.__call__
    if variant == "ppo_cut_sum":
        def cut_at_episode_ends(self, rewards, terminations):
            # ppo.py before the parity study: the discounted sum restarts after each episode's end. On the
            # episodic task a reward comes only at an episode's last step, so "after a non-zero reward" is
            # "after an episode's end" there.
            sums = np.zeros_like(rewards)
            for step in range(len(rewards)):
                self.discounted_sum = self.discounted_sum * self.gamma + rewards[step]
                sums[step] = self.discounted_sum
                self.discounted_sum[rewards[step] != 0] = 0.0
            self.return_rms.update(sums.transpose(1, 0, 2).reshape(sums.shape[1], -1))
            return rewards / np.sqrt(self.return_rms.var + 1e-8)[:, None]
        ppo.ReturnScaler.__call__ = cut_at_episode_ends
    elif variant == "ppo_never_cut":
        ppo.ReturnScaler.__call__ = lambda self, rewards, terminations: scale(self, rewards, np.zeros_like(terminations))
    elif variant == "ppo_clip10":
        ppo.ReturnScaler.__call__ = lambda self, rewards, terminations: np.clip(scale(self, rewards, terminations), -10, 10)
    elif variant == "ppo_per_step_stats":
        def per_step(self, rewards, terminations):
            scaled = np.zeros_like(rewards)
            for step in range(len(rewards)):
                self.discounted_sum = self.discounted_sum * self.gamma * (1 - terminations[step]) + rewards[step]
                self.return_rms.update(self.discounted_sum)
                scaled[step] = rewards[step] / np.sqrt(self.return_rms.var + 1e-8)[:, None]
            return scaled
        ppo.ReturnScaler.__call__ = per_step
    elif variant == "ppo_torch_sampling":
        def torch_sample(actor, obs, rngs):
            w1, b1, w2, b2, w3, b3, logstd = map(torch.from_numpy, actor)
            mean = torch.tanh(torch.tanh(torch.from_numpy(obs) @ w1 + b1) @ w2 + b2) @ w3 + b3
            return torch.normal(mean, torch.exp(logstd).expand_as(mean)).numpy()
        ppo.sample_action = torch_sample
    elif variant != "ppo":
        sys.exit(f"error: unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
    return ppo


def run_cleanrl(script: str, episodic: bool, argv: list[str]) -> None:
    """Run CleanRL's script in this process under the Gymnasium-1.x shims (see the module docstring)."""
    import gymnasium as gym
    import torch

    from wrappers import EpisodicReward

    torch.set_num_threads(1)
    record_statistics = gym.wrappers.RecordEpisodeStatistics
    if episodic:
        gym.wrappers.RecordEpisodeStatistics = lambda env, **kwargs: EpisodicReward(record_statistics(env, **kwargs))
    transform = gym.wrappers.TransformObservation
    gym.wrappers.TransformObservation = lambda env, f, space=None: transform(env, f, space or env.observation_space)

    class SameStepVectorEnv(gym.vector.SyncVectorEnv):
        def __init__(self, env_fns, **kwargs):
            super().__init__(env_fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **kwargs)

        def step(self, actions):
            obs, rewards, terminations, truncations, infos = super().step(actions)
            if "final_info" in infos:
                final, ended = infos["final_info"], infos["final_info"].get("_episode", np.zeros(self.num_envs, bool))
                infos = {**infos, "final_info": [
                    {"episode": {"r": final["episode"]["r"][i], "l": final["episode"]["l"][i]}} if ended[i] else None
                    for i in range(self.num_envs)]}
            return obs, rewards, terminations, truncations, infos

    gym.vector.SyncVectorEnv = SameStepVectorEnv
    sys.argv = [script, *argv]
    runpy.run_path(script, run_name="__main__")


def job_commands(args) -> list[tuple[Path, list[str]]]:
    """(job directory, command) for every run the call asks for: per task CleanRL's seeds, one process
    each, then each of our variants with all the seeds in one process (--num-seeds: consecutive seeds)."""
    suffix = "_dense" if args.dense else ""
    jobs = []
    for env in args.envs:
        for seed in args.seeds if args.cleanrl else []:
            jobs.append((args.out / (CLEANRL + suffix) / env / f"seed{seed}",
                         [sys.executable, __file__, "_cleanrl", str(args.cleanrl.resolve()),
                          *([] if args.dense else ["--episodic"]), "--", "--env-id", env, "--no-cuda", "--seed",
                          str(seed), "--total-timesteps", str(args.total_timesteps), "--exp-name", CLEANRL + suffix]))
        for variant in args.variants:
            job_dir = args.out / (variant + suffix) / env / f"seeds{args.seeds[0]}-{args.seeds[-1]}"
            jobs.append((job_dir, [sys.executable, __file__, "_ours", variant, "--", "--env", env, "--runs-dir",
                                   str(job_dir / "runs"), *(["--no-episodic"] if args.dense else []), "--seed",
                                   str(args.seeds[0]), "--num-seeds", str(len(args.seeds)), "--total-timesteps",
                                   str(args.total_timesteps), "--exp-name", variant + suffix]))
    return jobs


def run_job(job_dir: Path, command: list[str]) -> str:
    if (job_dir / "done").exists():
        return f"skip  {job_dir}"
    if STOPPING.is_set():
        return f"stop  {job_dir} (not started: the benchmark was stopped)"
    job_dir.mkdir(parents=True, exist_ok=True)
    checkpoint = next((job_dir / "runs").glob("*/checkpoint.pt"), None)
    if checkpoint and "_ours" in command:  # one of ours was stopped: it goes on from its checkpoint
        command = command[:command.index("--") + 1] + ["--resume", str(checkpoint.parent)]
    else:  # an interrupted CleanRL run (it has no checkpoint) starts again: set its events aside
        for stale in (job_dir / "runs").glob("*"):
            stale.rename(job_dir / f"incomplete_{stale.name}")
    with open(job_dir / "log.txt", "a") as log:
        process = subprocess.Popen(command, cwd=job_dir, stdout=log, stderr=subprocess.STDOUT,
                                   env={**os.environ, "OMP_NUM_THREADS": "1"})
        RUNNING.add(process)
        if STOPPING.is_set():  # the signal came while this one was starting
            process.terminate()
        code = process.wait()
        RUNNING.discard(process)
    if code == 0:
        (job_dir / "done").touch()
        return f"done  {job_dir}"
    return f"FAIL  {job_dir} (exit {code}, see log.txt)"


def pass_stop_signal(number, frame) -> None:
    """SIGTERM or SIGUSR1 to the benchmark goes on to every run going (so one of ours writes its checkpoint
    and a later call resumes it), and no further run starts."""
    STOPPING.set()
    for process in list(RUNNING):
        process.send_signal(number)


def table(folders: list[Path]) -> str:
    from plot import load_runs

    finished = sorted({done.parent for folder in folders for done in folder.rglob("done")})  # runs still going are left out
    records = [folder for folder in folders if next(folder.rglob("*.json"), None)]  # scripts/records.py's: all finished
    runs = load_runs(finished + records)
    finals = {key: np.array([final for *_, final in sorted(group, key=lambda r: r[0])]) for key, group in runs.items()}
    seeds = {key: [seed for seed, *_ in sorted(group, key=lambda r: r[0])] for key, group in runs.items()}
    lines = ["| task | agent | seeds | final return, mean ± std (ddof 1) | per seed | minus CleanRL [Welch 95% CI], p |",
             "|---|---|---|---|---|---|"]
    for env, agent in sorted(finals, key=lambda key: (key[1].endswith("_dense"), key[0], key[1] != CLEANRL
                                                       and key[1] != CLEANRL + "_dense", key[1])):
        values = finals[(env, agent)]
        task = f"{env} {'dense' if agent.endswith('_dense') else 'episodic'}"
        std = f"{values.std(ddof=1):.1f}" if len(values) > 1 else "n/a"
        reference = finals.get((env, CLEANRL + ("_dense" if agent.endswith("_dense") else "")))
        versus = ""
        if not agent.startswith(CLEANRL) and reference is not None and len(values) > 1 and len(reference) > 1:
            diff, low, high, p = welch(values, reference)
            versus = f"{diff:+.1f} [{low:+.1f}, {high:+.1f}], p = {p:.2f}"
        per_seed = ", ".join(f"{seed}: {value:.0f}" for seed, value in zip(seeds[(env, agent)], values))
        lines.append(f"| {task} | {agent} | {len(values)} | {values.mean():.1f} ± {std} | {per_seed} | {versus} |")
    return "\n".join(lines) + "\n" + pooled_table(finals)


def pooled_table(finals: dict[tuple[str, str], np.ndarray]) -> str:
    """Each episodic variant run on two or more of the tasks CleanRL ran: every seed's final divided by
    CleanRL's mean on its task, pooled over the tasks, against CleanRL's own seeds so divided (mean 1), by
    Welch's test. Pooling the tasks doubles the seeds a side, so a smaller gap shows than on one task."""
    tasks = {env for env, agent in finals if agent == CLEANRL and len(finals[(env, agent)]) > 1}
    rows = []
    for agent in sorted({agent for _, agent in finals if agent != CLEANRL and not agent.endswith("_dense")}):
        shared = sorted(env for env in tasks if len(finals.get((env, agent), [])) > 1)
        if len(shared) < 2:
            continue
        ratios = np.concatenate([finals[(env, agent)] / finals[(env, CLEANRL)].mean() for env in shared])
        reference = np.concatenate([finals[(env, CLEANRL)] / finals[(env, CLEANRL)].mean() for env in shared])
        diff, low, high, p = welch(ratios, reference)
        rows.append(f"| {', '.join(shared)} episodic | {agent} | {len(shared)} tasks, {len(ratios)} v {len(reference)} "
                    f"seeds | {ratios.mean():.3f} ± {ratios.std(ddof=1):.3f} | {diff:+.3f} [{low:+.3f}, {high:+.3f}], "
                    f"p = {p:.2f} |")
    if not rows:
        return ""
    return ("\nPooled over tasks (each seed's final divided by CleanRL's mean on its task; CleanRL's own are then "
            "1 on average):\n\n| tasks | agent | seeds | final / CleanRL's mean, mean ± std (ddof 1) | "
            "minus CleanRL [Welch 95% CI], p |\n|---|---|---|---|---|\n" + "\n".join(rows) + "\n")


def scale_table() -> str:
    """The scaled episodic reward (the spike G/std at an episode's end) that each scaler pays, on streams
    of episodes of one length each, with 2 reward per step paid at the end, after 40,000 steps."""
    import gymnasium as gym

    lines = ["| episode length | Gymnasium's NormalizeReward (CleanRL; it then clips at 10) | ppo.py | ppo_cut_sum | "
             "ppo_never_cut |", "|---|---|---|---|---|"]
    for length in (20, 50, 100, 300, 1000):
        rewards = np.zeros(40_000)
        rewards[length - 1::length] = 2.0 * length
        terminations = rewards != 0

        class Stream(gym.Env):
            observation_space = action_space = gym.spaces.Box(-1, 1, (1,))
            t = 0

            def reset(self, seed=None, options=None):
                return np.zeros(1, np.float32), {}

            def step(self, action):
                self.t += 1
                return np.zeros(1, np.float32), rewards[self.t - 1], bool(terminations[self.t - 1]), False, {}

        wrapper = gym.wrappers.NormalizeReward(Stream(), gamma=0.99)
        wrapper.reset()
        for _ in range(len(rewards)):
            wrapper.step(np.zeros(1))
        row = [f"{2.0 * length / np.sqrt(wrapper.return_rms.var + 1e-8):.1f}"]
        for variant in ("ppo", "ppo_cut_sum", "ppo_never_cut"):
            scaler = patch_ppo(variant).ReturnScaler(num_seeds=1, num_envs=1, gamma=0.99)
            for start in range(0, len(rewards), 2048):
                scaled = scaler(rewards[start:start + 2048, None, None], terminations[start:start + 2048, None, None])
            row.append(f"{scaled.max():.1f}")
            importlib.reload(sys.modules["ppo"])  # undo the variant's patch
        lines.append(f"| {length} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "_ours":  # one of our runs: `_ours VARIANT -- ppo.py flags`
        module = patch_ppo(sys.argv[2])
        sys.argv = ["ppo.py", *sys.argv[4:]]
        module.main()
        return
    if len(sys.argv) > 1 and sys.argv[1] == "_cleanrl":  # `_cleanrl SCRIPT [--episodic] -- its flags`
        split = sys.argv.index("--")
        run_cleanrl(sys.argv[2], "--episodic" in sys.argv[3:split], sys.argv[split + 1:])
        return

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run the benchmark's missing runs")
    run.add_argument("--cleanrl", type=Path, help="path of CleanRL's ppo_continuous_action.py")
    run.add_argument("--no-cleanrl", action="store_true", help="run only our variants")
    run.add_argument("--variants", nargs="*", default=["ppo"], choices=VARIANTS, help="our variants (none: CleanRL only)")
    run.add_argument("--envs", nargs="+", default=["Hopper-v5"])
    run.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4, 5])
    run.add_argument("--total-timesteps", type=int, default=1_000_000)
    run.add_argument("--dense", action="store_true", help="the dense task instead of the episodic one")
    run.add_argument("--workers", type=int, default=2)
    run.add_argument("--out", type=Path, required=True)
    commands.add_parser("scale", help="the scaled episodic reward each reward scaler pays, by episode length")
    tab = commands.add_parser("table", help="tabulate the finished runs")
    tab.add_argument("folders", nargs="+", type=Path)
    tab.add_argument("--out", type=Path, help="also write the table to this file")
    args = parser.parse_args()

    if args.command == "scale":
        print(scale_table(), end="")
        return
    if args.command == "table":
        if missing := [str(f) for f in args.folders if not f.is_dir()]:
            parser.error(f"no such folder: {' '.join(missing)}")
        text = table(args.folders)
        print(text, end="")
        if args.out:
            args.out.write_text(text)
        return
    if args.no_cleanrl:
        args.cleanrl = None
    elif args.cleanrl is None or not args.cleanrl.is_file():
        parser.error(f"--cleanrl must name CleanRL's ppo_continuous_action.py (got {args.cleanrl}), or give --no-cleanrl")
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, got {args.workers}")
    if args.seeds != list(range(args.seeds[0], args.seeds[0] + len(args.seeds))):
        parser.error(f"--seeds must be consecutive (our runs train them side by side), got {args.seeds}")
    jobs = job_commands(args)
    for stop in (signal.SIGTERM, signal.SIGUSR1):  # passed on: ours checkpoint and stop, CleanRL's just stop
        signal.signal(stop, pass_stop_signal)
    with ThreadPoolExecutor(args.workers) as pool:
        for line in pool.map(lambda job: run_job(*job), jobs):
            print(line, flush=True)
    failed = sum(not (job_dir / "done").exists() for job_dir, _ in jobs)
    print(f"parity: {len(jobs)} runs, {len(jobs) - failed} done, {failed} {'stopped' if STOPPING.is_set() else 'failed'}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
