"""How far the bounds that docs/results.md's and docs/results_3m.md's rules read move with the bootstrap's seed.

    python scripts/bootstrap_noise.py results [--resamples 2000 10000 50000 100000] [--seeds 20]

report.py prints each interval from one bootstrap (stats.RESAMPLES resamples, seed 0) and draws a rule's bound again
under 20 seeds where it lies within that bootstrap's noise of the rule's threshold (stats.may_cross), saying "at the
rule's edge" where the answer then differs. For each bound it draws again, this prints the bound's range over the
seeds at each resample count, how many seeds put it past the threshold (a lower bound above it, an upper below),
and the share of a draw of 2,000,000 resamples at or past the threshold: the bound is past the threshold with
enough resamples where that share is under 2.5%, and the nearer the share is to 2.5%, the more resamples it takes
to settle. Takes minutes.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import plot  # noqa: E402
import report  # noqa: E402
from stats import redrawn_bounds, resampled  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", type=Path, help="the results store, e.g. results/")
    parser.add_argument("--random-returns", type=Path, default=Path("results/random_returns.json"))
    parser.add_argument("--resamples", type=int, nargs="+", default=[2000, 10_000, 50_000, 100_000])
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    tasks = sorted({env for grid in report.GRIDS.values() for env in grid.tasks})
    randoms, stds = (plot.random_returns(args.random_returns, tasks, key) for key in ("return", "std"))
    records = report.load_records(args.store)[0]
    records_3m = report.load_records(args.store / report.STORE_3M, report.GRIDS_3M, report.STEPS_3M)[0]
    report.NEAR_BOUNDS = []
    report.claims(records, randoms, stds)
    report.claim_section("", "", report.QUESTIONS_3M, report.Page(records_3m, records_1m=records, page_1m="results.md"))
    seen = set()
    for chance, threshold in report.NEAR_BOUNDS:
        key = (chance.label, chance[1], chance[2])
        if key in seen:  # asked twice (question 4 quotes the 1M grid's answer)
            continue
        seen.add(key)
        values = resampled(chance.statistic, *chance.scores, seed=12345, resamples=2_000_000)
        print(f"{chance.label}: {chance[0]:.3f} [{chance[1]:.3f}, {chance[2]:.3f}] as printed; of 2,000,000 "
              f"resamples {np.mean(values <= threshold):.2%} at or below {threshold:g}, "
              f"{np.mean(values < threshold):.2%} below")
        for resamples in args.resamples:
            bounds = redrawn_bounds(chance.statistic, *chance.scores, seeds=range(args.seeds), resamples=resamples)
            low, high = bounds[:, 0], bounds[:, 1]
            print(f"  {resamples:>9,} resamples, {args.seeds} seeds: lower {low.min():.4f}-{low.max():.4f} "
                  f"({np.sum(low > threshold)} above {threshold:g}), upper {high.min():.4f}-{high.max():.4f} "
                  f"({np.sum(high < threshold)} below)", flush=True)


if __name__ == "__main__":
    main()
