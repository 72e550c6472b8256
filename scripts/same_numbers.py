"""Whether two sets of runs logged the same numbers: two commits, a resume, or a refactor, checked bit for bit.

    python scripts/same_numbers.py RUNS_A RUNS_B [--tags charts/episodic_return losses/value_loss]

RUNS_A and RUNS_B are folders of run directories (an agent script's --runs-dir); runs are paired by seed
(the `{env}__{agent}__{seed}__{time}` name). For each pair and each scalar tag both logged (charts/SPS,
a speed, and eval/ aside), it prints `same (N values)` or the first value that differs: its index, step
and the two values, with the significant digits they share. Exit status 0 when every tag of every pair is
the same, 1 otherwise, 2 when the folders hold no runs to pair.
"""

import argparse
import sys
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from records import RUN_NAME  # noqa: E402

SKIPPED = ("charts/SPS",)


def runs_by_seed(folder: Path) -> dict[int, Path]:
    found = {}
    for run in sorted(path for path in folder.iterdir() if path.is_dir()):
        if match := RUN_NAME.match(run.name):
            found[int(match["seed"])] = run
    return found


def scalars(run: Path) -> dict[str, list[tuple[int, float]]]:
    events = EventAccumulator(str(run), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]
            if tag not in SKIPPED and not tag.startswith("eval/")}


def shared_digits(a: float, b: float) -> int:
    """How many leading significant digits a and b share (both printed to 17)."""
    x, y = f"{a:.16e}", f"{b:.16e}"
    if x[-4:] != y[-4:] or (a < 0) != (b < 0):  # another exponent or sign: none
        return 0
    digits = [c for c in x[:-4] if c.isdigit()], [c for c in y[:-4] if c.isdigit()]
    return next((i for i, (c, d) in enumerate(zip(*digits)) if c != d), len(digits[0]))


def compare(a: list[tuple[int, float]], b: list[tuple[int, float]]) -> str:
    for index, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return (f"differs at value {index} (step {x[0]} | {y[0]}): {x[1]!r} | {y[1]!r}, "
                    f"{shared_digits(x[1], y[1])} significant digits shared")
    if len(a) != len(b):
        return f"the first {min(len(a), len(b))} values are the same, then one has {abs(len(a) - len(b))} more"
    return f"same ({len(a)} values)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs_a", type=Path)
    parser.add_argument("runs_b", type=Path)
    parser.add_argument("--tags", nargs="+", help="only these tags (default: every tag both logged)")
    args = parser.parse_args()
    for folder in (args.runs_a, args.runs_b):
        if not folder.is_dir():
            parser.error(f"no such folder: {folder}")
    a, b = runs_by_seed(args.runs_a), runs_by_seed(args.runs_b)
    seeds = sorted(set(a) & set(b))
    if not seeds:
        print(f"error: no seed has a run in both {args.runs_a} and {args.runs_b}", file=sys.stderr)
        sys.exit(2)
    all_same = True
    for seed in seeds:
        logged_a, logged_b = scalars(a[seed]), scalars(b[seed])
        for tag in args.tags or sorted(set(logged_a) & set(logged_b)):
            if tag not in logged_a or tag not in logged_b:
                said = f"not logged by {a[seed] if tag not in logged_a else b[seed]}"
            else:
                said = compare(logged_a[tag], logged_b[tag])
            all_same &= said.startswith("same")
            print(f"seed {seed} {tag}: {said}")
    sys.exit(0 if all_same else 1)


if __name__ == "__main__":
    main()
