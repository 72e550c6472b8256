"""scripts/parity.py: CleanRL's Gymnasium-0.29 script under the shims, the tables of our runs against CleanRL's, and a
stop signal passed on to the runs going."""

import signal
import subprocess
import sys
import time

import numpy as np

from conftest import REPO, write_run


# A stand-in for CleanRL's script, written the Gymnasium 0.29 way it is: TransformObservation without a
# space, SyncVectorEnv's default autoreset, infos["final_info"] as a list of per-env dicts.
FAKE_CLEANRL = '''
import sys
import gymnasium as gym
import numpy as np

def make_env():
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("Hopper-v5"))
    return gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10))

envs = gym.vector.SyncVectorEnv([make_env for _ in range(2)])
envs.reset(seed=0)
rewards, returns = [], []
for _ in range(300):
    _, reward, _, _, infos = envs.step(np.zeros((2, 3)))
    rewards.append(reward)
    for info in infos.get("final_info", []):
        if info and "episode" in info:
            returns.append(float(info["episode"]["r"]))
rewards = np.array(rewards)
print(f"argv {sys.argv[1:]} episodes {len(returns)} nonzero {np.count_nonzero(rewards)} sum {rewards.sum():.3f} "
      f"returns {sum(returns):.3f}")
'''


def test_parity_runs_cleanrls_gymnasium_0_29_code_on_the_episodic_task(tmp_path):
    script = tmp_path / "ppo_continuous_action.py"
    script.write_text(FAKE_CLEANRL)
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "parity.py"), "_cleanrl", str(script), "--episodic",
                             "--", "--seed", "3"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    words = result.stdout.split()
    episodes, nonzero = int(words[words.index("episodes") + 1]), int(words[words.index("nonzero") + 1])
    assert "argv ['--seed', '3']" in result.stdout and episodes > 0
    assert nonzero == episodes  # episodic: one reward per episode, at its end, with SAME_STEP autoreset
    paid, logged = float(words[words.index("sum") + 1]), float(words[words.index("returns") + 1])
    assert abs(paid - logged) < 1e-3  # the logged (dense) returns are the episodic rewards paid


def write_parity_runs(folder, env, finals):
    """Finished parity runs (their done files written) of each agent, a seed per final return."""
    steps = np.arange(100, 10_001, 100)
    for agent, values in finals.items():
        for seed, final in enumerate(values, start=1):
            job = folder / agent / env / f"seed{seed}"
            write_run(job / "runs", env, agent, seed, steps, np.where(steps >= 9000, final, 0.0))
            (job / "done").touch()
    return steps


def parity_table(folder):
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "parity.py"), "table", str(folder)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_parity_table_compares_each_variant_with_cleanrl_over_finished_runs_only(tmp_path):
    steps = write_parity_runs(tmp_path, "Hopper-v5", {"cleanrl_ppo": [300.0, 320.0, 340.0], "ppo": [310.0, 330.0, 350.0],
                                                      "ppo_cut_sum": [200.0, 205.0, 210.0]})
    write_run(tmp_path / "ppo_clip10" / "Hopper-v5" / "seeds1-5" / "runs", "Hopper-v5", "ppo_clip10", 1, steps,
              np.ones(len(steps)))  # still running: no done file
    rows = {line.split(" | ")[1]: line for line in parity_table(tmp_path).splitlines()[2:]}
    assert sorted(rows) == ["cleanrl_ppo", "ppo", "ppo_cut_sum"]
    assert "| 3 | 320.0 ± 20.0 | 1: 300, 2: 320, 3: 340 |  |" in rows["cleanrl_ppo"]
    assert "+10.0 [-35.3, +55.3], p = 0.57" in rows["ppo"]  # Welch, df 4: t = 0.61, no detectable difference
    assert "-115.0 [-161.1, -68.9], p = 0.01" in rows["ppo_cut_sum"]  # df ~2.2: a clear gap


def test_parity_table_pools_the_tasks_by_cleanrls_mean_on_each(tmp_path):
    write_parity_runs(tmp_path, "Hopper-v5", {"cleanrl_ppo": [300.0, 320.0, 340.0], "ppo": [310.0, 330.0, 350.0],
                                              "ppo_cut_sum": [200.0, 205.0, 210.0]})
    write_parity_runs(tmp_path, "Walker2d-v5", {"cleanrl_ppo": [100.0, 200.0], "ppo": [150.0, 150.0]})
    pooled = parity_table(tmp_path).split("Pooled over tasks")[1].splitlines()[4:]
    # ppo's ratios: 310/320, 330/320, 350/320, 150/150, 150/150 (mean 1.019); CleanRL's average 1
    assert pooled == ["| Hopper-v5, Walker2d-v5 episodic | ppo | 2 tasks, 5 v 5 seeds | 1.019 ± 0.047 | "
                      "+0.019 [-0.276, +0.314], p = 0.87 |"]  # ppo_cut_sum ran on one task: not pooled


SLOW_CLEANRL = '''
import pathlib, signal, sys, time
signal.signal(signal.SIGTERM, lambda number, frame: (pathlib.Path("got_sigterm").touch(), sys.exit(3)))
pathlib.Path("started").touch()
time.sleep(60)
'''


def test_parity_run_passes_a_stop_signal_on_to_the_run_going_and_starts_no_more(tmp_path):
    script = tmp_path / "ppo_continuous_action.py"
    script.write_text(SLOW_CLEANRL)
    out = tmp_path / "out"
    benchmark = subprocess.Popen([sys.executable, str(REPO / "scripts" / "parity.py"), "run", "--cleanrl", str(script),
                                  "--variants", "--envs", "Hopper-v5", "--seeds", "1", "2", "--workers", "1",
                                  "--out", str(out)], stdout=subprocess.PIPE, text=True)
    first, second = out / "cleanrl_ppo" / "Hopper-v5" / "seed1", out / "cleanrl_ppo" / "Hopper-v5" / "seed2"
    deadline = time.monotonic() + 60
    while not (first / "started").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    benchmark.send_signal(signal.SIGTERM)
    stdout, _ = benchmark.communicate(timeout=60)
    assert (first / "got_sigterm").exists()  # the run going got the signal (ours would write their checkpoint)
    assert not second.exists()  # and the next one never started
    assert benchmark.returncode == 1 and "0 done, 2 stopped" in stdout, stdout
