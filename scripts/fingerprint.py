"""The short-run fingerprint of every agent script and schedule, to check that a refactor changes no number.

    python scripts/fingerprint.py run OUT [--cases ppo_s1 ee_interval_s2 ...] [--jobs 2]
    python scripts/fingerprint.py compare BASE OUT

`run` trains each case below (a script and its flags: every script, every schedule and explore mode, both
env backends, 1 and 2 seeds, 2 envs per seed in two cases, a target-KL stop in one) for 4,096 steps, in
OUT/<case>/ (its run directories, and its console output in stdout.txt), with the commit it ran in OUT/commit.txt:
about 20 s a case on one core. The schedule flags put stage switches inside the run. `compare` then says,
case by case, whether BASE and OUT logged the same numbers bit for bit: every TensorBoard scalar but
charts/SPS (scripts/same_numbers.py), every tensor and value of every checkpoint.pt (same_numbers.py
--checkpoints), and the console's lines but the progress lines (their SPS and timing vary); exit status 0
when every case is the same, 1 otherwise.

To check a change: `run` at the base commit into a folder outside the repo (say /root/fingerprint/base),
`run` after the change into another, then `compare` the two.
"""

import argparse
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from same_numbers import same_runs  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHORT = ["--env", "Hopper-v5", "--total-timesteps", "4096", "--num-steps", "512", "--num-minibatches", "4",
         "--update-epochs", "2", "--eval-episodes", "0", "--save-every", "4"]
# Stages that switch inside 4,096 steps: interval explores 512 of every 2,048 steps, first_exp the first
# 1,024, adaptive's stages stall after 1,024 steps without a rise.
EE = ["--period", "2048", "--explore-steps", "1024", "--stall-window", "1024"]
BASES = {
    "ppo": ("ppo", []),
    "ppo_targetkl": ("ppo", ["--update-epochs", "10", "--target-kl", "0.0002"]),  # seeds stop at other epochs
    "rnd": ("ppo_rnd", []),
    "gasil": ("ppo_gasil", []),
    "ee_interval": ("ee_ppo", ["--schedule", "interval", *EE]),
    "ee_first_exp": ("ee_ppo", ["--schedule", "first_exp", *EE]),
    "ee_adaptive": ("ee_ppo", ["--schedule", "adaptive", *EE]),
    "ee_direct": ("ee_ppo", ["--schedule", "direct", *EE]),
    "ee_none": ("ee_ppo", ["--schedule", "interval", "--explore-mode", "none", *EE]),
    "ee_random": ("ee_ppo", ["--schedule", "interval", "--explore-mode", "random", *EE]),
}
CASES = {}
for name, (script, flags) in BASES.items():
    for backend in ("envpool", "gymnasium"):
        for seeds in (1, 2):
            if name == "ppo_targetkl" and (backend, seeds) != ("envpool", 2):
                continue
            suffix = f"_s{seeds}" + ("_gym" if backend == "gymnasium" else "")
            CASES[name + suffix] = (script, [*flags, "--env-backend", backend, "--num-seeds", str(seeds)])
CASES["ee_adaptive_random_s1"] = ("ee_ppo", ["--schedule", "adaptive", "--explore-mode", "random", *EE])
for backend, suffix in (("envpool", ""), ("gymnasium", "_gym")):
    CASES[f"ppo_s2_envs2{suffix}"] = ("ppo", ["--env-backend", backend, "--num-seeds", "2", "--num-envs", "2"])
    CASES[f"ee_interval_s2_envs2{suffix}"] = ("ee_ppo", ["--schedule", "interval", *EE, "--env-backend", backend,
                                                          "--num-seeds", "2", "--num-envs", "2"])


def run_case(out: Path, name: str) -> str:
    script, flags = CASES[name]
    folder = out / name
    folder.mkdir(parents=True)
    result = subprocess.run([sys.executable, str(REPO / f"{script}.py"), *SHORT, *flags, "--runs-dir",
                             str(folder / "runs")], cwd=folder, capture_output=True, text=True)
    (folder / "stdout.txt").write_text(result.stdout)
    return f"{name}: " + ("done" if result.returncode == 0 else f"failed ({result.stderr.strip().splitlines()[-1:]})")


def console(folder: Path) -> list[str]:
    """The console's lines but the progress lines (timing) and the resume line (paths)."""
    return [line for line in (folder / "stdout.txt").read_text().splitlines()
            if " SPS " not in line and not line.startswith("resuming ")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="train every case into OUT")
    run.add_argument("out", type=Path)
    run.add_argument("--cases", nargs="+", choices=sorted(CASES), help="only these (default: all)")
    run.add_argument("--jobs", type=int, default=1, help="cases run at once")
    compare = commands.add_parser("compare", help="whether two folders of cases logged the same numbers")
    compare.add_argument("base", type=Path)
    compare.add_argument("out", type=Path)
    args = parser.parse_args()
    if args.command == "run":
        if args.out.exists():
            parser.error(f"{args.out} exists: give a new folder")
        args.out.mkdir(parents=True)
        commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO, capture_output=True, text=True)
        (args.out / "commit.txt").write_text(commit.stdout)
        with ThreadPoolExecutor(args.jobs) as pool:
            for said in pool.map(lambda name: run_case(args.out, name), args.cases or CASES):
                print(said, flush=True)
        return
    verdicts = {}
    for name in CASES:
        if not (args.base / name / "runs").is_dir() or not (args.out / name / "runs").is_dir():
            continue  # a case that one of the two did not run (run --cases)
        same = same_runs(args.base / name / "runs", args.out / name / "runs", checkpoints=True, every_tag=True,
                         prefix=f"{name}: ")
        lines_same = console(args.base / name) == console(args.out / name)
        print(f"{name}: console " + ("same" if lines_same else "differs"))
        verdicts[name] = bool(same) and lines_same
    for name, same in verdicts.items():
        print(f"{name}: {'SAME' if same else 'DIFFERENT'}")
    print(f"{sum(verdicts.values())} of {len(verdicts)} cases the same")
    sys.exit(0 if verdicts and all(verdicts.values()) else 1)


if __name__ == "__main__":
    main()
