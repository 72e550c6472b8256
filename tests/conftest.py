"""Helpers shared by the tests: run an agent script's main() in-process, read its TensorBoard events, run
scripts/sweep.sh, write a run directory's events or a compact record, and records of known normalised scores."""

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from torch.utils.tensorboard import SummaryWriter

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wrappers import file_safe_id  # noqa: E402

# A rollout of 512 steps, 4 minibatches, 2 epochs: a few seconds per run, every code path taken.
SMOKE_FLAGS = ["--total-timesteps", "2048", "--num-steps", "512", "--num-minibatches", "4", "--update-epochs", "2"]


def run_main(script: str, flags: list[str], runs_dir: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Run `script`.main() with these flags and return the one run directory it wrote."""
    module = importlib.import_module(script)
    before = set(runs_dir.iterdir()) if runs_dir.exists() else set()
    monkeypatch.setattr(sys, "argv", [f"{script}.py", *flags, "--runs-dir", str(runs_dir)])
    module.main()
    (run_dir,) = set(runs_dir.iterdir()) - before
    return run_dir


def run_cli(script: str, flags: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """Run `python script.py flags` as a user would, from `cwd`."""
    return subprocess.run([sys.executable, str(REPO / f"{script}.py"), *flags], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(REPO)})


def read_scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar tag of a run directory's event files, as (step, value) pairs in logged order."""
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def read_text(run_dir: Path) -> dict[str, str]:
    events = EventAccumulator(str(run_dir), size_guidance={"tensors": 0})
    events.Reload()
    return {tag: events.Tensors(tag)[0].tensor_proto.string_val[0].decode() for tag in events.Tags()["tensors"]}


def assert_clear_error(script: str, flags: list[str], fragment: str, runs_dir: Path, monkeypatch: pytest.MonkeyPatch,
                       capsys: pytest.CaptureFixture) -> None:
    """`script`.main() with these flags must stop before writing anything, with `fragment` in its error:
    our own checks give one line (exit status 1); a value tyro cannot parse gets tyro's framed message
    naming the flag and what is allowed (exit status 2)."""
    module = importlib.import_module(script)
    monkeypatch.setattr(sys, "argv", [f"{script}.py", *flags, "--runs-dir", str(runs_dir)])
    with pytest.raises(SystemExit) as exit_info:
        module.main()
    code = exit_info.value.code
    if isinstance(code, str):
        assert fragment in code and code.startswith("error: ") and "\n" not in code
    else:
        assert code == 2 and fragment in capsys.readouterr().err
    assert not runs_dir.exists() or not list(runs_dir.iterdir())


def write_record(folder: Path, env: str, agent: str, seed: int, final: float, nu: list | None = None,
                 steps: int = 100_000, provenance: dict | None = None, resumes: list | None = (),
                 curve: list | None = None, success: float | None = None) -> None:
    """A compact record as scripts/records.py writes it: the steps in 10 bins, ending at the final return, or with
    curve, its episodic-return bins (steps / len(curve) steps each); with nu (as many bins), an EE agent's; an
    ee_ppo.py agent's flags hold its --explore-steps, --period and --duty defaults (300k, 1M, 0.25); provenance by
    default a clean tree at commit 000...; resumes by default none, and None for a record made before records.py
    noted them (no key); with success, a sparse task's: its success-rate curve, rising as the return does, ends at
    this final success rate."""
    path = folder / file_safe_id(env) / agent / f"seed{seed}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = {"exp_name": agent, "seed": seed, "env": env, "episodic": True, "total_timesteps": steps,
             "num_envs": 1, "num_steps": 2000}
    if agent.startswith(("ee_", "direct_")):
        flags.update(explore_steps=300_000, period=1_000_000, duty=0.25)
    curve = curve or [None] + [final / 2] * 4 + [final] * 5
    path.write_text(json.dumps({
        "agent": agent, "env": env, "seed": seed, "flags": flags, "bin_steps": steps // len(curve),
        "curves": {"episodic_return": curve, **({"nu": nu} if nu else {}),
                   **({"success_rate": [None if v is None else success * v / final if final else success
                                        for v in curve]} if success is not None else {})},
        "final_return": final, **({"final_success_rate": success} if success is not None else {}),
        "final_episodes": 40, "steps": steps, "wall_time_s": 60.0, "sps": 1666,
        "provenance": provenance or {"commit": "0" * 40, "dirty": False},
        **({} if resumes is None else {"resumes": list(resumes)}),
        "run_dir": f"{file_safe_id(env)}__{agent}__{seed}__1700000000"},
        indent=1) + "\n")


SWEEP = str(REPO / "scripts" / "sweep.sh")


def sweep(*args, env=None):
    """Run scripts/sweep.sh with these arguments (and environment), as a user would."""
    return subprocess.run(["bash", SWEEP, *args], capture_output=True, text=True, env=env, timeout=120)


def write_run(folder, env, agent, seed, steps, returns, scalars=None, flags=None):
    """A run directory as the agent scripts name and log it: the returns at the steps, and any more scalars (tag ->
    (steps, values)); with flags (its TEXT tab's), a finished run: charts/SPS at its last step, as records.py asks."""
    writer = SummaryWriter(str(folder / f"{file_safe_id(env)}__{agent}__{seed}__1700000000"))
    for tag, (tag_steps, values) in {"charts/episodic_return": (steps, returns), **(scalars or {})}.items():
        for step, value in zip(tag_steps, values):
            writer.add_scalar(tag, value, step)
    if flags:
        writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + "\n".join(f"|{k}|{v}|" for k, v in flags.items()))
        writer.add_scalar("charts/SPS", 1000, flags["total_timesteps"])
    writer.close()


# Per task: the random policy's return and PPO's mean final return (HalfCheetah's random return is negative).
TASKS = {"Hopper-v5": (18.0, 1000.0), "Walker2d-v5": (2.0, 400.0), "HalfCheetah-v5": (-290.0, 1500.0)}
SPREAD = [-0.2, -0.1, 0.0, 0.1, 0.2]  # each seed's offset in normalised score: symmetric, so IQM = mean


def write_scores(folder, envs, agent, level, seeds=5, tasks=TASKS):
    """An agent's records whose normalised scores (0 = random, 1 = PPO's mean) are level + SPREAD[seed]."""
    for env in envs:
        random_return, ppo_mean = tasks[env]
        for seed, offset in enumerate(SPREAD[:seeds], start=1):
            write_record(folder, env, agent, seed, random_return + (ppo_mean - random_return) * (level + offset))
