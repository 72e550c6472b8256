"""Benchmark: the raw environment step rate and each agent script's SPS and peak memory, in one run,
for 1 seed and for several seeds side by side in one process (--num-seeds).

    python scripts/bench.py                      # Hopper-v5, 40,960 steps per seed, --num-seeds 1 2 5 10
    python scripts/bench.py --steps 102400 --env Walker2d-v5 --num-seeds 1 5

Each script runs as a user would run it (its default hyper-parameters, one torch thread), one process
at a time, so the figures are comparable with each other and with the raw rate measured in the same
run. SPS is the script's own final `charts/SPS` figure (each seed's steps / seconds since its loop
started); with S seeds a process makes S x SPS seed-steps per second, and the table gives that and its
ratio to the 1-seed process of the same script. The 1-seed process runs first and again last, and the
ratio is to the mean of the two, so that a machine whose speed drifts during the run shows it (the
two 1-seed figures differ) instead of skewing the ratios. Peak RSS is the child process's maximum resident set
size, also as a ratio to S x the 1-seed process's. A benchmark, not a test: it asserts nothing.
"""

import argparse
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


def run_agent(script: str, env_id: str, steps: int, num_seeds: int, runs_dir: str) -> tuple[int, float]:
    """Run one agent script; return its final SPS (per seed) and its peak RSS in MB."""
    process = subprocess.Popen([sys.executable, str(REPO / script), "--env", env_id, "--total-timesteps",
                                str(steps), "--num-seeds", str(num_seeds), "--runs-dir", runs_dir], cwd=REPO,
                               stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    output = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    if status != 0:
        sys.exit(f"error: {script} failed:\n{output}")
    return int(re.findall(r"SPS\s+(\d+)", output)[-1]), usage.ru_maxrss / 1024  # ru_maxrss is in KiB on Linux


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--steps", type=int, default=40_960, help="environment steps per agent script")
    parser.add_argument("--agents", nargs="+", default=[a for a in AGENTS if (REPO / a).exists()])
    parser.add_argument("--num-seeds", nargs="+", type=int, default=[1, 2, 5, 10],
                        help="seeds per process to measure (1 is always measured first, as the reference)")
    args = parser.parse_args()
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
