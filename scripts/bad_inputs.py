"""Every bad input the agent scripts are tried with, and the error each gets: the README's table.

    python scripts/bad_inputs.py > /tmp/table.md

Runs each command below as a user would and prints a Markdown table of the command, its exit status
and its error message (the line naming the bad value). tests/test_bad_inputs.py checks every row.
"""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# (script, flags, a fragment the error must contain). The PPO core's flags are tried on ppo.py; each
# other script checks them with the same code, and is tried on its own flags.
BAD_INPUTS = [
    ("ppo", ["--env", "Hoper-v5"], "unknown --env 'Hoper-v5'; did you mean Hopper-v5"),
    ("ppo", ["--env", "CartPole-v1"], "--env CartPole-v1 has a Discrete action space; only Box"),
    ("ppo", ["--total-timesteps", "-5"], "--total-timesteps must be > 0, got -5"),
    ("ppo", ["--total-timesteps", "1000"], "--total-timesteps 1000 is less than one rollout"),
    ("ppo", ["--num-envs", "-2"], "--num-envs must be > 0, got -2"),
    ("ppo", ["--num-steps", "0"], "--num-steps must be > 0, got 0"),
    ("ppo", ["--num-minibatches", "0"], "--num-minibatches must be > 0, got 0"),
    ("ppo", ["--num-minibatches", "3"], "is not divisible by --num-minibatches 3"),
    ("ppo", ["--update-epochs", "0"], "--update-epochs must be > 0, got 0"),
    ("ppo", ["--learning-rate", "0"], "--learning-rate must be > 0, got 0.0"),
    ("ppo", ["--gamma", "1.5"], "--gamma must be in (0, 1], got 1.5"),
    ("ppo", ["--gae-lambda", "-0.1"], "--gae-lambda must be in [0, 1], got -0.1"),
    ("ppo", ["--clip-coef", "0"], "--clip-coef must be > 0, got 0.0"),
    ("ppo", ["--ent-coef", "-1"], "--ent-coef must be >= 0, got -1.0"),
    ("ppo", ["--vf-coef", "-1"], "--vf-coef must be >= 0, got -1.0"),
    ("ppo", ["--max-grad-norm", "0"], "--max-grad-norm must be > 0, got 0.0"),
    ("ppo", ["--target-kl", "0"], "--target-kl must be > 0, got 0.0"),
    ("ppo", ["--torch-threads", "0"], "--torch-threads must be > 0, got 0"),
    ("ppo", ["--save-every", "0"], "--save-every must be > 0, got 0"),
    ("ppo", ["--seed", "-1"], "--seed must be >= 0, got -1"),
    ("ppo", ["--num-seeds", "0"], "--num-seeds must be > 0, got 0"),
    ("ppo", ["--track", "--num-seeds", "2"], "--track logs one W&B run per process; it needs --num-seeds 1, got 2"),
    ("ppo", ["--exp-name", "a/b"], "--exp-name 'a/b' must be a non-empty name without '/'"),
    ("ppo", ["--resume", "runs/nowhere"], "no checkpoint at runs/nowhere/checkpoint.pt"),
    ("ppo", ["--num-steps", "many"], "--num-steps"),
    ("ppo", ["--bogus-flag", "3"], "unrecognized arguments: --bogus-flag 3"),
    ("ppo", ["--env-backend", "jax"], "--env-backend"),
    ("ppo", ["--env-backend", "envpool", "--capture-video"], "--capture-video needs --env-backend gymnasium"),
    ("ppo", ["--env-backend", "envpool", "--env", "Hopper-v2"], "envpool is not installed or lacks Hopper-v2"),
    ("ppo_rnd", ["--rnd-coef", "-1"], "--rnd-coef must be >= 0, got -1.0"),
    ("ppo_rnd", ["--rnd-lr", "0"], "--rnd-lr must be > 0, got 0.0"),
    ("ppo_rnd", ["--rnd-output-dim", "0"], "--rnd-output-dim must be > 0, got 0"),
    ("ppo_rnd", ["--update-proportion", "1.5"], "--update-proportion must be in (0, 1], got 1.5"),
    ("ppo_rnd", ["--update-proportion", "0"], "--update-proportion must be in (0, 1], got 0.0"),
    ("ppo_rnd", ["--rnd-num-minibatches", "0"], "--rnd-num-minibatches must be > 0, got 0"),
    ("ppo_rnd", ["--rnd-num-minibatches", "4096"], "--rnd-num-minibatches 4096 is more than the batch"),
    ("ppo_gasil", ["--gasil-alpha", "-0.5"], "--gasil-alpha must be >= 0, got -0.5"),
    ("ppo_gasil", ["--buffer-size", "0"], "--buffer-size must be > 0, got 0"),
    ("ppo_gasil", ["--disc-lr", "-1"], "--disc-lr must be > 0, got -1.0"),
    ("ppo_gasil", ["--disc-epochs", "0"], "--disc-epochs must be > 0, got 0"),
    ("ppo_gasil", ["--disc-num-minibatches", "0"], "--disc-num-minibatches must be > 0, got 0"),
    ("ppo_gasil", ["--disc-num-minibatches", "4096"], "--disc-num-minibatches 4096 is more than the batch"),
    ("ee_ppo", ["--schedule", "sometimes"], "invalid choice 'sometimes' for argument '--schedule'"),
    ("ee_ppo", ["--explore-mode", "curious"], "invalid choice 'curious' for argument '--explore-mode'"),
    ("ee_ppo", ["--period", "0"], "--period must be > 0, got 0"),
    ("ee_ppo", ["--duty", "1.5"], "--duty must be in [0, 1], got 1.5"),
    ("ee_ppo", ["--explore-steps", "-1"], "--explore-steps must be >= 0, got -1"),
    ("ee_ppo", ["--direct-alpha", "2"], "--direct-alpha must be in [0, 1], got 2.0"),
    ("ee_ppo", ["--beta", "-1"], "--beta must be >= 0, got -1.0"),
    ("ee_ppo", ["--schedule", "direct", "--explore-mode", "random"], "--explore-mode random needs an exploration stage"),
    ("ee_ppo", ["--stall-window", "0"], "--stall-window must be > 0, got 0"),
    ("ee_ppo", ["--schedule", "adaptive", "--explore-mode", "random", "--num-seeds", "2"],
     "--schedule adaptive with --explore-mode random needs --num-seeds 1, got 2"),
    ("ee_ppo", ["--rnd-coef", "-2"], "--rnd-coef must be >= 0, got -2.0"),
    ("ee_ppo", ["--buffer-size", "0"], "--buffer-size must be > 0, got 0"),
    ("ee_ppo", ["--update-proportion", "0"], "--update-proportion must be in (0, 1], got 0.0"),
]


def error_line(stderr: str) -> str:
    """The error as one line: ours is one already; tyro frames its parse errors in a box, unframed here."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    if not lines or not lines[0].startswith("╭"):
        return lines[-1] if lines else ""
    message = []
    for line in lines[1:]:
        inner = line.strip("│").strip()
        if not inner.strip("─"):  # the rule under the message
            break
        message.append(inner)
    return " ".join(message)


def main() -> None:
    print("| command | exit | error |\n|---|---|---|")
    for script, flags, _ in BAD_INPUTS:
        result = subprocess.run([sys.executable, f"{script}.py", *flags], cwd=REPO, capture_output=True, text=True)
        print(f"| `python {script}.py {' '.join(flags)}` | {result.returncode} | {error_line(result.stderr)} |",
              flush=True)


if __name__ == "__main__":
    main()
