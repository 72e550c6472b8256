"""The one piece the agent scripts share: the paper's *episodic-reward* version of a Gymnasium task.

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

import gymnasium as gym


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
