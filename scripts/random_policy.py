"""The return of a uniformly random policy: the floor a learning agent must clearly beat.

    python scripts/random_policy.py --env Hopper-v5 --episodes 100
    python scripts/random_policy.py --env Hopper-v5 --out results/random_returns.json   # and store it
    python scripts/random_policy.py --env Ant-v5 --policy zero    # the policy that never moves
    python scripts/random_policy.py --env dm_control/pendulum-swingup-v0 --policy zero   # a sparse task: and its success rate
    python scripts/random_policy.py --env dm_control/pendulum-swingup-v0 --policy zero --out results/random_returns.json

Prints the mean and std of the external (dense) episode return, which is also what the episodic task
pays at each episode's end. With --out it also stores them, with the command and the library versions
that made them, under the env's name in a JSON table (other envs' entries are kept): the 0 of
scripts/plot.py's normalised scores. `--policy zero` takes the action 0 at every step instead: where
standing still is rewarded (Ant's healthy reward outweighs no control cost), it says how far below a
trivial policy an agent's failure lies. With --out it is stored as the entry's "zero" (return, std, episodes,
success_rate, command), so a page can set standing still beside random from the same table; the uniform
policy's figures stay the entry's own, as they are the floor plot.py reads, and a uniform --out keeps the
"zero" beside them. The entry's versions are the uniform run's, so the zero one is stored only into an
entry made with the versions it runs with, and never into a missing entry: one holding only "zero" would
have no floor for plot.py to read.

The task is made as the agents make it (wrappers.make_task: dm_control's observations flattened, the sparse
HalfCheetah registered). On a task with a success rule (wrappers.SUCCESS: the sparse tasks) it also prints, and
stores as success_rate, the fraction of episodes that succeeded, and the versions of shimmy and dm-control where
the task is dm_control's.
"""

import argparse
import json
import sys
from importlib.metadata import version
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from wrappers import SUCCESS, make_task, missing_extra  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--policy", default="uniform", help="uniform: actions drawn uniformly from the action "
                        "box; zero: the action 0 at every step")
    parser.add_argument("--out", type=Path, help="a JSON table to store the result in, under the env's name "
                        "(--policy zero: as its \"zero\", beside the uniform policy's stored there first)")
    args = parser.parse_args()
    if args.policy not in ("uniform", "zero"):
        parser.error(f"--policy must be uniform or zero, got {args.policy!r}")
    if missing := missing_extra(args.env):
        parser.error(missing)
    if args.env not in gym.registry:
        parser.error(f"unknown --env {args.env!r}")
    if args.episodes < 1:
        parser.error(f"--episodes must be > 0, got {args.episodes}")
    command = f"python scripts/random_policy.py --env {args.env} --episodes {args.episodes} --seed {args.seed}"
    versions = {name: version(name) for name in ("gymnasium", "mujoco", "numpy")
                + (("shimmy", "dm-control") if args.env.startswith("dm_control/") else ())}
    # Checked before the episodes, which take minutes on a sparse task; the table is read again to write it,
    # so that entries other runs stored meanwhile are kept.
    if args.out and args.policy == "zero":
        entry = json.loads(args.out.read_text()).get(args.env) if args.out.exists() else None
        uniform = f"{command} --out {args.out}"
        if entry is None:
            parser.error(f"--policy zero --out stores standing still beside the uniform policy's entry, and {args.out} "
                         f"has none for {args.env}: store it first with {uniform}")
        if changed := [f"{name} {v}" for name, v in versions.items() if entry.get("versions", {}).get(name) != v]:
            parser.error(f"{args.out}'s {args.env} entry was made with other versions than this run's "
                         f"({', '.join(changed)}): store the uniform policy again first with {uniform}")
    env = gym.wrappers.RecordEpisodeStatistics(make_task(args.env))
    env.action_space.seed(args.seed)
    returns, successes = [], []
    env.reset(seed=args.seed)
    still = np.zeros(env.action_space.shape, env.action_space.dtype)
    while len(returns) < args.episodes:
        action = env.action_space.sample() if args.policy == "uniform" else still
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            returns.append(info["episode"]["r"])
            successes.append(info.get("success"))
            env.reset()
    success = {"success_rate": float(np.mean(successes))} if args.env in SUCCESS else {}
    print(f"{args.env}: {args.policy} policy, {args.episodes} episodes: return {np.mean(returns):.1f} ± {np.std(returns):.1f}"
          + (f", success rate {success['success_rate']:.2f}" if success else ""))
    if args.out:
        table = json.loads(args.out.read_text()) if args.out.exists() else {}
        figures = {"return": float(np.mean(returns)), "std": float(np.std(returns)), "episodes": args.episodes,
                   **success}
        if args.policy == "zero":
            table[args.env]["zero"] = {**figures, "command": f"{command} --policy zero --out {args.out}"}
        else:
            kept = {"zero": table[args.env]["zero"]} if "zero" in table.get(args.env, {}) else {}
            table[args.env] = {**figures, "command": f"{command} --out {args.out}", "versions": versions, **kept}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(dict(sorted(table.items())), indent=1) + "\n")


if __name__ == "__main__":
    main()
