"""PPO + RND on the EE paper's episodic-reward MuJoCo tasks: the "PPO + RND" baseline (Sec. 5.1).

The reward is r = r_ext + r_exp, Eq. (7) of the paper with nu = 1, where r_exp = ||f^(s') - f(s')||^2
is the Random Network Distillation bonus (Burda et al. 2019; paper Sec. 3.3): the error of a trained
predictor f^ against a fixed random target f on the next observation s'.

One file, read top to bottom, in the style of CleanRL's ``ppo_continuous_action.py``: the arguments,
the env factory, the PPO core, the RND pieces, then the loop (rollout -> bonus -> reward -> GAE ->
clipped-surrogate updates -> predictor update). Its PPO core is ppo.py's, word for word (tests/
test_consistency.py checks it, the advantage and update blocks of the loop included). The run plumbing (argument checks, run
directories, logging, checkpoints and resume) is fenced off at the end of the file, below the loop.

Where the paper is silent we follow the reference RND implementation (Burda et al.), and say so at the
line: the predictor's input is the observation normalised by its own running mean/std and clipped to
[-5, 5]; the bonus is divided by a running std of its discounted return (no mean subtraction); the
predictor trains on a random `update_proportion` of the rollout's observations; the target never
changes. One difference, by choice: the reference gives the bonus its own value head with
non-episodic returns; we sum it into one reward, as Eq. (7) writes it and as ee_ppo.py must (its
reward switches between stages), so the baseline and EE differ only in what the paper varies.

Hyper-parameters: the paper's Table 2 is not available to us, so the defaults are the standard MuJoCo
PPO settings (Schulman et al. 2017, as in CleanRL): lr 3e-4 annealed linearly, 1 env x 2048 steps,
gamma 0.99, GAE lambda 0.95, 10 epochs of 32 minibatches, clip 0.2, value clipping, no entropy bonus,
grad-norm clip 0.5. Networks are 2x64 tanh MLPs (Sec. 5.1), orthogonally initialised, with a
state-independent log-std.

Where this differs from CleanRL's maths, on purpose (each said again at its line): the scaled reward is
not clipped at 10 (it would flatten episodic rewards), a time-limit truncation is bootstrapped on the
dense task, and the reward-scaling statistics take in a rollout at a time.

Seeds side by side (``--num-seeds S``): one process trains seeds seed, seed+1, ..., seed+S-1 as
independent agents. Every tensor of the agent has a leading seed axis: the networks' weights are
(S, out, in) and run as batched matmuls, the envs hand (S, envs, ...) arrays (wrappers.SeedEnvs), the
rollout buffers are (S, steps, envs, ...), so that seed k's batch is row k, and the statistics, the
optimiser state, the gradient-norm clip, the advantage normalisation, the target-KL stop and the RNG
streams are per seed. A 1-seed run is the same code with S = 1. Seed k has its own
envs, its own run directory and checkpoint, and writes what a 1-seed run of that seed writes: the
update is bound by per-op overhead, not arithmetic, so S seeds cost far less than S processes.

Speed (the same maths, run elsewhere):
- the rollout runs the actor in numpy (a 2x64 MLP at batch size 1 costs far less there than in torch,
  whose per-op overhead dominates at that size);
- values and log-probabilities of the whole rollout are computed after it, in one batched torch call,
  with the same (not yet updated) networks, so they equal what a per-step computation would give;
- the parameters live in one flat tensor, so Adam and the gradient clip take one op each;
- torch runs on one thread: on a 2-core machine its default of 2 threads stalls small ops at random.
"""

import difflib
import fcntl
import os
import platform
import random
import signal
import socket
import subprocess
import sys
import time
import warnings
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from typing import Literal

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import tyro
from torch.utils.tensorboard import SummaryWriter

from wrappers import EnvpoolVectorEnv, EpisodicReward, SeedEnvs, file_safe_id, make_task, missing_extra


@dataclass
class Args:
    exp_name: str = os.path.basename(__file__)[: -len(".py")]
    """the name of this experiment (part of the run directory's name)"""
    seed: int = 1
    """seed of the experiment (python, numpy, torch and the environments)"""
    track: bool = False
    """if toggled, also log to Weights and Biases (needs `pip install wandb`)"""
    wandb_project_name: str = "ee-rl"
    """the W&B project name"""
    wandb_entity: str | None = None
    """the W&B entity (team)"""
    runs_dir: str = "runs"
    """TensorBoard logs go to {runs_dir}/{env}__{exp_name}__{seed}__{unix time}"""
    torch_threads: int = 1
    """torch CPU threads; 1 is fastest and stable for 64-unit MLPs (2 stalls at random on 2 cores)"""
    save_every: int = 10
    """write the run directory's checkpoint.pt every this many iterations, and at the end"""
    resume: str | None = None
    """continue the run in this run directory from its checkpoint, with the run's own flags (with
    --num-seeds, any one seed's directory resumes all the seeds of its process)"""
    num_seeds: int = 1
    """train seeds seed, seed+1, ..., seed+num_seeds-1 side by side in this process, each in its own run directory"""
    capture_video: bool = False
    """record videos of each seed's first env (CleanRL's schedule: episodes 0, 1, 8, 27, ..., 1000, then every
    1000th) into its run directory's videos/ (needs moviepy and offscreen OpenGL, e.g. MUJOCO_GL=egl)"""
    env_backend: Literal["gymnasium", "envpool"] = "gymnasium"
    """what steps the envs: Gymnasium's SyncVectorEnv, or envpool (the same MuJoCo tasks stepped in C++;
    pip install envpool; no --capture-video). On the project's machine envpool paid only on Hopper's 5-seed
    processes and slowed a 1-seed one (docs/speed.md). Evaluation always runs on Gymnasium's own task."""
    eval_episodes: int = 10
    """after training, this many deterministic episodes per seed (mean action, frozen observation
    statistics), logged as eval/episodic_return; 0 skips them"""

    # Algorithm specific arguments
    env: str = "Hopper-v5"
    """the Gymnasium id of the task (MuJoCo v5: Hopper, Walker2d, HalfCheetah, Swimmer, Ant, Humanoid; the sparse
    tasks dm_control/cartpole-swingup_sparse-v0 and dm_control/pendulum-swingup-v0, with the dm-control extra, and
    ee-rl/SparseHalfCheetah-v5: docs/usage.md#tasks)"""
    episodic: bool = True
    """pay the episode's summed reward at its last step and 0 elsewhere (the paper's task, Sec. 5.1)"""
    total_timesteps: int = 1_000_000
    """total environment steps of the run"""
    learning_rate: float = 3e-4
    """the Adam learning rate"""
    num_envs: int = 1
    """the number of parallel environments (SyncVectorEnv)"""
    num_steps: int = 2048
    """the number of steps per environment in each rollout"""
    anneal_lr: bool = True
    """anneal the learning rate linearly to 0 over the run"""
    gamma: float = 0.99
    """the discount factor"""
    gae_lambda: float = 0.95
    """the lambda of generalised advantage estimation"""
    num_minibatches: int = 32
    """the number of minibatches each epoch splits the rollout into"""
    update_epochs: int = 10
    """the number of passes over the rollout per update"""
    norm_adv: bool = True
    """normalise the advantages within each minibatch"""
    clip_coef: float = 0.2
    """the surrogate clipping coefficient"""
    clip_vloss: bool = True
    """clip the value loss as in the PPO paper's reference code"""
    ent_coef: float = 0.0
    """the weight of the entropy bonus"""
    vf_coef: float = 0.5
    """the weight of the value loss"""
    max_grad_norm: float = 0.5
    """the maximum global norm of the gradient"""
    target_kl: float | None = None
    """stop an update's epochs early once the approximate KL exceeds this"""

    # RND arguments
    rnd_coef: float = 1.0
    """the weight of the normalised exploration bonus r_exp (1 in Eq. 7)"""
    rnd_lr: float = 1e-4
    """the predictor's Adam learning rate (the reference RND's 1e-4)"""
    rnd_output_dim: int = 64
    """k, the size of the target's and predictor's output embedding"""
    update_proportion: float = 0.25
    """the fraction of each predictor minibatch used to train it (the reference RND's 0.25)"""
    rnd_num_minibatches: int = 4
    """predictor minibatches per epoch (it trains for --update-epochs epochs); fewer and larger than PPO's:
    a regression batches well, and PPO's 64-sample minibatches would slow every iteration"""


# ======== Environments ============================================================================
def make_env(env_id: str, episodic: bool, video_dir: str | None = None):
    def thunk():
        if video_dir:  # --capture-video: CleanRL's RecordVideo, on its default (capped cubic) episode schedule
            env = gym.wrappers.RecordVideo(make_task(env_id, render_mode="rgb_array"), video_dir, disable_logger=True)
        else:
            env = make_task(env_id)  # gym.make, a dict observation flattened, the success rule (wrappers.py)
        # Below the episodic wrapper, so the logged episode return is the true external (dense) sum.
        env = gym.wrappers.RecordEpisodeStatistics(env)
        if episodic:
            env = EpisodicReward(env)
        return env

    return thunk


def make_envs(env_id: str, episodic: bool, num_seeds: int, num_envs: int, video_dirs: list[str], backend: str) -> SeedEnvs:
    """All the seeds' envs in one vector env, handing (seeds, envs, ...) arrays (wrappers.SeedEnvs); seed
    k's first env records videos into video_dirs[k], where given (Gymnasium's backend only).

    SAME_STEP autoreset: the step that ends an episode already returns the next episode's first
    observation (the last one is in infos["last_obs"]), so no dummy cross-episode transition exists.
    envpool's backend gives the same (see wrappers.EnvpoolVectorEnv).
    """
    video_dir = dict(zip(range(0, num_seeds * num_envs, num_envs), video_dirs))
    try:
        if backend == "envpool":
            envs = EnvpoolVectorEnv(env_id, episodic, num_seeds * num_envs)
        else:
            envs = gym.vector.SyncVectorEnv([make_env(env_id, episodic, video_dir.get(i)) for i in range(num_seeds * num_envs)],
                                            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, copy=False)
    except gym.error.Error as error:  # e.g. a registered task whose dependencies are not installed
        sys.exit(f"error: --env {env_id} cannot be made: {str(error).splitlines()[0]}")
    check_spaces(envs, env_id)
    return SeedEnvs(envs, num_seeds, num_envs)


# ======== The PPO core (the same words in every agent script) =====================================
class RunningMeanStd:
    """Running mean and variance of one stream per seed, merged batch by batch (the batch form of
    Welford's update: the same statistics as Gymnasium's normalisation wrappers, in fewer numpy calls).

    The statistics have shape (S, *shape), a batch (S, batch size, *shape): seed k's row takes in only
    seed k's samples. Every seed takes in the same number of samples, so one count serves them all.
    """

    def __init__(self, num_seeds: int, shape=()):
        self.mean = np.zeros((num_seeds, *shape))
        self.var = np.ones((num_seeds, *shape))
        self.count = 1e-4

    def update(self, batch: np.ndarray) -> None:
        total = self.count + batch.shape[1]
        new_mean = self.mean + (batch.mean(1) - self.mean) * (batch.shape[1] / total)
        deviations = (batch - self.mean[:, None]) * (batch - new_mean[:, None])
        self.var = (self.var * self.count + deviations.sum(1)) / total
        self.mean, self.count = new_mean, total

    def normalize(self, x: np.ndarray, clip: float, rows: slice = slice(None)) -> np.ndarray:
        """Whiten x, of shape (S, batch, *shape), by each seed's statistics and clip it to [-clip, clip],
        as float32 network input; with rows, x holds only those seeds' batches."""
        mean, var = self.mean[rows][:, None], self.var[rows][:, None]
        return np.clip((x - mean) / np.sqrt(var + 1e-8), -clip, clip).astype(np.float32)

    def state_dict(self, seed_index: int) -> dict:
        """One seed's statistics, as a 1-seed run saves its own."""
        rows = slice(seed_index, seed_index + 1)
        return {"mean": torch.as_tensor(self.mean[rows]), "var": torch.as_tensor(self.var[rows]), "count": self.count}

    def load_state_dicts(self, states: list[dict]) -> None:
        """The seeds' statistics, one state_dict per seed, in seed order."""
        self.mean = np.concatenate([state["mean"].numpy() for state in states])
        self.var = np.concatenate([state["var"].numpy() for state in states])
        self.count = states[0]["count"]


class ReturnScaler:
    """Divide a reward stream by the running std of its discounted sum, as CleanRL's NormalizeReward
    (Gymnasium's) does, once per rollout: the statistics take in the rollout's sums, then divide all its
    rewards.

    The discounted sum is CleanRL's: sum <- gamma * sum * (1 - terminated) + r. It is cut only at a
    terminal step, before that step's reward is added, so each episode's tail (gamma * G, gamma^2 * G,
    ... after an episodic spike G) runs into the next episode, and a time-limit truncation cuts nothing.
    The sum then has the scale of the discounted return the critic regresses, wherever in an episode the
    reward comes. Cut after every episode's end (as this scaler did until the parity study,
    docs/parity.md), it saw only the bare spike, and the scaled spike grew as sqrt(episode length): 10
    at 100 steps, 32 at 1,000, where CleanRL's stays at 4 to 5 (`python scripts/parity.py scale`); ppo.py
    then stalled near 200 on episodic Hopper while CleanRL's climbed. tests/test_ppo.py checks the
    divisor against Gymnasium's wrapper.

    An episodic reward is one spike of the size of a whole episode's return (hundreds to thousands),
    which would swamp the value loss unscaled; one global divisor keeps the ranking of episodes. Unlike
    CleanRL we do not clip the scaled reward at 10, so that no two episodes are made equal.
    """

    def __init__(self, num_seeds: int, num_envs: int, gamma: float):
        self.return_rms = RunningMeanStd(num_seeds)
        self.discounted_sum = np.zeros((num_seeds, num_envs))
        self.gamma = gamma

    def __call__(self, rewards: np.ndarray, terminations: np.ndarray) -> np.ndarray:
        """Scale a (S, steps, envs) rollout of rewards, each seed by its own statistics; terminations[:, t]
        marks a terminal step t (not a truncation)."""
        sums = np.zeros_like(rewards)
        for step in range(rewards.shape[1]):
            self.discounted_sum = self.discounted_sum * self.gamma * (1 - terminations[:, step]) + rewards[:, step]
            sums[:, step] = self.discounted_sum
        self.return_rms.update(sums.reshape(len(sums), -1))
        return rewards / np.sqrt(self.return_rms.var + 1e-8)[:, None, None]


def layer_init(layer: nn.Linear, generator: torch.Generator, std: float = np.sqrt(2), bias_const: float = 0.0) -> nn.Linear:
    """Orthogonal weights drawn from one seed's generator, constant biases (CleanRL's init)."""
    torch.nn.init.orthogonal_(layer.weight, std, generator=generator)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class SeedMLP(nn.Module):
    """An MLP for S seeds side by side: layer i's weight is (S, out, in), its input (S, batch, in).

    Built from each seed's own nn.Linear layers, so seed k's initial weights are those a 1-seed run of
    seed k draws; each layer then runs as one batched matmul over the seeds.
    """

    def __init__(self, layers_per_seed: list[list[nn.Linear]], activation=torch.tanh):
        super().__init__()
        self.activation = activation
        self.weights = nn.ParameterList([nn.Parameter(torch.stack([layers[i].weight.detach() for layers in layers_per_seed]))
                                         for i in range(len(layers_per_seed[0]))])
        self.biases = nn.ParameterList([nn.Parameter(torch.stack([layers[i].bias.detach() for layers in layers_per_seed]))
                                        for i in range(len(layers_per_seed[0]))])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
            if i < len(self.weights) - 1:
                x = self.activation(x)
        return x


LOG_SQRT_2PI = 0.5 * np.log(2 * np.pi)


class Agent(nn.Module):
    """The actor and critic of S seeds; seed k's weights are drawn from generators[k]."""

    def __init__(self, obs_dim: int, act_dim: int, generators: list[torch.Generator]):
        super().__init__()
        critics = [[layer_init(nn.Linear(obs_dim, 64), g), layer_init(nn.Linear(64, 64), g),
                    layer_init(nn.Linear(64, 1), g, std=1.0)] for g in generators]
        actors = [[layer_init(nn.Linear(obs_dim, 64), g), layer_init(nn.Linear(64, 64), g),
                   layer_init(nn.Linear(64, act_dim), g, std=0.01)] for g in generators]
        self.critic = SeedMLP(critics)
        self.actor_mean = SeedMLP(actors)
        self.actor_logstd = nn.Parameter(torch.zeros(len(generators), act_dim))

    def get_value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

    def log_prob(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        # The diagonal Gaussian's log-density written out: torch.distributions costs more than the maths.
        logstd = self.actor_logstd.unsqueeze(1)
        z = (action - self.actor_mean(obs)) * torch.exp(-logstd)
        return (-0.5 * z.pow(2) - logstd - LOG_SQRT_2PI).sum(-1)

    def entropy(self) -> torch.Tensor:
        # The log-std does not depend on the state, so neither does the entropy: one per seed.
        return (self.actor_logstd + 0.5 + LOG_SQRT_2PI).sum(-1)

    def numpy_actor(self) -> list[np.ndarray]:
        """The actor's parameters as numpy arrays for the rollout: each weight transposed to (S, in, out)
        and copied contiguous (numpy's stacked matmul is slow on strided operands), biases (S, 1, out)."""
        actor = []
        for weight, bias in zip(self.actor_mean.weights, self.actor_mean.biases):
            actor += [np.ascontiguousarray(weight.detach().numpy().transpose(0, 2, 1)), bias.detach().numpy()[:, None]]
        return actor + [self.actor_logstd.detach().numpy()[:, None]]


def flatten_parameters(module: nn.Module) -> tuple[list[nn.Parameter], torch.Tensor]:
    """Move all of a module's parameters, and their gradients, into one (S, P) tensor each: row k holds
    seed k's parameters.

    Each layer's tensors become views into the flat ones, so the maths is unchanged, but Adam and the
    gradient clip then take one op for all the seeds instead of one per layer tensor, which counts for
    these small networks, whose update is bound by per-op overhead. Returns one trainable parameter per
    seed (row k, its .grad row k of the flat gradient) and the flat gradient: zero that in place, so
    that the views stay in place.
    """
    # With S > 1 each layer's view strides across the seeds' rows, which autograd's layout check reports
    # once ("do not obey the gradient layout contract"); the gradient still accumulates in place into
    # the view (tests/test_ppo.py checks the training against per-tensor Adam), which is all this needs.
    warnings.filterwarnings("ignore", message="grad and param do not obey the gradient layout contract")
    params = list(module.parameters())
    num_seeds = params[0].shape[0]
    flat = torch.cat([p.detach().reshape(num_seeds, -1) for p in params], dim=1)
    grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        width = p[0].numel()
        p.data = flat[:, offset:offset + width].view_as(p)
        p.grad = grad[:, offset:offset + width].view_as(p)
        offset += width
    seed_params = [nn.Parameter(row) for row in flat]
    for seed_param, grad_row in zip(seed_params, grad):
        seed_param.grad = grad_row
    return seed_params, grad


def clip_grad_norms(grad: torch.Tensor, max_norm: float) -> None:
    """Scale each seed's gradient (a row of the flat gradient) to a norm of at most max_norm, as
    nn.utils.clip_grad_norm_ does for one: per seed, never one norm over all the seeds."""
    norms = torch.linalg.vector_norm(grad, dim=1, keepdim=True)
    grad.mul_((max_norm / (norms + 1e-6)).clamp(max=1.0))


def actor_mean(actor: list[np.ndarray], obs: np.ndarray) -> np.ndarray:
    """The actors' mean action, with their numpy copy (the rollout's hot path); obs is (S, envs, obs_dim)."""
    w1, b1, w2, b2, w3, b3, _ = actor
    return np.tanh(np.tanh(obs @ w1 + b1) @ w2 + b2) @ w3 + b3


def sample_action(actor: list[np.ndarray], obs: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
    """Draw a ~ N(mean(obs), std); seed k's noise comes from rngs[k]."""
    mean = actor_mean(actor, obs)
    noise = np.empty(mean.shape, dtype=np.float32)
    for seed_noise, rng in zip(noise, rngs):
        rng.standard_normal(dtype=np.float32, out=seed_noise)
    return mean + np.exp(actor[-1]) * noise


def truncation_bootstraps(terminations: np.ndarray, truncations: np.ndarray, episodic: bool) -> np.ndarray:
    """Which finished episodes bootstrap their value target from V(last observation).

    Dense task: a time-limit truncation cut the episode, it did not finish it, so the value of the last
    observation is bootstrapped (Pardo et al. 2018, "Time Limits in RL"; CleanRL treats truncation as
    termination). Episodic task: the time limit is part of the reward's definition (the sum is paid at
    truncation and nothing after it), so truncation is a true end and bootstrapping would add a return
    that the task never pays: there, truncation is termination.
    """
    if episodic:
        return np.zeros_like(truncations)
    return truncations & ~terminations


def compute_advantages(rewards: np.ndarray, values: np.ndarray, next_value: np.ndarray, dones: np.ndarray,
                       gamma: float, gae_lambda: float) -> np.ndarray:
    """Generalised advantage estimation (Schulman et al. 2016) over a (S, steps, envs) rollout.

    dones[:, t] marks that the episode ended at step t (the next observation starts a new one);
    next_value (S, envs) is V of the observation that follows the rollout. Each seed and env is an
    independent stream.
    """
    advantages = np.zeros_like(rewards)
    last_gae = np.zeros_like(next_value)
    for step in reversed(range(rewards.shape[1])):
        following_value = next_value if step == rewards.shape[1] - 1 else values[:, step + 1]
        nonterminal = 1.0 - dones[:, step]
        delta = rewards[:, step] + gamma * following_value * nonterminal - values[:, step]
        last_gae = delta + gamma * gae_lambda * nonterminal * last_gae
        advantages[:, step] = last_gae
    return advantages


def ppo_loss(agent: Agent, obs: torch.Tensor, actions: torch.Tensor, logprobs: torch.Tensor, advantages: torch.Tensor,
             returns: torch.Tensor, values: torch.Tensor, args) -> tuple[torch.Tensor, ...]:
    """The loss of the PPO paper on an (S, minibatch) batch: the clipped surrogate L^CLIP (Eq. 2 of the EE
    paper), the clipped value loss and the entropy bonus, each seed's its own mean over its own
    minibatch. Returns the loss, its three terms, and the log-ratio and ratio of the new policy to the old."""
    logratio = agent.log_prob(obs, actions) - logprobs
    ratio = logratio.exp()
    if args.norm_adv:
        advantages = (advantages - advantages.mean(1, keepdim=True)) / (advantages.std(1, keepdim=True) + 1e-8)
    pg_loss = torch.max(-advantages * ratio, -advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)).mean(1)

    new_value = agent.get_value(obs)
    if args.clip_vloss:
        v_clipped = values + torch.clamp(new_value - values, -args.clip_coef, args.clip_coef)
        v_loss = 0.5 * torch.max((new_value - returns).pow(2), (v_clipped - returns).pow(2)).mean(1)
    else:
        v_loss = 0.5 * (new_value - returns).pow(2).mean(1)

    entropy = agent.entropy()
    return pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss, pg_loss, v_loss, entropy, logratio, ratio


def step_seeds(optimizer: torch.optim.Optimizer, seed_params: list[nn.Parameter], flat_grad: torch.Tensor,
               updating: torch.Tensor) -> None:
    """optimizer.step() for the seeds whose update goes on: Adam skips a seed whose gradient is None, one
    whose target-KL stop was hit."""
    for seed_param, grad_row, seed_updating in zip(seed_params, flat_grad, updating.tolist()):
        seed_param.grad = grad_row if seed_updating else None
    optimizer.step()


# ======== RND: the exploration bonus r_exp = ||f^(s') - f(s')||^2 (Sec. 3.3) ======================
def rnd_network(obs_dim: int, output_dim: int, generators: list[torch.Generator]) -> SeedMLP:
    """The target f and the predictor f^ share this 2x64 ReLU shape (Sec. 5.1); each gets its own random
    init, per seed from that seed's generator."""
    return SeedMLP([[layer_init(nn.Linear(obs_dim, 64), g), layer_init(nn.Linear(64, 64), g),
                     layer_init(nn.Linear(64, output_dim), g)] for g in generators], activation=torch.relu)


def rnd_input(raw_obs: np.ndarray, rnd_obs_rms: RunningMeanStd) -> torch.Tensor:
    """The reference RND's input: the observation whitened by RND's own running statistics, clipped to [-5, 5]."""
    return torch.from_numpy(rnd_obs_rms.normalize(raw_obs, clip=5.0))


def rnd_bonus(predictor: nn.Module, target: nn.Module, inputs: torch.Tensor) -> torch.Tensor:
    """r_exp = ||f^(s') - f(s')||^2 (paper Sec. 3.3), for a whole (S, batch) at once."""
    with torch.no_grad():
        return (predictor(inputs) - target(inputs)).pow(2).sum(-1)


def exploration_bonus(rnd_predictor: SeedMLP, rnd_target: SeedMLP, rnd_obs_rms: RunningMeanStd,
                      next_raw_obs: np.ndarray) -> tuple[np.ndarray, torch.Tensor]:
    """The raw r_exp of a whole (S, steps, envs) rollout of s' in one batch, from the predictor as it was
    while acting, and the predictor's inputs (its training data, each seed's (steps x envs) transitions in
    time order). RND's input statistics first take in this rollout, so even the first rollout's input is
    whitened."""
    seed_next_raw_obs = next_raw_obs.reshape(len(next_raw_obs), -1, next_raw_obs.shape[-1])
    rnd_obs_rms.update(seed_next_raw_obs)
    inputs = rnd_input(seed_next_raw_obs, rnd_obs_rms)
    raw_r_exp = rnd_bonus(rnd_predictor, rnd_target, inputs).numpy()
    return raw_r_exp.reshape(next_raw_obs.shape[:3]), inputs


def train_predictor(predictor: nn.Module, target: nn.Module, optimizer: torch.optim.Optimizer, inputs: torch.Tensor,
                    epochs: int, num_minibatches: int, update_proportion: float,
                    generators: list[torch.Generator]) -> np.ndarray:
    """Regress f^ onto the fixed f; return each seed's mean loss. Each minibatch trains on a random
    `update_proportion` of its samples (the reference RND's mask, which slows the predictor so that the
    bonus does not vanish at once). inputs is (S, batch, obs_dim); seed k shuffles with generators[k]."""
    with torch.no_grad():
        targets = target(inputs)
    minibatch_size = inputs.shape[1] // num_minibatches
    kept = max(1, int(minibatch_size * update_proportion))
    each_seed = torch.arange(len(inputs)).unsqueeze(1)
    losses = []
    for _ in range(epochs):
        perm = torch.stack([torch.randperm(inputs.shape[1], generator=generator) for generator in generators])
        for start in range(0, minibatch_size * num_minibatches, minibatch_size):
            mb = perm[:, start:start + minibatch_size][:, :kept]  # a random subset: perm is random
            loss = (predictor(inputs[each_seed, mb]) - targets[each_seed, mb]).pow(2).sum(-1).mean(1)
            optimizer.zero_grad(set_to_none=False)
            loss.sum().backward()  # each seed's predictor gets the gradient of its own loss
            optimizer.step()
            losses.append(loss.detach())
    return torch.stack(losses).mean(0).numpy()


# ======== The loop ================================================================================
def main() -> None:
    args, seeds, run_dirs, checkpoints, wandb_id = start_run("ppo_rnd")
    num_seeds, num_envs = args.num_seeds, args.num_envs
    batch_size = num_envs * args.num_steps  # per seed
    minibatch_size = batch_size // args.num_minibatches
    num_iterations = args.total_timesteps // batch_size

    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    rngs = [np.random.default_rng(seed) for seed in seeds]  # each seed's action noise
    generators = [torch.Generator().manual_seed(seed) for seed in seeds]  # each seed's weights, then minibatches

    # One vector env for all the seeds, seen as (seeds, envs, ...) arrays; each seed's first env films.
    video_dirs = [os.path.join(run_dir, "videos") for run_dir in run_dirs] if args.capture_video else []
    envs = make_envs(args.env, args.episodic, num_seeds, num_envs, video_dirs, args.env_backend)
    obs_dim, act_dim = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    act_low, act_high = envs.single_action_space.low, envs.single_action_space.high

    agent = Agent(obs_dim, act_dim, generators)
    seed_params, flat_grad = flatten_parameters(agent)
    optimizer = torch.optim.Adam(seed_params, lr=args.learning_rate, eps=1e-5, fused=True)
    rnd_target = rnd_network(obs_dim, args.rnd_output_dim, generators).requires_grad_(False)  # f: fixed for ever
    rnd_predictor = rnd_network(obs_dim, args.rnd_output_dim, generators)
    rnd_params, _ = flatten_parameters(rnd_predictor)
    rnd_optimizer = torch.optim.Adam(rnd_params, lr=args.rnd_lr, fused=True)
    rnd_obs_rms = RunningMeanStd(num_seeds, (obs_dim,))

    # Observation normalisation (CleanRL's NormalizeObservation + clip to [-10, 10]). MuJoCo state
    # components differ in scale by orders of magnitude; with an episodic reward the critic must
    # regress a return that appears only at the end from these inputs, so badly scaled inputs cost more.
    obs_rms = RunningMeanStd(num_seeds, (obs_dim,))
    normalize = partial(obs_rms.normalize, clip=10.0)

    # Reward scaling (CleanRL's NormalizeReward): see ReturnScaler. The bonus gets its own scaler: the
    # reference RND divides it by the running std of its discounted return.
    reward_scaler = ReturnScaler(num_seeds, num_envs, args.gamma)
    exploration_scaler = ReturnScaler(num_seeds, num_envs, args.gamma)

    # The rollout, laid out as the update reads it: seed k's transitions in row k, in time order.
    rollout_shape = (num_seeds, args.num_steps, num_envs)
    obs_buf = np.zeros((*rollout_shape, obs_dim), dtype=np.float32)
    actions_buf = np.zeros((*rollout_shape, act_dim), dtype=np.float32)
    # r_ext stored step after step in memory (a transposed view): ReturnScaler's statistics sum in memory
    # order, and this is the order they have summed in since before the buffers were seed-major.
    rewards_buf = np.zeros((args.num_steps, num_seeds, num_envs)).transpose(1, 0, 2)
    dones_buf = np.zeros(rollout_shape, dtype=bool)
    terminations_buf = np.zeros(rollout_shape, dtype=bool)  # true ends only, for the reward scalers (as CleanRL's)
    # Steps whose value target bootstraps from the value of the episode's last observation.
    bootstrap_buf = np.zeros(rollout_shape, dtype=bool)
    final_obs_buf = np.zeros((*rollout_shape, obs_dim), dtype=np.float32)
    # s' of each step, unnormalised, for the bonus: at an episode's end its last observation, not the reset one.
    next_raw_obs_buf = np.zeros((*rollout_shape, obs_dim))

    if checkpoints:  # everything but the envs, which start fresh episodes (the open ones are dropped)
        with checkpoint_fit(args.resume):
            restore_ppo(checkpoints, agent, optimizer, seed_params, obs_rms, reward_scaler.return_rms, generators, rngs)
            restore_rnd(checkpoints, rnd_predictor, rnd_target, rnd_optimizer, rnd_params, rnd_obs_rms)
            exploration_scaler.return_rms.load_state_dicts([checkpoint["bonus_rms"] for checkpoint in checkpoints])
    global_step, first_iteration = resume_point(checkpoints, run_dirs)

    writers, run_provenance = open_writers(run_dirs, vars(args), seeds, global_step, resumed=checkpoints is not None)
    stop_signals = catch_stop_signals()

    start_step, start_time = global_step, time.time()
    last_print = start_time
    recent_returns = [deque(maxlen=10) for _ in seeds]
    raw_obs = envs.reset([seed + global_step for seed in seeds])
    obs_rms.update(raw_obs)
    next_obs = normalize(raw_obs)

    for iteration in range(first_iteration, num_iterations + 1):
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = (1.0 - (iteration - 1.0) / num_iterations) * args.learning_rate
        actor = agent.numpy_actor()
        bootstrap_buf[:] = False

        # The rollout
        for step in range(args.num_steps):
            global_step += num_envs
            obs_buf[:, step] = next_obs
            action = sample_action(actor, next_obs, rngs)
            actions_buf[:, step] = action  # stored unclipped: the log-prob is of what the policy sampled
            raw_obs, rewards_buf[:, step], terminations, truncations, infos = envs.step(np.clip(action, act_low, act_high))
            dones_buf[:, step], terminations_buf[:, step] = terminations | truncations, terminations
            next_raw_obs_buf[:, step] = infos["last_obs"]
            obs_rms.update(raw_obs)
            next_obs = normalize(raw_obs)

            if "ended" in infos:
                bootstrap_buf[:, step] = truncation_bootstraps(terminations, truncations, args.episodic)
                if bootstrap_buf[:, step].any():
                    final_obs_buf[:, step] = normalize(infos["last_obs"])
                log_episodes(writers, recent_returns, infos, global_step)

        # The bonus: r_exp of the whole rollout in one batch
        raw_r_exp, rnd_inputs = exploration_bonus(rnd_predictor, rnd_target, rnd_obs_rms, next_raw_obs_buf)
        r_exp = exploration_scaler(raw_r_exp.astype(np.float64), terminations_buf)

        # The reward: Eq. (7) with nu = 1, each term divided by the running std of its discounted return
        r_ext = reward_scaler(rewards_buf, terminations_buf)
        rewards = r_ext + args.rnd_coef * r_exp

        # --- values and advantages ---
        # Values and log-probs of the whole rollout in one batch, from the networks that acted; each
        # seed's batch is its row of the buffers: its (steps x envs) transitions in time order.
        b_obs, b_actions = torch.from_numpy(obs_buf).flatten(1, 2), torch.from_numpy(actions_buf).flatten(1, 2)
        with torch.no_grad():
            b_logprobs = agent.log_prob(b_obs, b_actions)
            values = agent.get_value(b_obs).numpy().reshape(rollout_shape).astype(np.float64)
            next_value = agent.get_value(torch.from_numpy(next_obs)).numpy().astype(np.float64)
            if bootstrap_buf.any():
                final_values = agent.get_value(torch.from_numpy(final_obs_buf).flatten(1, 2)).numpy().reshape(rollout_shape)
                rewards[bootstrap_buf] += args.gamma * final_values[bootstrap_buf]

        advantages = compute_advantages(rewards, values, next_value, dones_buf, args.gamma, args.gae_lambda)
        check_finite("advantages", advantages, global_step)
        returns = advantages + values
        b_advantages, b_returns, b_values = (torch.from_numpy(x.astype(np.float32)).flatten(1, 2)
                                             for x in (advantages, returns, values))
        # ---

        trained_idx, num_epochs = torch.arange(batch_size), args.update_epochs  # every transition trains

        # --- ppo update ---
        # Epochs of minibatch steps on ppo_loss; the sum of the seeds' losses gives each seed its own gradient.
        each_seed = torch.arange(num_seeds).unsqueeze(1)  # indexes (S, batch) with perm
        updating = torch.ones(num_seeds, dtype=torch.bool)  # False once a seed's target-KL stop is hit
        clipped_fraction, epochs_done = torch.zeros(num_seeds), torch.zeros(num_seeds)
        logged = {}  # each seed's figures of the last minibatch it trained on, as CleanRL logs them
        for _ in range(num_epochs):
            # Shuffle once per epoch; the minibatches are then contiguous slices (views, no copies). A seed whose
            # target-KL stop was hit draws no more shuffles: its generator goes on as it does alone.
            perm = trained_idx[torch.stack([torch.randperm(len(trained_idx), generator=generator) if seed_updating
                                            else torch.arange(len(trained_idx))  # a stand-in it does not train on
                                            for generator, seed_updating in zip(generators, updating.tolist())])]
            shuffled = [batch[each_seed, perm] for batch in (b_obs, b_actions, b_logprobs, b_advantages, b_returns, b_values)]
            ratios = []  # detached, for the clip fraction, counted once per epoch
            for start in range(0, minibatch_size * args.num_minibatches, minibatch_size):
                mb = slice(start, start + minibatch_size)
                loss, pg_loss, v_loss, entropy, logratio, ratio = ppo_loss(agent, *(batch[:, mb] for batch in shuffled), args)
                ratios.append(ratio.detach())
                flat_grad.zero_()
                loss.sum().backward()
                clip_grad_norms(flat_grad, args.max_grad_norm)
                step_seeds(optimizer, seed_params, flat_grad, updating)

            with torch.no_grad():  # of the epoch's last minibatch, as CleanRL logs and checks it
                approx_kl = ((ratio - 1) - logratio).mean(1)  # http://joschu.net/blog/kl-approx.html
                for name, value in (("policy_loss", pg_loss), ("value_loss", v_loss), ("entropy", entropy),
                                    ("approx_kl", approx_kl)):
                    logged[name] = torch.where(updating, value.detach(), logged.get(name, value.detach()))
                clipped_fraction += ((torch.cat(ratios, 1) - 1.0).abs() > args.clip_coef).float().mean(1) * updating
                epochs_done += updating
            if args.target_kl is not None:
                updating &= logged["approx_kl"] <= args.target_kl
                if not updating.any():
                    break
        # ---
        check_finite("loss", [logged["policy_loss"].numpy(), logged["value_loss"].numpy()], global_step)
        check_finite("parameters", [p.detach().numpy() for p in seed_params], global_step)
        rnd_loss = train_predictor(rnd_predictor, rnd_target, rnd_optimizer, rnd_inputs, args.update_epochs,
                                   args.rnd_num_minibatches, args.update_proportion, generators)
        check_finite("RND loss", rnd_loss, global_step)

        # Logging and the checkpoint
        sps = int((global_step - start_step) / (time.time() - start_time))
        log_ppo_update(writers, global_step, optimizer.param_groups[0]["lr"], logged, clipped_fraction, epochs_done,
                       returns, values, sps)
        log_rnd(writers, global_step, raw_r_exp, r_exp, rnd_loss)
        for writer in writers:
            writer.flush()  # an interrupted run keeps every finished iteration's curve
        if iteration % args.save_every == 0 or iteration == num_iterations or stop_signals:
            save_checkpoints(run_dirs, [{
                **run_state("ppo_rnd", vars(args), run_dirs, run_provenance, wandb_id, seeds[k], iteration, global_step),
                **ppo_state(k, agent, optimizer, seed_params, obs_rms, reward_scaler.return_rms, generators[k], rngs[k]),
                **rnd_state(k, rnd_predictor, rnd_target, rnd_optimizer, rnd_params, rnd_obs_rms),
                "bonus_rms": exploration_scaler.return_rms.state_dict(k)}
                for k in range(num_seeds)])
        last_print = print_progress(last_print, iteration, num_iterations, global_step, args.total_timesteps,
                                    recent_returns, sps)
        if iteration < num_iterations:
            stop_if_signalled(stop_signals, envs, global_step, run_dirs)

    envs.close()

    # CleanRL's evaluation after training: deterministic episodes of each seed's final policy
    if args.eval_episodes:
        log_evaluation(writers, seeds, evaluate(agent, normalize, args.env, args.episodic, args.eval_episodes))
    for writer in writers:
        writer.close()


# ==================================================================================================
# Run plumbing: argument checks, run directories, logging, checkpoints and resume. Nothing below
# changes what the agent computes.
# ==================================================================================================


def check_args(args: Args) -> None:
    """Stop with a one-line error naming the first bad value, before anything is built."""
    for flag in ("total_timesteps", "num_envs", "num_steps", "num_minibatches", "update_epochs",
                 "torch_threads", "save_every", "learning_rate", "clip_coef", "max_grad_norm", "num_seeds",
                 "rnd_lr", "rnd_output_dim", "rnd_num_minibatches"):
        if not getattr(args, flag) > 0:
            sys.exit(f"error: --{flag.replace('_', '-')} must be > 0, got {getattr(args, flag)}")
    for flag in ("ent_coef", "vf_coef", "eval_episodes", "rnd_coef"):
        if not getattr(args, flag) >= 0:
            sys.exit(f"error: --{flag.replace('_', '-')} must be >= 0, got {getattr(args, flag)}")
    if args.seed < 0:
        sys.exit(f"error: --seed must be >= 0, got {args.seed}")
    if args.track and args.num_seeds > 1:
        sys.exit(f"error: --track logs one W&B run per process; it needs --num-seeds 1, got {args.num_seeds}")
    if not args.exp_name or "/" in args.exp_name:
        sys.exit(f"error: --exp-name {args.exp_name!r} must be a non-empty name without '/'")
    if not 0 < args.gamma <= 1:
        sys.exit(f"error: --gamma must be in (0, 1], got {args.gamma}")
    if not 0 <= args.gae_lambda <= 1:
        sys.exit(f"error: --gae-lambda must be in [0, 1], got {args.gae_lambda}")
    if args.target_kl is not None and not args.target_kl > 0:
        sys.exit(f"error: --target-kl must be > 0, got {args.target_kl}")
    if not 0 < args.update_proportion <= 1:
        sys.exit(f"error: --update-proportion must be in (0, 1], got {args.update_proportion}")
    batch_size = args.num_envs * args.num_steps
    if args.rnd_num_minibatches > batch_size:
        sys.exit(f"error: --rnd-num-minibatches {args.rnd_num_minibatches} is more than the batch "
                 f"(--num-envs x --num-steps = {batch_size})")
    if batch_size % args.num_minibatches:
        sys.exit(f"error: the batch (--num-envs x --num-steps = {batch_size}) is not divisible by "
                 f"--num-minibatches {args.num_minibatches}")
    if args.total_timesteps < batch_size:
        sys.exit(f"error: --total-timesteps {args.total_timesteps} is less than one rollout "
                 f"(--num-envs x --num-steps = {batch_size})")
    if missing := missing_extra(args.env):  # before the registry check: an extra registers its ids when imported
        sys.exit(f"error: {missing}")
    if args.env not in gym.registry:
        close = difflib.get_close_matches(args.env, list(gym.registry), n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(close)}?" if close else "; see gymnasium.registry for ids"
        sys.exit(f"error: unknown --env {args.env!r}{hint}")


def check_spaces(envs: gym.vector.VectorEnv, env_id: str) -> None:
    """This agent is for continuous control: a flat Box observation and a Box action."""
    obs_space, act_space = envs.single_observation_space, envs.single_action_space
    if not isinstance(act_space, gym.spaces.Box):
        sys.exit(f"error: --env {env_id} has a {type(act_space).__name__} action space; only Box "
                 "(continuous) actions are supported")
    if not (isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1):
        sys.exit(f"error: --env {env_id} has observation space {obs_space}; only flat Box "
                 "observations are supported")


def start_run(script: str) -> tuple[Args, list[int], list[str], list[dict] | None, str | None]:
    """The run's flags (a resumed run's own), its seeds, one run directory per seed, the seeds'
    checkpoints when it resumes (None for a new run), and its W&B run id (None if it never had one). With
    --track W&B starts here; a resumed run continues its own W&B run, whose id its checkpoint keeps."""
    args, unknown = tyro.cli(Args, return_unknown_args=True)
    if unknown:
        sys.exit(f"error: unrecognized arguments: {' '.join(unknown)} (see --help)")
    checkpoints = None
    if args.resume:
        run_dirs, checkpoints = load_checkpoints(args.resume, script)
        args = resumed_args(args, checkpoints[0], given_flags(sys.argv[1:]))
    check_args(args)
    if args.env_backend == "envpool" and args.capture_video:
        sys.exit("error: --capture-video needs --env-backend gymnasium: envpool does not render")
    elif args.env_backend == "envpool" and not envpool_has(args.env):
        sys.exit(f"error: --env-backend envpool: envpool is not installed or lacks {args.env} (pip install envpool, "
                 "or --env-backend gymnasium)")
    seeds = [args.seed + index for index in range(args.num_seeds)]
    run_names = [f"{file_safe_id(args.env)}__{args.exp_name}__{seed}__{int(time.time())}" for seed in seeds]
    if not args.resume:
        run_dirs = []
        for run_name in run_names:  # never mix two runs' event files (same flags, same second)
            run_dir, duplicate = os.path.join(args.runs_dir, run_name), 0
            while os.path.exists(run_dir):
                duplicate += 1
                run_dir = os.path.join(args.runs_dir, f"{run_name}_{duplicate}")
            run_dirs.append(run_dir)
    wandb_id = checkpoints[0].get("wandb_id") if checkpoints else None
    if args.track:
        try:
            import wandb
        except ImportError:
            sys.exit("error: --track needs wandb: pip install wandb")
        wandb_id = wandb_id or wandb.util.generate_id()
        wandb.init(project=args.wandb_project_name, entity=args.wandb_entity, sync_tensorboard=True,
                   config=vars(args), name=os.path.basename(run_dirs[0]), save_code=True, id=wandb_id, resume="allow")
    if args.capture_video:
        check_video(args.env)
    return args, seeds, run_dirs, checkpoints, wandb_id


def envpool_has(env_id: str) -> bool:
    try:
        import envpool
    except ImportError:
        return False
    return env_id in envpool.list_all_envs()


def check_video(env_id: str) -> None:
    """--capture-video needs moviepy and an offscreen OpenGL context: say so before training, not at the first video."""
    try:
        import moviepy  # noqa: F401  (RecordVideo writes MP4 through it)
    except ImportError:
        sys.exit('error: --capture-video needs moviepy: pip install -e ".[video]"')
    # torch's CUDA builds ship triton, which bundles its own LLVM; torch imports it at the first optimizer.
    # Loaded after EGL's Mesa (which brings another LLVM), it segfaults; loaded first, both work.
    import torch._dynamo  # noqa: F401
    try:
        env = make_task(env_id, render_mode="rgb_array")
        env.reset(seed=0)
        env.render()
        env.close()
    except Exception as error:  # no OpenGL context: mujoco raises several kinds
        sys.unraisablehook = lambda unraisable: None  # dm_control's half-made context fails again when freed
        sys.exit(f"error: --capture-video needs offscreen rendering, which fails here (MUJOCO_GL="
                 f"{os.environ.get('MUJOCO_GL', 'unset')}: {type(error).__name__}); try MUJOCO_GL=egl or osmesa")


def open_writers(run_dirs: list[str], flags: dict, seeds: list[int], global_step: int,
                 resumed: bool) -> tuple[list[SummaryWriter], dict]:
    """One TensorBoard writer per seed, with the hyper-parameters (once) and the provenance (at every
    start: on resume the code may have moved on). On resume, purge_step drops what the interrupted
    process logged after its checkpoint."""
    hold_run_dirs(run_dirs)
    writers = [SummaryWriter(run_dir, purge_step=global_step + 1 if resumed else None) for run_dir in run_dirs]
    if not resumed:
        for writer, seed in zip(writers, seeds):
            writer.add_text("hyperparameters", "|param|value|\n|-|-|\n"
                            + "\n".join(f"|{key}|{value}|" for key, value in {**flags, "seed": seed}.items()))
    run_provenance = provenance()
    for writer in writers:
        writer.add_text("provenance", "|what|value|\n|-|-|\n" + "\n".join(f"|{key}|{value}|" for key, value in
                                                                           run_provenance.items()), global_step)
    return writers, run_provenance


def catch_stop_signals() -> list[str]:
    """SIGTERM, or SIGUSR1 (what SLURM sends before a time limit with --signal): the loop finishes its
    iteration, writes the checkpoint and stops, so that --resume loses nothing. The returned list
    fills with the signals' names."""
    stop_signals = []
    for stop in (signal.SIGTERM, signal.SIGUSR1):
        signal.signal(stop, lambda number, frame: stop_signals.append(signal.Signals(number).name))
    return stop_signals


def check_finite(name: str, value, global_step: int) -> None:
    """Stop at the first non-finite value, before it reaches a checkpoint: the last one stays good. With
    several seeds in the process all of them stop (each keeps its last checkpoint)."""
    if not np.all(np.isfinite(value)):
        sys.exit(f"error: non-finite {name} at step {global_step}; the run stopped and its last checkpoint "
                 "(from before this iteration) is kept")


def log_ppo_update(writers: list[SummaryWriter], global_step: int, learning_rate: float, logged: dict,
                   clipped_fraction: torch.Tensor, epochs_done: torch.Tensor, returns: np.ndarray,
                   values: np.ndarray, sps: int) -> None:
    """The update's figures under CleanRL's tags, per seed (its losses only if its policy was updated)."""
    for seed_index, writer in enumerate(writers):
        var_returns = np.var(returns[seed_index])
        explained_var = (np.nan if var_returns == 0 else
                         1 - np.var(returns[seed_index] - values[seed_index]) / var_returns)
        writer.add_scalar("charts/learning_rate", learning_rate, global_step)
        if logged:
            for name in ("value_loss", "policy_loss", "entropy", "approx_kl"):
                writer.add_scalar(f"losses/{name}", logged[name][seed_index].item(), global_step)
            writer.add_scalar("losses/clipfrac", (clipped_fraction / epochs_done)[seed_index].item(), global_step)
        writer.add_scalar("losses/explained_variance", explained_var, global_step)
        writer.add_scalar("charts/SPS", sps, global_step)


def log_rnd(writers: list[SummaryWriter], global_step: int, raw_r_exp: np.ndarray, r_exp: np.ndarray,
            rnd_loss: np.ndarray) -> None:
    for seed_index, writer in enumerate(writers):
        writer.add_scalar("charts/intrinsic_reward_raw", raw_r_exp[seed_index].mean(), global_step)
        writer.add_scalar("charts/intrinsic_reward", r_exp[seed_index].mean(), global_step)
        writer.add_scalar("losses/rnd_loss", rnd_loss[seed_index], global_step)


def log_episodes(writers: list[SummaryWriter], recent_returns: list[deque], infos: dict, global_step: int) -> None:
    """Each episode that ended at this step, in its seed's run: its dense return and length, and on a task with
    a success rule (wrappers.SUCCESS) whether it succeeded, 1 or 0 under charts/success_rate (their mean over
    any span of steps is the success rate there)."""
    for k, j in zip(*infos["ended"].nonzero()):
        recent_returns[k].append(float(infos["episode_return"][k, j]))
        writers[k].add_scalar("charts/episodic_return", infos["episode_return"][k, j], global_step)
        if "success" in infos:
            writers[k].add_scalar("charts/success_rate", float(infos["success"][k, j]), global_step)
        writers[k].add_scalar("charts/episodic_length", infos["episode_length"][k, j], global_step)


def print_progress(last_print: float, iteration: int, num_iterations: int, global_step: int, total_timesteps: int,
                   recent_returns: list[deque], sps: int) -> float:
    """A progress line at the first and last iteration and every 10 s between; returns when it last printed."""
    if time.time() - last_print < 10 and iteration not in (1, num_iterations):
        return last_print
    mean_return = " ".join(f"{np.mean(r):9.1f}" if r else "      n/a" for r in recent_returns)
    eta = (total_timesteps - global_step) / max(sps, 1)
    print(f"step {global_step:>9}/{total_timesteps}  return(last 10) {mean_return}  "
          f"SPS {sps:5d}  ETA {eta / 60:6.1f} min", flush=True)
    return time.time()


def stop_if_signalled(stop_signals: list[str], envs: SeedEnvs, global_step: int, run_dirs: list[str]) -> None:
    """Stop after a stop signal's checkpoint, saying how to continue."""
    if stop_signals:
        envs.close()
        sys.exit(f"error: stopped by {stop_signals[0]} at step {global_step}, its checkpoint written: continue "
                 f"with --resume {run_dirs[0]}")


def log_evaluation(writers: list[SummaryWriter], seeds: list[int], seed_returns: list[list[float]]) -> None:
    """Each seed's evaluation returns, as eval/episodic_return against the episode's index, and its summary."""
    for seed, writer, returns in zip(seeds, writers, seed_returns):
        for idx, episodic_return in enumerate(returns):
            writer.add_scalar("eval/episodic_return", episodic_return, idx)
        print(f"eval: seed {seed}: return {np.mean(returns):.1f} ± {np.std(returns):.1f} over {len(returns)} "
              "episodes (mean action, frozen observation statistics)", flush=True)


def evaluate(agent: Agent, normalize, env_id: str, episodic: bool, episodes: int) -> list[list[float]]:
    """Each seed's returns over `episodes` episodes on fresh envs, acting with the clipped mean action and
    the observation statistics as training left them (normalize does not update them). Episode i starts
    from seed 10,000 + i, as scripts/evaluate.py's do, so its numbers are these for one seed's checkpoint."""
    actor = agent.numpy_actor()
    seed_returns = []
    for k in range(len(actor[0])):
        seed_actor = [array[k:k + 1] for array in actor]
        env = make_env(env_id, episodic)()
        returns = []
        for episode in range(episodes):
            obs, _ = env.reset(seed=10_000 + episode)
            total, done = 0.0, False
            while not done:
                mean = actor_mean(seed_actor, normalize(obs[None, None], rows=slice(k, k + 1)))[0, 0]
                obs, reward, terminated, truncated, _ = env.step(np.clip(mean, env.action_space.low, env.action_space.high))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
        env.close()
        seed_returns.append(returns)
    return seed_returns


def resume_point(checkpoints: list[dict] | None, run_dirs: list[str]) -> tuple[int, int]:
    """The global step and the first iteration to run: a new run's, or after a resumed run's checkpoint."""
    if not checkpoints:
        return 0, 1
    global_step = checkpoints[0]["global_step"]
    print(f"resuming {' '.join(run_dirs)} at step {global_step}", flush=True)
    return global_step, checkpoints[0]["iteration"] + 1


def run_state(script: str, flags: dict, run_dirs: list[str], run_provenance: dict, wandb_id: str | None, seed: int,
              iteration: int, global_step: int) -> dict:
    """What every checkpoint holds about its run: whose it is, its flags, its sibling seeds, its W&B run
    (if it has one), where it is."""
    return {"script": script, "args": flags, "run_names": [os.path.basename(d) for d in run_dirs],
            "provenance": run_provenance, **({"wandb_id": wandb_id} if wandb_id else {}), "seed": seed,
            "iteration": iteration, "global_step": global_step}


def seed_rows(state: dict, seed_index: int) -> dict:
    """One seed's rows of a state_dict whose tensors all have a leading seed axis: what a 1-seed run saves."""
    return {name: tensor[seed_index:seed_index + 1].clone() for name, tensor in state.items()}


def stacked_rows(states: list[dict]) -> dict:
    """The seeds' state_dicts (seed_rows of each), stacked back along the seed axis."""
    return {name: torch.cat([state[name] for state in states]) for name in states[0]}


def restore_optimizer(optimizer: torch.optim.Optimizer, seed_params: list[nn.Parameter], states: list[dict]) -> None:
    """Each seed's Adam state (one flat parameter per seed), from its own checkpoint."""
    for seed_param, state in zip(seed_params, states):
        optimizer.state[seed_param] = {key: value.clone() for key, value in state.items()}


def ppo_state(k: int, agent: Agent, optimizer: torch.optim.Optimizer, seed_params: list[nn.Parameter],
              obs_rms: RunningMeanStd, reward_rms: RunningMeanStd, generator: torch.Generator,
              rng: np.random.Generator) -> dict:
    """Seed k's PPO core, as a 1-seed run saves its own."""
    return {"agent": seed_rows(agent.state_dict(), k), "optimizer": optimizer.state[seed_params[k]],
            "obs_rms": obs_rms.state_dict(k), "reward_rms": reward_rms.state_dict(k),
            "torch_rng": generator.get_state(), "numpy_rng": rng.bit_generator.state}


def restore_ppo(checkpoints: list[dict], agent: Agent, optimizer: torch.optim.Optimizer, seed_params: list[nn.Parameter],
                obs_rms: RunningMeanStd, reward_rms: RunningMeanStd, generators: list[torch.Generator],
                rngs: list[np.random.Generator]) -> None:
    agent.load_state_dict(stacked_rows([checkpoint["agent"] for checkpoint in checkpoints]))
    restore_optimizer(optimizer, seed_params, [checkpoint["optimizer"] for checkpoint in checkpoints])
    obs_rms.load_state_dicts([checkpoint["obs_rms"] for checkpoint in checkpoints])
    reward_rms.load_state_dicts([checkpoint["reward_rms"] for checkpoint in checkpoints])
    for generator, rng, checkpoint in zip(generators, rngs, checkpoints):
        generator.set_state(checkpoint["torch_rng"])
        rng.bit_generator.state = checkpoint["numpy_rng"]


def rnd_state(k: int, rnd_predictor: SeedMLP, rnd_target: SeedMLP, rnd_optimizer: torch.optim.Optimizer,
              rnd_params: list[nn.Parameter], rnd_obs_rms: RunningMeanStd) -> dict:
    """Seed k's RND: f^, f, f^'s Adam state and RND's input statistics."""
    return {"rnd_predictor": seed_rows(rnd_predictor.state_dict(), k), "rnd_target": seed_rows(rnd_target.state_dict(), k),
            "rnd_optimizer": rnd_optimizer.state[rnd_params[k]], "rnd_obs_rms": rnd_obs_rms.state_dict(k)}


def restore_rnd(checkpoints: list[dict], rnd_predictor: SeedMLP, rnd_target: SeedMLP, rnd_optimizer: torch.optim.Optimizer,
                rnd_params: list[nn.Parameter], rnd_obs_rms: RunningMeanStd) -> None:
    rnd_predictor.load_state_dict(stacked_rows([checkpoint["rnd_predictor"] for checkpoint in checkpoints]))
    rnd_target.load_state_dict(stacked_rows([checkpoint["rnd_target"] for checkpoint in checkpoints]))
    restore_optimizer(rnd_optimizer, rnd_params, [checkpoint["rnd_optimizer"] for checkpoint in checkpoints])
    rnd_obs_rms.load_state_dicts([checkpoint["rnd_obs_rms"] for checkpoint in checkpoints])


@contextmanager
def checkpoint_fit(resume_dir: str):
    """A checkpoint that does not fit the networks built from its own flags stops with a one-line error."""
    try:
        yield
    except (KeyError, RuntimeError, ValueError) as error:
        sys.exit(f"error: {resume_dir}/checkpoint.pt does not fit this run ({type(error).__name__}); nothing was changed")


# Each run directory this process writes, and the open lock file that makes it the run's one writer (kept open for
# the process's life: closing any descriptor of a POSIX-locked file would release the lock).
HELD_RUN_DIRS: dict[str, int] = {}


def hold_run_dirs(run_dirs: list[str]) -> None:
    """Make this process the one writer of each run directory, or stop with a one-line error naming the holder
    before writing anything into any of them. Two writers of one run (two sweeps, or two --resume of one
    directory) would mix their events, evaluations and checkpoints into one record.

    The lock is POSIX's (fcntl.lockf) on run_dir/writer.lock: the kernel (or, on NFS, the lock manager) holds
    it for all the nodes sharing the file system, and drops it when its process ends however it ends, so a
    killed run's lock never blocks its resume. The file's text names the holder, for the error of the next."""
    locks = {}
    for run_dir in run_dirs:  # every lock first, so that a refusal leaves every lock file as it was
        if os.path.realpath(run_dir) in HELD_RUN_DIRS:  # already this process's (one run resumed in-process)
            continue
        os.makedirs(run_dir, exist_ok=True)
        lock = locks[os.path.realpath(run_dir)] = os.open(os.path.join(run_dir, "writer.lock"), os.O_RDWR | os.O_CREAT)
        try:
            fcntl.lockf(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(lock, 200, 0).decode(errors="replace").strip() or "a process that is starting"
            sys.exit(f"error: {run_dir} is being written by {holder}: a run has one writer at a time; nothing was changed")
    holder = f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}"
    for lock in locks.values():
        os.ftruncate(lock, 0)
        os.pwrite(lock, f"{holder}\n".encode(), 0)
    HELD_RUN_DIRS.update(locks)


def save_checkpoints(run_dirs: list[str], checkpoints: list[dict]) -> None:
    """Write each seed's run_dir/checkpoint.pt atomically: every seed's temp file first, then the renames.
    A kill while writing leaves every previous checkpoint whole; a kill between two renames leaves the
    remaining seeds' new checkpoints complete in checkpoint.pt.tmp, which load_checkpoints completes."""
    for run_dir, checkpoint in zip(run_dirs, checkpoints):
        torch.save(checkpoint, os.path.join(run_dir, "checkpoint.pt.tmp"))
    for run_dir in run_dirs:
        os.replace(os.path.join(run_dir, "checkpoint.pt.tmp"), os.path.join(run_dir, "checkpoint.pt"))


def read_checkpoint(path: str) -> dict:
    """Read a checkpoint, or stop with a one-line error if it is missing or unreadable. Tensors and
    plain values only (weights_only): loading one runs no code from the file."""
    if not os.path.isfile(path):
        sys.exit(f"error: no checkpoint at {path}")
    try:
        checkpoint = torch.load(path, weights_only=True)
    except Exception as error:  # a truncated or foreign file; torch raises many kinds
        sys.exit(f"error: {path} is not a readable checkpoint ({type(error).__name__}); nothing was changed")
    return checkpoint if isinstance(checkpoint, dict) else {}


def load_checkpoint(path: str, script: str) -> dict:
    """read_checkpoint, and stop with a one-line error if the checkpoint is another script's."""
    checkpoint = read_checkpoint(path)
    if checkpoint.get("script") != script:
        sys.exit(f"error: {path} is a checkpoint of {checkpoint.get('script')}, not of {script}; nothing was changed")
    return checkpoint


def load_checkpoints(run_dir: str, script: str) -> tuple[list[str], list[dict]]:
    """The run directories and checkpoints of every seed trained in the process that wrote run_dir
    (one seed's directory names all of them; they lie side by side), all from the same iteration."""
    first = load_checkpoint(os.path.join(run_dir, "checkpoint.pt"), script)
    run_dirs = [os.path.join(os.path.dirname(os.path.abspath(run_dir)), name) for name in first.get("run_names", [])]
    # This process becomes their one writer before it reads them: no other can move them on (or, below, repair them).
    hold_run_dirs([path for path in run_dirs if os.path.isdir(path)])
    checkpoints = [load_checkpoint(os.path.join(path, "checkpoint.pt"), script) for path in run_dirs]
    newest = max((checkpoint["iteration"] for checkpoint in checkpoints), default=None)
    for index, path in enumerate(run_dirs):  # a kill between the renames of one save: complete them
        pending = os.path.join(path, "checkpoint.pt.tmp")
        if checkpoints[index]["iteration"] != newest and os.path.isfile(pending):
            os.replace(pending, os.path.join(path, "checkpoint.pt"))
            checkpoints[index] = load_checkpoint(os.path.join(path, "checkpoint.pt"), script)
    if not checkpoints or len({checkpoint["iteration"] for checkpoint in checkpoints}) > 1:
        sys.exit(f"error: {run_dir}/checkpoint.pt does not name a complete set of seeds' checkpoints; nothing was changed")
    return run_dirs, checkpoints


def provenance() -> dict:
    """Where a run's numbers come from: the code's commit (and whether tracked files had changes), the
    versions of what the numbers depend on, and the CPU; logged with the run and kept in its checkpoint."""
    def git(*command: str) -> str:
        try:
            return subprocess.run(["git", *command], cwd=os.path.dirname(os.path.abspath(__file__)), capture_output=True,
                                  text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):  # no git, or not a checkout
            return ""

    cpu = platform.processor()
    if os.path.isfile("/proc/cpuinfo"):
        with open("/proc/cpuinfo") as file:
            cpu = next((line.split(":", 1)[1].strip() for line in file if line.startswith("model name")), cpu)
    import mujoco  # imported here: gymnasium imports it only when a MuJoCo task is made
    try:
        import envpool
    except ImportError:
        envpool = None

    return {"commit": git("rev-parse", "HEAD") or "unknown", "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
            "python": platform.python_version(), "torch": str(torch.__version__), "gymnasium": gym.__version__,
            "mujoco": mujoco.__version__, "numpy": np.__version__,
            "envpool": envpool.__version__ if envpool else None, "cpu": cpu}


def given_flags(argv: list[str]) -> set[str]:
    """The names of the flags written on the command line (--flag, --flag=value, --no-flag), default or not."""
    names = {arg[2:].split("=", 1)[0].replace("-", "_") for arg in argv if arg.startswith("--")}
    return {name[3:] if name.startswith("no_") and name[3:] in Args.__dataclass_fields__ else name for name in names}


RESUME_MAY_CHANGE = ("resume", "runs_dir", "torch_threads", "save_every", "track", "wandb_project_name",
                     "wandb_entity", "capture_video", "eval_episodes")  # flags that do not change what the run computes


def resumed_args(given: Args, checkpoint: dict, written: set[str]) -> Args:
    """The resumed run's own flags. Another flag given with --resume that differs from them stops the
    run: continuing with other flags (another env, say) would silently be another experiment. A flag
    counts as given if it was written on the command line (even with its default value) or differs
    from its default."""
    saved = Args(**{**checkpoint["args"], **{name: getattr(given, name) for name in RESUME_MAY_CHANGE}})
    defaults = Args()
    for name, value in vars(given).items():
        if (name in written or value != getattr(defaults, name)) and value != getattr(saved, name):
            sys.exit(f"error: --resume continues a run with its own flags, but --{name.replace('_', '-')} {value} "
                     f"differs from the run's {getattr(saved, name)}")
    return saved


if __name__ == "__main__":
    main()
