"""Evaluate a saved agent: deterministic episodes on the dense task and on the episodic one.

    python scripts/evaluate.py runs/Hopper-v5__ee_ppo__1__1700000000
    python scripts/evaluate.py RUN_DIR --checkpoint other.pt --episodes 20 --video videos/

Loads the run's checkpoint.pt (or --checkpoint) with its observation-normalisation statistics, which
the policy cannot act without, rebuilds the actor of the script that wrote it, and acts with the mean
action (no sampling, clipped to the action bounds). Prints the mean and std of the return over
--episodes episodes of the dense task and of the episodic task (which pays the same sum at each
episode's end, so the two agree: a check of the wrapper as much as of the agent).

--video DIR records every dense episode as an MP4 (needs `pip install -e ".[video]"` and an offscreen
OpenGL: MUJOCO_GL=egl works on Linux machines with Mesa or an NVIDIA driver, MUJOCO_GL=osmesa where
libosmesa is installed). Where rendering is not available it says so and evaluates without video.
"""

import argparse
import importlib
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
import ppo  # noqa: E402
from wrappers import EpisodicReward, make_task, missing_extra  # noqa: E402

SCRIPTS = ("ppo", "ppo_rnd", "ppo_gasil", "ee_ppo")


def load(path: Path):
    """The checkpoint's script module, agent and observation statistics, or a one-line error."""
    checkpoint = ppo.read_checkpoint(str(path))  # the same reading, and errors, as every agent script
    script = checkpoint.get("script")
    if script not in SCRIPTS:
        sys.exit(f"error: {path} is not a checkpoint of one of {', '.join(SCRIPTS)}")
    module = importlib.import_module(script)
    env_id = checkpoint["args"]["env"]
    if missing := missing_extra(env_id):
        sys.exit(f"error: {missing}")
    probe = make_task(env_id)  # the task as the agents made it (wrappers.make_task), here and below
    probe.close()
    # A checkpoint holds one seed (a 1-seed run's, or one seed's of a --num-seeds run): a seed axis of 1.
    agent = module.Agent(probe.observation_space.shape[0], probe.action_space.shape[0], [torch.Generator()])
    try:
        agent.load_state_dict(checkpoint["agent"])
    except RuntimeError as error:
        sys.exit(f"error: {path} does not fit {env_id} ({type(error).__name__})")
    obs_rms = module.RunningMeanStd(1, probe.observation_space.shape)
    obs_rms.load_state_dicts([checkpoint["obs_rms"]])
    return checkpoint, agent, obs_rms


def run_episodes(env: gym.Env, agent, obs_rms, episodes: int, seed: int) -> list[float]:
    """The reward each episode pays in total, acting with the clipped mean action."""
    totals = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            with torch.no_grad():
                mean = agent.actor_mean(torch.from_numpy(obs_rms.normalize(obs[None, None], clip=10.0)))[0, 0].numpy()
            obs, reward, terminated, truncated, _ = env.step(np.clip(mean, env.action_space.low, env.action_space.high))
            total += float(reward)
            done = terminated or truncated
        totals.append(total)
    return totals


def video_env(env_id: str, folder: str) -> gym.Env | None:
    """A dense env that records each episode to folder, or None (with the reason) where it cannot."""
    try:
        import moviepy  # noqa: F401  (RecordVideo writes MP4 through it)
    except ImportError:
        print('video: not recorded: it needs moviepy (pip install -e ".[video]")')
        return None
    try:
        env = make_task(env_id, render_mode="rgb_array")
        env.reset(seed=0)
        env.render()
    except Exception as error:  # no OpenGL context: mujoco raises several kinds
        print(f"video: not recorded: offscreen rendering is not available here (MUJOCO_GL="
              f"{os.environ.get('MUJOCO_GL', 'unset')}: {type(error).__name__}: {error}); try MUJOCO_GL=egl or osmesa")
        return None
    return gym.wrappers.RecordVideo(env, folder, episode_trigger=lambda _: True, disable_logger=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--checkpoint", type=Path, help="a checkpoint file (default: RUN_DIR/checkpoint.pt)")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=10_000, help="episode i starts from seed + i")
    parser.add_argument("--video", metavar="DIR", help="record the dense episodes as MP4 files in DIR")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be > 0, got {args.episodes}")
    torch.set_num_threads(1)
    try:
        import mujoco  # noqa: F401  (fails at import when MUJOCO_GL names a backend this machine lacks)
    except Exception as error:
        sys.exit(f"error: MuJoCo does not load with MUJOCO_GL={os.environ.get('MUJOCO_GL')} "
                 f"({type(error).__name__}: {error}); unset it, or try MUJOCO_GL=egl")

    path = args.checkpoint or args.run_dir / "checkpoint.pt"
    checkpoint, agent, obs_rms = load(path)
    env_id = checkpoint["args"]["env"]
    dense_env = (args.video and video_env(env_id, args.video)) or make_task(env_id)
    dense = run_episodes(dense_env, agent, obs_rms, args.episodes, args.seed)
    dense_env.close()
    episodic = run_episodes(EpisodicReward(make_task(env_id)), agent, obs_rms, args.episodes, args.seed)
    print(f"{path} ({checkpoint['script']}, {env_id}, step {checkpoint['global_step']}), "
          f"{args.episodes} deterministic episodes:")
    print(f"dense task:    return {np.mean(dense):.1f} ± {np.std(dense):.1f}")
    print(f"episodic task: return {np.mean(episodic):.1f} ± {np.std(episodic):.1f}")
    if isinstance(dense_env, gym.wrappers.RecordVideo):
        print(f"video: {len(list(Path(args.video).glob('*.mp4')))} MP4 files in {args.video}")


if __name__ == "__main__":
    main()
