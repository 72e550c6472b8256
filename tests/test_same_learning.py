"""scripts/same_learning.py: two record stores' finals, cell by cell, by the Welch interval and rliable's P(A > B)."""

import subprocess
import sys

from conftest import REPO, write_record


def compare(store_a, store_b, *flags):
    return subprocess.run([sys.executable, str(REPO / "scripts" / "same_learning.py"), str(store_a), str(store_b), *flags],
                          capture_output=True, text=True, timeout=120)


def test_a_cell_is_the_same_when_the_welch_interval_holds_zero_and_a_gap_when_not(tmp_path):
    for seed, final in enumerate([100, 110, 120, 130, 140], start=1):
        write_record(tmp_path / "a", "Hopper-v5", "ppo", seed, final)
        write_record(tmp_path / "b", "Hopper-v5", "ppo", seed, final + 5)  # well within the seeds' spread
        write_record(tmp_path / "a", "Walker2d-v5", "ppo", seed, final)
        write_record(tmp_path / "b", "Walker2d-v5", "ppo", seed, final + 500)
        write_record(tmp_path / "b" / "parity", "Hopper-v5", "ppo", seed, 10_000)  # another study's: not read
    result = compare(tmp_path / "a", tmp_path / "b")
    assert result.returncode == 0, result.stderr
    hopper, walker = [line for line in result.stdout.splitlines() if line.startswith("| Hopper") or line.startswith("| Walker")]
    assert "| 120.0 ± 15.8 (5 seeds) | 125.0 ± 15.8 (5 seeds) | -5.0 [" in hopper and "| yes |" in hopper
    assert "| -500.0 [" in walker and "| no: a gap |" in walker and "| 0.00 [0.00, 0.00] |" in walker


def test_a_cell_with_too_few_seeds_is_a_one_line_error(tmp_path):
    for seed in (1, 2):
        write_record(tmp_path / "a", "Hopper-v5", "ppo", seed, 100.0 + seed)
    write_record(tmp_path / "b", "Hopper-v5", "ppo", 1, 100.0)
    result = compare(tmp_path / "a", tmp_path / "b", "--cells", "Hopper-v5/ppo")
    assert result.returncode == 1 and result.stderr.strip() == "error: Hopper-v5/ppo lacks two or more seeds in one of the stores"


def test_a_cell_of_a_task_whose_id_holds_a_slash_is_named_by_its_id(tmp_path, monkeypatch, capsys):
    sys.path.insert(0, str(REPO / "scripts"))
    import same_learning

    task = "dm_control/cartpole-swingup_sparse-v0"  # its records lie under dm_control+cartpole-swingup_sparse-v0/
    for seed, final in enumerate([10, 20, 30], start=1):
        write_record(tmp_path / "a", task, "ppo", seed, final)
        write_record(tmp_path / "b", task, "ppo", seed, final)
    # In-process, the bootstrap stubbed (the test above runs it): only how --cells names the cell is checked here.
    monkeypatch.setattr(same_learning, "probability_with_ci", lambda *args, **kwargs: (0.5, 0.0, 1.0))
    monkeypatch.setattr(sys, "argv", ["same_learning.py", str(tmp_path / "a"), str(tmp_path / "b"), "--cells", f"{task}/ppo"])
    same_learning.main()
    assert f"| {task} | ppo | 20.0 ± 10.0 (3 seeds) |" in capsys.readouterr().out
