"""scripts/same_numbers.py: the first value where two sets of runs part, bit for bit."""

import subprocess
import sys

import numpy as np

from conftest import REPO, write_run


def test_same_numbers_finds_the_first_value_two_sets_of_runs_part_at(tmp_path):
    steps = np.arange(100, 1001, 100)
    returns = np.linspace(1.0, 2.0, len(steps))
    later = returns.copy()
    later[3] = np.nextafter(np.float32(later[3]), np.float32(10))  # one float32 step apart
    for folder, seed_2 in (("a", returns), ("b", later)):
        write_run(tmp_path / folder, "Hopper-v5", "ppo", 1, steps, returns)
        write_run(tmp_path / folder, "Hopper-v5", "ppo", 2, steps, seed_2)
    command = [sys.executable, str(REPO / "scripts" / "same_numbers.py"), str(tmp_path / "a"), str(tmp_path / "b")]
    result = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == "seed 1 charts/episodic_return: same (10 values)"
    assert lines[1].startswith("seed 2 charts/episodic_return: differs at value 3 (step 400 | 400): ")
    assert lines[1].endswith(", 7 significant digits shared")
    (tmp_path / "c").mkdir()
    empty = subprocess.run(command[:2] + [str(tmp_path / "a"), str(tmp_path / "c")], capture_output=True, text=True)
    assert empty.returncode == 2 and "no seed has a run in both" in empty.stderr
