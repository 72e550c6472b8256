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

Also the tasks beyond Gymnasium's MuJoCo ones (``make_task``, docs/usage.md#tasks): DeepMind Control's, through
Farama's shimmy (the ``dm-control`` extra), their dict observations flattened (``FlattenDict``), and VIME's sparse
HalfCheetah, registered here at import; each sparse task's success rule (``SUCCESS``, ``EpisodeSuccess``); and
the one file-safe name of an id (``file_safe_id``), for run directories, sweep keys and the records' folders.
"""

import importlib
import warnings
from functools import partial

import gymnasium as gym
import numpy as np

SPARSE_HALF_CHEETAH = "ee-rl/SparseHalfCheetah-v5"
# The tasks with a success rule, and what it means on each. One rule for all three: an episode succeeds when
# any of its steps pays a reward (dense reward > 0), i.e. it reached the sparse reward's target region at least
# once. The question these tasks ask is whether an agent finds the reward at all (hard exploration); how long it
# holds the target is what the return counts (each task pays 1 a step inside it). Gymnasium's MuJoCo
# locomotion tasks have no rule (no goal state, only a rate of progress), so their runs log no success rate.
SUCCESS = {
    "dm_control/cartpole-swingup_sparse-v0": "the pole within ~5.7 degrees of upright (cosine >= 0.995) with the "
                                             "cart within 0.25 of the centre, at some step (it starts hanging down)",
    "dm_control/pendulum-swingup-v0": "the pole within 8 degrees of upright at some step (its start angle is "
                                      "uniform over the circle, so ~4.4% of episodes start inside: the rate's floor)",
    SPARSE_HALF_CHEETAH: "the x position beyond 5 at some step (it starts at 0)",
}
# The namespaces whose ids a package registers when imported: namespace -> (modules, the extra installing them).
EXTRAS = {"dm_control": (("shimmy", "dm_control"), "dm-control")}


def file_safe_id(env_id: str) -> str:
    """env_id as run directories, sweep keys, logs, done markers and record folders name it: a namespace's '/'
    as '+', a character Gymnasium ids never hold (namespace [\\w:-], name [\\w:.-]), so the mapping is one
    to one (env_id_of undoes it) and a MuJoCo id is its own name. scripts/sweep.sh's file_safe is its bash twin."""
    return env_id.replace("/", "+")


def env_id_of(name: str) -> str:
    """The env id whose file-safe name (file_safe_id) this is."""
    return name.replace("+", "/")


def missing_extra(env_id: str) -> str | None:
    """Import the package that registers env_id's namespace, where an optional one does (shimmy registers the
    dm_control/... ids when imported), so that gym.registry knows the id; None then, or the one-line reason
    (without "error: ") where that package is not installed."""
    namespace = env_id.split("/")[0] if "/" in env_id else None
    if namespace not in EXTRAS or env_id in gym.registry:
        return None
    modules, extra = EXTRAS[namespace]
    try:
        with warnings.catch_warnings():  # dm_control imports glfw, which warns where there is no display
            warnings.filterwarnings("ignore", message=".*DISPLAY environment variable is missing")
            for module in modules:
                importlib.import_module(module)
    except ImportError:
        return f'--env {env_id}: needs the {extra} extra: pip install -e ".[{extra}]"'
    return None


def make_task(env_id: str, **kwargs) -> gym.Env:
    """gym.make(env_id, **kwargs) as the agents see the task: a Dict observation flattened (FlattenDict), and on
    a task with a success rule (SUCCESS) each episode's success in the info of its last step (EpisodeSuccess).
    A Gymnasium MuJoCo task is gym.make's env itself."""
    if missing := missing_extra(env_id):
        raise gym.error.DependencyNotInstalled(missing)
    env = gym.make(env_id, **kwargs)
    if isinstance(env.observation_space, gym.spaces.Dict):
        env = FlattenDict(env)
    if env_id in SUCCESS:
        env = EpisodeSuccess(env)
    return env


class FlattenDict(gym.ObservationWrapper):
    """A Dict observation (dm_control's) as one float64 vector: the keys in the space's order (Gymnasium's Dict
    sorts them by name; for cartpole, position then velocity, for pendulum, orientation then velocity: dm_control's
    own order too), each array flattened in C order, concatenated. The same vector as gymnasium.spaces.flatten,
    in one np.concatenate a step (the key order is fixed when the wrapper is made)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        spaces = env.observation_space.spaces
        self.keys = tuple(spaces)
        low = np.concatenate([np.broadcast_to(spaces[key].low, spaces[key].shape) for key in self.keys], axis=None)
        high = np.concatenate([np.broadcast_to(spaces[key].high, spaces[key].shape) for key in self.keys], axis=None)
        self.observation_space = gym.spaces.Box(low.astype(np.float64), high.astype(np.float64), dtype=np.float64)

    def observation(self, observation: dict) -> np.ndarray:
        return np.concatenate([observation[key] for key in self.keys], axis=None, dtype=np.float64)


class EpisodeSuccess(gym.Wrapper):
    """Whether the episode succeeded by its task's rule (SUCCESS: any step with a dense reward > 0), as
    info["success"] (a bool) at its last step, terminated or truncated. It sits on the dense reward, below the
    episodic wrapper, so it means the same on the episodic and the dense task."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.succeeded = False

    def reset(self, **kwargs):
        self.succeeded = False
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.succeeded = self.succeeded or float(reward) > 0
        if terminated or truncated:
            info["success"] = self.succeeded
        return obs, reward, terminated, truncated, info


class SparseHalfCheetahReward(gym.Wrapper):
    """VIME's sparse HalfCheetah (Houthooft et al. 2016): reward 1 on each step after which the x position is
    beyond 5, else 0, on Gymnasium's HalfCheetah-v5 (its observations, dynamics and 1,000-step limit). The x
    position is HalfCheetah-v5's info["x_position"], the root joint's x coordinate; the cheetah starts at 0.
    Only forward counts: rllab implementations of this task that we read test abs(x) > 5 of the torso's centre
    of mass instead, so that running 5 backwards pays too."""

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, float(info["x_position"] > 5.0), terminated, truncated, info


def make_sparse_half_cheetah(**kwargs) -> gym.Env:
    """The entry point of SPARSE_HALF_CHEETAH (gym.make adds the time limit and its other wrappers around it)."""
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv  # imported here: it imports mujoco

    return SparseHalfCheetahReward(HalfCheetahEnv(**kwargs))


if SPARSE_HALF_CHEETAH not in gym.registry:
    gym.register(SPARSE_HALF_CHEETAH, entry_point=make_sparse_half_cheetah, max_episode_steps=1000)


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

    On a task with a success rule (SUCCESS; none of them is among envpool's tasks today, and the scripts refuse
    the sparse tasks with this backend) each ended episode's success is in ``infos["final_info"]["success"]``,
    as SyncVectorEnv gathers EpisodeSuccess's.
    """

    def __init__(self, env_id: str, episodic: bool, num_envs: int, **task_kwargs):
        import envpool

        self.make_pool = partial(envpool.make_gymnasium, env_id, num_envs=num_envs, **task_kwargs)
        reference = gym.make(env_id, **task_kwargs)  # the spaces as Gymnasium gives them (envpool's are the same shapes)
        self.single_observation_space, self.single_action_space = reference.observation_space, reference.action_space
        reference.close()
        self.episodic, self.num_envs, self.pool = episodic, num_envs, None
        self.rates_success = env_id in SUCCESS
        self.reset_action = np.zeros((num_envs, *self.single_action_space.shape))  # ignored: envpool resets

    def reset(self, seed: list[int]):
        if self.pool is not None:
            self.pool.close()
        self.pool = self.make_pool(env_seed=list(seed))
        obs, _ = self.pool.reset()
        self.episode_return, self.episode_length = np.zeros(self.num_envs), np.zeros(self.num_envs, dtype=np.int64)
        self.episode_success = np.zeros(self.num_envs, dtype=bool)
        return obs, {}

    def step(self, actions: np.ndarray):
        obs, reward, terminations, truncations, _ = self.pool.step(actions)
        reward = reward.astype(np.float64)
        self.episode_return += reward
        self.episode_length += 1
        if self.rates_success:
            self.episode_success |= reward > 0
        dones = terminations | truncations
        if not dones.any():
            return obs, (np.zeros(self.num_envs) if self.episodic else reward), terminations, truncations, {}
        ended = np.flatnonzero(dones)
        final_obs = np.empty(self.num_envs, dtype=object)
        final_obs[ended] = list(obs[ended])
        infos = {"final_obs": final_obs, "final_info": {"_episode": dones, "episode": {
            "r": np.where(dones, self.episode_return, 0.0), "l": np.where(dones, self.episode_length, 0)}}}
        if self.rates_success:
            infos["final_info"].update(success=self.episode_success & dones, _success=dones)
            self.episode_success[ended] = False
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
    episode's dense ``episode_return`` and ``episode_length`` (RecordEpisodeStatistics' figures, 0 elsewhere),
    and on a task with a success rule (SUCCESS) its ``success`` (S, E; False elsewhere).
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
            if "success" in infos["final_info"]:
                seed_infos["success"] = infos["final_info"]["success"].reshape(self.shape)
        return (obs, reward.reshape(self.shape), terminations.reshape(self.shape), truncations.reshape(self.shape),
                seed_infos)

    def close(self) -> None:
        self.envs.close()
