"""What the agent scripts share: the paper's *episodic-reward* version of a Gymnasium task, and its vector envs.

Sec. 5.1 of the EE paper: "rather than providing the per timestep reward r_t, we provided the whole
episode reward R = sum_t r_t at the last step of an episode and zero rewards in other steps."

The last step is the one where the wrapped env reports ``terminated`` *or* ``truncated`` (Gymnasium's
``TimeLimit`` truncates MuJoCo tasks at 1000 steps), so a time-limited episode still pays its sum.

Inside ``gymnasium.vector.SyncVectorEnv`` use ``autoreset_mode=AutoresetMode.SAME_STEP`` (what the
agent scripts do): the env is reset in the same ``step`` call that ends the episode, which calls
``reset()`` here and starts a fresh sum. Gymnasium 1.x's default NEXT_STEP mode instead returns one
extra dummy transition (reset observation, reward 0, action ignored) after each episode; this wrapper
stays correct there too (the dummy step goes through ``reset()``, not ``step()``), but a learner would
have to skip that transition, which is why the scripts choose SAME_STEP.
"""

from functools import partial

import gymnasium as gym
import numpy as np


class EpisodicReward(gym.Wrapper):
    """Return reward 0 on every step but the last of an episode, which returns the episode's sum.

    The original dense reward of every step stays visible as ``info["external_reward"]``.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.episode_sum = 0.0

    def reset(self, **kwargs):
        self.episode_sum = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.episode_sum += float(reward)
        info["external_reward"] = float(reward)
        episodic_reward = self.episode_sum if (terminated or truncated) else 0.0
        return obs, episodic_reward, terminated, truncated, info


class EnvpoolVectorEnv:
    """The same tasks as ``SyncVectorEnv`` (SAME_STEP autoreset) over ``RecordEpisodeStatistics`` and
    ``EpisodicReward``, stepped in C++ by envpool: what the agent scripts read of such a vector env, with
    MuJoCo's physics and none of Gymnasium's Python around it per step (docs/speed.md).

    envpool's MuJoCo v5 tasks are Gymnasium's (the same model files, observations, rewards, termination
    and 1,000-step limit; ``tests/test_envpool.py`` checks them against Gymnasium step by step). Three
    differences are bridged here: envpool resets an env on the step *after* its episode ends (NEXT_STEP),
    so that reset is asked for at once, for the ended envs only, and its observation returned in the
    ending step, the last observation in ``infos["final_obs"]``; envpool takes its seeds when made, so
    ``reset(seed=...)`` makes the pool (each env seeded once, as ``reset(seed=...)`` seeds Gymnasium's);
    and its rewards are float32, widened here to float64 before they are summed. The reset noise is the
    task's own distribution, drawn from envpool's generator, not numpy's: the episodes are the same task,
    not the same numbers as Gymnasium's.
    """

    def __init__(self, env_id: str, episodic: bool, num_envs: int, **task_kwargs):
        import envpool

        self.make_pool = partial(envpool.make_gymnasium, env_id, num_envs=num_envs, **task_kwargs)
        reference = gym.make(env_id, **task_kwargs)  # the spaces as Gymnasium gives them (envpool's are the same shapes)
        self.single_observation_space, self.single_action_space = reference.observation_space, reference.action_space
        reference.close()
        self.episodic, self.num_envs, self.pool = episodic, num_envs, None
        self.reset_action = np.zeros((num_envs, *self.single_action_space.shape))  # ignored: envpool resets

    def reset(self, seed: list[int]):
        if self.pool is not None:
            self.pool.close()
        self.pool = self.make_pool(env_seed=list(seed))
        obs, _ = self.pool.reset()
        self.episode_return, self.episode_length = np.zeros(self.num_envs), np.zeros(self.num_envs, dtype=np.int64)
        return obs, {}

    def step(self, actions: np.ndarray):
        obs, reward, terminations, truncations, _ = self.pool.step(actions)
        reward = reward.astype(np.float64)
        self.episode_return += reward
        self.episode_length += 1
        dones = terminations | truncations
        if not dones.any():
            return obs, (np.zeros(self.num_envs) if self.episodic else reward), terminations, truncations, {}
        ended = np.flatnonzero(dones)
        final_obs = np.empty(self.num_envs, dtype=object)
        final_obs[ended] = list(obs[ended])
        infos = {"final_obs": final_obs, "final_info": {"_episode": dones, "episode": {
            "r": np.where(dones, self.episode_return, 0.0), "l": np.where(dones, self.episode_length, 0)}}}
        if self.episodic:
            reward = infos["final_info"]["episode"]["r"]
        reset_obs, _, _, _, reset_info = self.pool.step(self.reset_action[ended], ended)
        obs = obs.copy()
        obs[reset_info["env_id"]] = reset_obs
        self.episode_return[ended], self.episode_length[ended] = 0.0, 0
        return obs, reward, terminations, truncations, infos

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()


class SeedEnvs:
    """The envs of S seeds, E each, in one vector env (``SyncVectorEnv`` with SAME_STEP autoreset, or
    ``EnvpoolVectorEnv``), seen as the agents see them: (seeds, envs, ...) arrays. Env j of seed k is env
    k * E + j of the vector env.

    ``step`` returns the next observations, rewards, terminations and truncations, each (S, E, ...), and
    infos: ``last_obs``, s' of each transition (the next observation, or, where the episode ended, its last
    one: the vector env has already reset that env); and where an episode ended, ``ended`` (S, E) and the
    episode's dense ``episode_return`` and ``episode_length`` (RecordEpisodeStatistics' figures, 0 elsewhere).
    """

    def __init__(self, envs, num_seeds: int, num_envs: int):
        self.envs, self.shape = envs, (num_seeds, num_envs)
        self.single_observation_space, self.single_action_space = envs.single_observation_space, envs.single_action_space

    def reset(self, seeds: list[int]) -> np.ndarray:
        """New episodes in every env: env j of seed k starts from seed seeds[k] + j."""
        obs, _ = self.envs.reset(seed=[seed + j for seed in seeds for j in range(self.shape[1])])
        return obs.reshape(*self.shape, -1)

    def step(self, actions: np.ndarray):
        obs, reward, terminations, truncations, infos = self.envs.step(actions.reshape(-1, actions.shape[-1]))
        obs = obs.reshape(*self.shape, -1)
        seed_infos = {"last_obs": obs}
        if "final_info" in infos:
            ended = (terminations | truncations).nonzero()[0]
            last_obs = seed_infos["last_obs"] = obs.copy()
            last_obs.reshape(-1, obs.shape[-1])[ended] = np.stack(infos["final_obs"][ended])
            episode = infos["final_info"]["episode"]
            seed_infos.update(ended=infos["final_info"]["_episode"].reshape(self.shape),
                              episode_return=episode["r"].reshape(self.shape), episode_length=episode["l"].reshape(self.shape))
        return (obs, reward.reshape(self.shape), terminations.reshape(self.shape), truncations.reshape(self.shape),
                seed_infos)

    def close(self) -> None:
        self.envs.close()
