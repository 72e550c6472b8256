"""Benchmark: the raw environment step rate and each agent script's SPS and peak memory, in one run,
for 1 seed and for several seeds side by side in one process (--num-seeds); or, with --campaign, the
machine's rate on the campaign's workload against an older commit's.

    python scripts/bench.py                      # Hopper-v5, 40,960 steps per seed, --num-seeds 1 2 5 10
    python scripts/bench.py --steps 102400 --env Walker2d-v5 --num-seeds 1 5
    python scripts/bench.py --campaign --baseline a7f3e9a    # the campaign's workload, this tree against a7f3e9a
    python scripts/bench.py --learner            # where a PPO minibatch step's time goes, eager and compiled

--campaign runs what the campaign runs: two processes at once (one per core), each `ee_ppo.py --schedule
first_exp --num-seeds 5` or `ppo_gasil.py --num-seeds 5`, on Hopper-v5, Walker2d-v5 and HalfCheetah-v5, and a
1-seed `ee_ppo.py --schedule first_exp` process alone (what a user's single run costs). Each
(task, workload) is measured --rounds times for the baseline commit (checked out into a temporary git worktree)
and for this tree, alternately and in ABBA order, so that a machine whose speed drifts weighs on both alike.
The machine's rate is the sum over the processes of seeds x SPS; the table gives each round's pair of
rates, their ratio, and the raw env rates (Gymnasium's single env, envpool's 5 envs) measured in the same run.

Each script runs as a user would run it (its default hyper-parameters, one torch thread), one process
at a time, so the figures are comparable with each other and with the raw rate measured in the same
run. SPS is the script's own final `charts/SPS` figure (each seed's steps / seconds since its loop
started); with S seeds a process makes S x SPS seed-steps per second, and the table gives that and its
ratio to the 1-seed process of the same script. The 1-seed process runs first and again last, and the
ratio is to the mean of the two, so that a machine whose speed drifts during the run shows it (the
two 1-seed figures differ) instead of skewing the ratios. Peak RSS is the child process's maximum resident set
size, also as a ratio to S x the 1-seed process's. A benchmark, not a test: it asserts nothing.

--learner times ppo.py's PPO minibatch step (the update is 320 of them a rollout: 10 epochs x 32 minibatches
of 64) on Hopper's shapes, for 1 and 5 seeds side by side: the loss's forward pass, forward and backward,
the gradient clip and Adam, then the whole step eager and with the loss under torch.compile (each the mean
of 4 rounds, taken alternately), and the single ops the 2x64 tanh MLPs are made of; then the eager step's
CPU time by op (torch.profiler): the matmuls' and tanh layers' shares, the arithmetic that stays at these
hyper-parameters, against every other op's.
"""

import argparse
import contextlib
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

REPO = Path(__file__).resolve().parents[1]
AGENTS = ["ppo.py", "ppo_rnd.py", "ppo_gasil.py", "ee_ppo.py"]


def raw_step_rate(env_id: str, steps: int) -> float:
    """Steps per second of the bare task with uniformly random actions (resets included)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(env.action_space.low, env.action_space.high,
                                               (steps, *env.action_space.shape)).astype(np.float32)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def envpool_step_rate(env_id: str, steps: int, num_envs: int = 5) -> float:
    """Env-steps per second of envpool's backend (wrappers.EnvpoolVectorEnv) with uniformly random actions."""
    sys.path.insert(0, str(REPO))
    from wrappers import EnvpoolVectorEnv

    envs = EnvpoolVectorEnv(env_id, True, num_envs)
    envs.reset(seed=list(range(num_envs)))
    space = envs.single_action_space
    actions = np.random.default_rng(0).uniform(space.low, space.high, (steps // num_envs, num_envs, *space.shape))
    start = time.perf_counter()
    for action in actions.astype(np.float32):
        envs.step(action)
    envs.close()
    return len(actions) * num_envs / (time.perf_counter() - start)


def start_agent(code: Path, script: str, env_id: str, steps: int, num_seeds: int, runs_dir: str,
                extra: list[str] = ()) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(code / script), "--env", env_id, "--total-timesteps", str(steps),
                             "--num-seeds", str(num_seeds), "--runs-dir", runs_dir, "--eval-episodes", "0", *extra],
                            cwd=code, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def finish_agent(process: subprocess.Popen, script: str) -> tuple[int, float]:
    """Wait for an agent script; return its final SPS (per seed) and its peak RSS in MB."""
    output = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    if status != 0:
        sys.exit(f"error: {script} failed:\n{output}")
    return int(re.findall(r"SPS\s+(\d+)", output)[-1]), usage.ru_maxrss / 1024  # ru_maxrss is in KiB on Linux


def run_agent(script: str, env_id: str, steps: int, num_seeds: int, runs_dir: str) -> tuple[int, float]:
    return finish_agent(start_agent(REPO, script, env_id, steps, num_seeds, runs_dir), script)


def learner(repeats: int = 640) -> None:
    import torch

    sys.path.insert(0, str(REPO))
    import ppo

    torch.set_num_threads(1)

    def per_call(function) -> float:
        for _ in range(repeats // 10):
            function()
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        return (time.perf_counter() - start) / repeats * 1e6

    print("| seeds | loss forward | forward + backward | grad clip | Adam (fused) | whole step, eager | "
          "whole step, loss under torch.compile | compile warm-up | tanh of (seeds, 64, 64) | baddbmm 64x64 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    shares = []
    for num_seeds in (1, 5):
        agent = ppo.Agent(11, 3, [torch.Generator().manual_seed(seed) for seed in range(num_seeds)])
        seed_params, flat_grad = ppo.flatten_parameters(agent)
        optimizer = torch.optim.Adam(seed_params, lr=3e-4, eps=1e-5, fused=True)
        obs, actions = torch.randn(num_seeds, 64, 11), torch.randn(num_seeds, 64, 3)
        old_logprobs, advantages, returns, values = (torch.randn(num_seeds, 64) for _ in range(4))

        def loss(obs, actions, old_logprobs, advantages, returns, values):  # ppo.py's, at its defaults
            ratio = (agent.log_prob(obs, actions) - old_logprobs).exp()
            advantages = (advantages - advantages.mean(1, keepdim=True)) / (advantages.std(1, keepdim=True) + 1e-8)
            pg_loss = torch.max(-advantages * ratio, -advantages * torch.clamp(ratio, 0.8, 1.2)).mean(1)
            new_value = agent.get_value(obs)
            v_clipped = values + torch.clamp(new_value - values, -0.2, 0.2)
            v_loss = 0.5 * torch.max((new_value - returns).pow(2), (v_clipped - returns).pow(2)).mean(1)
            return (pg_loss + 0.5 * v_loss).sum()

        def forward_backward(loss_function=loss):
            flat_grad.zero_()
            loss_function(obs, actions, old_logprobs, advantages, returns, values).backward()

        def step(loss_function=loss):
            forward_backward(loss_function)
            ppo.clip_grad_norms(flat_grad, 0.5)
            optimizer.step()

        compiled = torch.compile(loss)
        start = time.perf_counter()
        step(compiled)
        warm_up = time.perf_counter() - start
        hidden, weight, bias = torch.randn(num_seeds, 64, 64), torch.randn(num_seeds, 64, 64), torch.randn(num_seeds, 1, 64)
        figures = [per_call(lambda: loss(obs, actions, old_logprobs, advantages, returns, values)),
                   per_call(forward_backward), per_call(lambda: ppo.clip_grad_norms(flat_grad, 0.5)),
                   per_call(optimizer.step)]
        # eager and compiled steps alternately (ABBA ...), so that a machine whose speed drifts weighs on both alike
        steps = {loss: [], compiled: []}
        for round_index in range(4):
            for function in ((loss, compiled) if round_index % 2 == 0 else (compiled, loss)):
                steps[function].append(per_call(lambda: step(function)))
        figures += [np.mean(steps[loss]), np.mean(steps[compiled])]
        ops = [per_call(lambda: torch.tanh(hidden)), per_call(lambda: torch.baddbmm(bias, hidden, weight))]
        print(f"| {num_seeds} | " + " | ".join(f"{figure:.0f} µs" for figure in figures) + f" | {warm_up:.1f} s | "
              + " | ".join(f"{op:.1f} µs" for op in ops) + " |", flush=True)
        shares.append((num_seeds, arithmetic_shares(step)))
    # The floor the learner cannot go below at these hyper-parameters: the matmuls and tanh layers do the
    # arithmetic; every other op (the loss's small elementwise ops, autograd's bookkeeping, Adam) is per-op cost.
    print("\n| seeds | matmuls (bmm, baddbmm) | tanh forward and backward | every other op |\n|---|---|---|---|")
    for num_seeds, (matmuls, tanh) in shares:
        print(f"| {num_seeds} | {matmuls:.0%} | {tanh:.0%} | {1 - matmuls - tanh:.0%} |")


def arithmetic_shares(step, repeats: int = 200) -> tuple[float, float]:
    """The matmuls' and the tanh layers' shares of a step's CPU time, by torch.profiler's self time per op."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as profiled:
        for _ in range(repeats):
            step()
    self_time = {event.key: event.self_cpu_time_total for event in profiled.key_averages()}
    total = sum(self_time.values())
    matmuls = sum(self_time.get(op, 0) for op in ("aten::bmm", "aten::baddbmm", "aten::mm", "aten::addmm"))
    tanh = sum(self_time.get(op, 0) for op in ("aten::tanh", "aten::tanh_backward"))
    return matmuls / total, tanh / total


CAMPAIGN_TASKS = ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5"]
# (script, flags, processes at once, seeds a process): the campaign's two workloads, and a lone 1-seed process
CAMPAIGN_WORKLOADS = [("ee_ppo.py", ["--schedule", "first_exp"], 2, 5), ("ppo_gasil.py", [], 2, 5),
                      ("ee_ppo.py", ["--schedule", "first_exp"], 1, 1)]


@contextlib.contextmanager
def checkout(commit: str):
    """The commit's tree in a temporary git worktree, removed afterwards."""
    with tempfile.TemporaryDirectory() as parent:
        tree = Path(parent) / "tree"
        added = subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), commit],
                               capture_output=True, text=True)
        if added.returncode != 0:
            sys.exit(f"error: --baseline {commit}: {added.stderr.strip().splitlines()[-1]}")
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], capture_output=True)


def machine_rate(code: Path, script: str, extra: list[str], env_id: str, steps: int, runs_dir: str,
                 processes: int, num_seeds: int) -> int:
    """Seed-steps per second of the machine running `processes` processes of the script at once."""
    started = [start_agent(code, script, env_id, steps, num_seeds, tempfile.mkdtemp(dir=runs_dir), extra)
               for _ in range(processes)]
    return sum(num_seeds * finish_agent(process, script)[0] for process in started)


def campaign(baseline: str, steps: int, rounds: int, tasks: list[str]) -> None:
    print(f"{steps} steps per seed, {os.cpu_count()} CPUs; baseline {baseline}, "
          f"this tree {subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True).stdout.strip()}"
          f"{' (uncommitted changes)' if subprocess.run(['git', '-C', str(REPO), 'status', '--porcelain', '--untracked-files=no'], capture_output=True, text=True).stdout else ''}")
    print("| task | workload | raw env (Gymnasium, 1 env) | raw env (envpool, 5 envs) | baseline, per round | this tree, "
          "per round | this tree / baseline |")
    print("|---|---|---|---|---|---|---|")
    with checkout(baseline) as old, tempfile.TemporaryDirectory() as runs_dir:
        for env_id in tasks:
            raw, raw_envpool = raw_step_rate(env_id, steps), envpool_step_rate(env_id, steps)
            for script, extra, processes, num_seeds in CAMPAIGN_WORKLOADS:
                rates = {old: [], REPO: []}
                for round_index in range(rounds):
                    for code in ((old, REPO) if round_index % 2 == 0 else (REPO, old)):
                        rates[code].append(machine_rate(code, script, extra, env_id, steps, runs_dir, processes,
                                                        num_seeds))
                workload = f"{' '.join([script, *extra])} --num-seeds {num_seeds}, {processes} at once"
                print(f"| {env_id} | `{workload}` | {raw:.0f} | {raw_envpool:.0f} | {', '.join(map(str, rates[old]))} | "
                      f"{', '.join(map(str, rates[REPO]))} | {sum(rates[REPO]) / sum(rates[old]):.2f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--steps", type=int, default=40_960, help="environment steps per agent script")
    parser.add_argument("--agents", nargs="+", default=[a for a in AGENTS if (REPO / a).exists()])
    parser.add_argument("--num-seeds", nargs="+", type=int, default=[1, 2, 5, 10],
                        help="seeds per process to measure (1 is always measured first, as the reference)")
    parser.add_argument("--campaign", action="store_true",
                        help="the campaign's workload (two 5-seed processes at once) against --baseline")
    parser.add_argument("--baseline", default="a7f3e9a", help="with --campaign: the commit to compare against")
    parser.add_argument("--rounds", type=int, default=2, help="with --campaign: measurements of each commit")
    parser.add_argument("--tasks", nargs="+", default=CAMPAIGN_TASKS, help="with --campaign: the tasks")
    parser.add_argument("--learner", action="store_true", help="where a PPO minibatch step's time goes")
    args = parser.parse_args()
    if args.learner:
        learner()
        return
    if args.campaign:
        if args.steps < 2048 or args.rounds < 1:
            parser.error(f"--steps must be at least 2048 and --rounds at least 1, got {args.steps} and {args.rounds}")
        if unknown := [env for env in args.tasks if env not in gym.registry]:
            parser.error(f"unknown task {unknown[0]!r}")
        campaign(args.baseline, args.steps, args.rounds, args.tasks)
        return
    if args.env not in gym.registry:
        parser.error(f"unknown --env {args.env!r}")
    if args.steps < 2048:
        parser.error(f"--steps must be at least one rollout (2048), got {args.steps}")
    if unknown := [a for a in args.agents if not (REPO / a).exists()]:
        parser.error(f"no such agent script: {' '.join(unknown)} (choose from {' '.join(AGENTS)})")
    if bad := [n for n in args.num_seeds if n < 1]:
        parser.error(f"--num-seeds must be positive, got {bad[0]}")
    seed_counts = [1] + sorted(set(args.num_seeds) - {1}) + [1]

    raw = raw_step_rate(args.env, args.steps)
    print(f"{args.env}, {args.steps} steps per seed, {os.cpu_count()} CPUs")
    print("| what | seeds | seed-steps/s | ratio to raw env | x the 1-seed process | peak RSS (MB) | RSS / (seeds x 1-seed RSS) |")
    print("|---|---|---|---|---|---|---|")
    print(f"| raw env step, random actions | | {raw:.0f} | 1.00 | | | |")
    with tempfile.TemporaryDirectory() as runs_dir:
        for script in args.agents:
            measured = [(num_seeds, *run_agent(script, args.env, args.steps, num_seeds, runs_dir))
                        for num_seeds in seed_counts]
            single = [(sps, rss) for num_seeds, sps, rss in measured if num_seeds == 1]
            single_rate, single_rss = np.mean([sps for sps, _ in single]), np.mean([rss for _, rss in single])
            for num_seeds, sps, rss in measured:
                rate = sps * num_seeds
                print(f"| {script} | {num_seeds} | {rate} | {rate / raw:.2f} | {rate / single_rate:.2f} | {rss:.0f} | "
                      f"{rss / (num_seeds * single_rss):.2f} |", flush=True)


if __name__ == "__main__":
    main()
