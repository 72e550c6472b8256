"""Whether two sets of runs logged the same numbers: two commits, a resume, or a refactor, checked bit for bit.

    python scripts/same_numbers.py RUNS_A RUNS_B [--tags charts/episodic_return losses/value_loss] [--checkpoints]

RUNS_A and RUNS_B are folders of run directories (an agent script's --runs-dir); runs are paired by seed
(the `{env}__{agent}__{seed}__{time}` name). For each pair and each scalar tag both logged (charts/SPS,
a speed, and eval/ aside), it prints `same (N values)` or the first value that differs: its index, step
and the two values, with the significant digits they share. Exit status 0 when every tag of every pair is
the same, 1 otherwise, 2 when the folders hold no runs to pair.

With --checkpoints it also compares each pair's checkpoint.pt, every tensor (torch.equal, dtype and shape
included) and every other value (==, NaN equal to NaN), and prints `checkpoint: same (N tensors, M values)`
or the first entry that differs; what names the run rather than its numbers (its provenance, its run
directories' names, --runs-dir and --resume) is left out. scripts/fingerprint.py uses both to check a
refactor against a base commit.
"""

import argparse
import math
import sys
from pathlib import Path

import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from records import RUN_NAME  # noqa: E402

SKIPPED = ("charts/SPS",)
# What a checkpoint says about where and when its run ran, not what it computed.
NOT_NUMBERS = ("provenance", "run_names", "args.runs_dir", "args.resume")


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


def checkpoint_differences(a, b, where: str = "") -> tuple[str | None, int, int]:
    """The first entry at which two checkpoints (nested dicts, lists, tensors, numbers) differ, or None;
    and how many tensors and other values were compared."""
    if where in NOT_NUMBERS:
        return None, 0, 0
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        same = (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.dtype == b.dtype
                and a.shape == b.shape and torch.equal(a, b))
        return (None if same else f"{where}: tensors differ"), 1, 0
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return f"{where or 'top level'}: keys {sorted(map(str, a))} | {sorted(map(str, b))}", 0, 0
        tensors = values = 0
        for key in a:
            said, t, v = checkpoint_differences(a[key], b[key], f"{where}.{key}" if where else str(key))
            tensors, values = tensors + t, values + v
            if said:
                return said, tensors, values
        return None, tensors, values
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and type(a) is type(b):
        if len(a) != len(b):
            return f"{where}: {len(a)} | {len(b)} entries", 0, 0
        tensors = values = 0
        for index, (x, y) in enumerate(zip(a, b)):
            said, t, v = checkpoint_differences(x, y, f"{where}[{index}]")
            tensors, values = tensors + t, values + v
            if said:
                return said, tensors, values
        return None, tensors, values
    both_nan = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    same = type(a) is type(b) and (a == b or both_nan)
    return (None if same else f"{where}: {a!r} | {b!r}"), 0, 1


def compare_checkpoints(run_a: Path, run_b: Path) -> str:
    a, b = (torch.load(run / "checkpoint.pt", weights_only=False) for run in (run_a, run_b))
    said, tensors, values = checkpoint_differences(a, b)
    return f"differs at {said}" if said else f"same ({tensors} tensors, {values} values)"


def same_runs(runs_a: Path, runs_b: Path, tags: list[str] | None = None, checkpoints: bool = False,
              every_tag: bool = False, prefix: str = "") -> bool | None:
    """Print, for each seed with a run in both folders, each tag's comparison (and its checkpoint's);
    whether all are the same, or None when no seed has a run in both. With every_tag, a tag that only
    one of the pair logged counts as a difference."""
    a, b = runs_by_seed(runs_a), runs_by_seed(runs_b)
    seeds = sorted(set(a) & set(b))
    if not seeds:
        return None
    all_same = True
    for seed in seeds:
        logged_a, logged_b = scalars(a[seed]), scalars(b[seed])
        if every_tag and set(logged_a) != set(logged_b):
            all_same = False
            print(f"{prefix}seed {seed}: tags logged by one run only: {sorted(set(logged_a) ^ set(logged_b))}")
        for tag in tags or sorted(set(logged_a) & set(logged_b)):
            if tag not in logged_a or tag not in logged_b:
                said = f"not logged by {a[seed] if tag not in logged_a else b[seed]}"
            else:
                said = compare(logged_a[tag], logged_b[tag])
            all_same &= said.startswith("same")
            print(f"{prefix}seed {seed} {tag}: {said}")
        if checkpoints:
            said = compare_checkpoints(a[seed], b[seed])
            all_same &= said.startswith("same")
            print(f"{prefix}seed {seed} checkpoint: {said}")
    return all_same


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs_a", type=Path)
    parser.add_argument("runs_b", type=Path)
    parser.add_argument("--tags", nargs="+", help="only these tags (default: every tag both logged)")
    parser.add_argument("--checkpoints", action="store_true", help="also compare each pair's checkpoint.pt")
    args = parser.parse_args()
    for folder in (args.runs_a, args.runs_b):
        if not folder.is_dir():
            parser.error(f"no such folder: {folder}")
    all_same = same_runs(args.runs_a, args.runs_b, args.tags, args.checkpoints)
    if all_same is None:
        print(f"error: no seed has a run in both {args.runs_a} and {args.runs_b}", file=sys.stderr)
        sys.exit(2)
    sys.exit(0 if all_same else 1)

if __name__ == "__main__":
    main()
