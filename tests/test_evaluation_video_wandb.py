"""CleanRL's habits: the evaluation after training, --capture-video, and a W&B run that survives --resume."""

import os
import subprocess
import sys
import types

import numpy as np
import pytest
import torch

from conftest import REPO, read_scalars, run_cli, run_main

SHORT = ["--env", "InvertedPendulum-v5", "--total-timesteps", "1024", "--num-steps", "512", "--num-minibatches", "4",
         "--update-epochs", "2"]


@pytest.mark.parametrize("script", ["ppo", "ee_ppo"])
def test_the_evaluation_after_training_is_what_evaluate_py_gives_each_seeds_checkpoint(script, tmp_path, monkeypatch,
                                                                                      capsys):
    module = __import__(script)  # two seeds write two run directories: main() is run here, not by run_main
    monkeypatch.setattr(sys, "argv", [f"{script}.py", *SHORT, "--num-seeds", "2", "--eval-episodes", "3",
                                      "--runs-dir", str(tmp_path / "runs")])
    module.main()
    out = capsys.readouterr().out
    for seed, run_dir in enumerate(sorted((tmp_path / "runs").iterdir()), start=1):
        returns = [value for _, value in read_scalars(run_dir)["eval/episodic_return"]]
        assert [step for step, _ in read_scalars(run_dir)["eval/episodic_return"]] == [0, 1, 2]
        assert f"eval: seed {seed}: return {np.mean(returns):.1f} ± {np.std(returns):.1f} over 3 episodes" in out
        evaluated = subprocess.run([sys.executable, str(REPO / "scripts" / "evaluate.py"), str(run_dir), "--episodes", "3"],
                                   capture_output=True, text=True, timeout=300)
        assert f"dense task:    return {np.mean(returns):.1f} ± {np.std(returns):.1f}" in evaluated.stdout


def test_no_evaluation_with_zero_episodes(tmp_path, monkeypatch):
    scalars = read_scalars(run_main("ppo", SHORT + ["--eval-episodes", "0"], tmp_path, monkeypatch))
    assert "eval/episodic_return" not in scalars and "charts/episodic_return" in scalars


def test_capture_video_records_the_first_envs_episodes_into_the_run_directory(tmp_path, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    result = run_cli("ppo", SHORT + ["--capture-video", "--eval-episodes", "0"], tmp_path)
    if "needs offscreen rendering" in result.stderr:
        pytest.skip(result.stderr.strip())
    assert result.returncode == 0, result.stderr
    (run_dir,) = (tmp_path / "runs").iterdir()
    videos = sorted(path.name for path in (run_dir / "videos").glob("*.mp4"))
    assert videos[:2] == ["rl-video-episode-0.mp4", "rl-video-episode-1.mp4"]  # CleanRL's schedule: 0, 1, 8, ...
    assert "rl-video-episode-8.mp4" in videos and "rl-video-episode-2.mp4" not in videos
    # the run says what stepped its envs: Gymnasium's, which render (envpool's do not)
    assert torch.load(run_dir / "checkpoint.pt", weights_only=False)["args"]["env_backend"] == "gymnasium"


def test_capture_video_without_rendering_is_a_one_line_error_before_training(tmp_path):
    env = {key: value for key, value in os.environ.items() if key != "DISPLAY"}
    result = subprocess.run([sys.executable, str(REPO / "ppo.py"), *SHORT, "--capture-video"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300,
                            env={**env, "MUJOCO_GL": "glfw", "PYTHONPATH": str(REPO)})
    assert result.returncode == 1 and "Traceback" not in result.stderr
    # (glfw warns on stderr first); the error is one line, the last
    assert result.stderr.strip().splitlines()[-1].startswith("error: --capture-video needs offscreen rendering")
    assert not (tmp_path / "runs").exists()


def test_track_then_resume_continues_the_same_wandb_run(tmp_path, monkeypatch):
    inits = []
    fake = types.ModuleType("wandb")
    fake.init = lambda **kwargs: inits.append(kwargs)
    fake.util = types.SimpleNamespace(generate_id=lambda: f"id{len(inits)}")
    monkeypatch.setitem(sys.modules, "wandb", fake)
    run_dir = run_main("ppo", SHORT + ["--track", "--eval-episodes", "0"], tmp_path, monkeypatch)
    assert torch.load(run_dir / "checkpoint.pt", weights_only=True)["wandb_id"] == "id0"
    monkeypatch.setattr(sys, "argv", ["ppo.py", "--resume", str(run_dir), "--track"])
    __import__("ppo").main()
    assert [init["id"] for init in inits] == ["id0", "id0"] and all(init["resume"] == "allow" for init in inits)
    assert inits[1]["name"] == run_dir.name  # the run's own name, not a new one
