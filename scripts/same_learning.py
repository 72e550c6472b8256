"""Whether two record stores learned the same: another env backend, another machine, another commit.

    python scripts/same_learning.py results/envpool results [--cells Hopper-v5/ppo ...]

Each store holds compact records (scripts/records.py) in the layout STORE/{env}/{agent}/seed{S}.json (records a
folder deeper, such as results/parity/, are not read). For every (task, agent) cell with two or more seeds in
both, it prints a Markdown table: each store's final return (mean ± std, ddof 1), the difference of the means
with its Welch 95% interval, and P(A > B), rliable's probability of improvement (the chance that a seed of A
beats a seed of B) with its 95% stratified-bootstrap interval. A cell learns the same, by docs/speed.md's rule,
when the Welch interval contains 0.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from records import record_paths  # noqa: E402
from stats import probability_with_ci, welch  # noqa: E402


def finals(store: Path) -> dict[tuple[str, str], np.ndarray]:
    """(env, agent) -> the final returns of its records, in seed order."""
    cells = {}
    for path in record_paths(store):
        record = json.loads(path.read_text())
        cells.setdefault((record["env"], record["agent"]), []).append((record["seed"], record["final_return"]))
    return {key: np.array([final for _, final in sorted(seeds)]) for key, seeds in cells.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store_a", type=Path)
    parser.add_argument("store_b", type=Path)
    parser.add_argument("--cells", nargs="+", metavar="ENV/AGENT", help="only these cells (default: all in both)")
    args = parser.parse_args()
    for store in (args.store_a, args.store_b):
        if not store.is_dir():
            parser.error(f"no such folder: {store}")
    a, b = finals(args.store_a), finals(args.store_b)
    cells = [tuple(cell.rsplit("/", 1)) for cell in args.cells] if args.cells else sorted(set(a) & set(b))  # an id may hold '/'
    if missing := [f"{env}/{agent}" for env, agent in cells if len(a.get((env, agent), [])) < 2
                   or len(b.get((env, agent), [])) < 2]:
        sys.exit(f"error: {missing[0]} lacks two or more seeds in one of the stores")
    print(f"| task | agent | {args.store_a} | {args.store_b} | A − B [Welch 95% CI] | same by the rule | "
          "P(A > B) [95% CI, rliable bootstrap] |")
    print("|---|---|---|---|---|---|---|")
    for env, agent in cells:
        x, y = a[(env, agent)], b[(env, agent)]
        diff, low, high, _ = welch(x, y)
        p, p_low, p_high = probability_with_ci(x[:, None], y[:, None], min_seeds=2)  # a CI for any cell compared
        print(f"| {env} | {agent} | {x.mean():.1f} ± {x.std(ddof=1):.1f} ({len(x)} seeds) | {y.mean():.1f} ± "
              f"{y.std(ddof=1):.1f} ({len(y)} seeds) | {diff:+.1f} [{low:+.1f}, {high:+.1f}] | "
              f"{'yes' if low <= 0 <= high else 'no: a gap'} | {p:.2f} "
              f"[{p_low:.2f}, {p_high:.2f}] |")


if __name__ == "__main__":
    main()
