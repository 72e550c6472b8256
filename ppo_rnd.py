"""PPO + RND on the EE paper's episodic-reward MuJoCo tasks: the "PPO + RND" baseline (Sec. 5.1).

The reward is r = r_ext + r_exp, Eq. (7) of the paper with nu = 1, where r_exp = ||f^(s') - f(s')||^2
is the Random Network Distillation bonus (Burda et al. 2019; paper Sec. 3.3): the error of a trained
predictor f^ against a fixed random target f on the next observation s'.

One file, read top to bottom, in the style of CleanRL's ``ppo_continuous_action.py``: the arguments,
the env factory, the networks, then the loop (rollout -> bonus -> GAE -> clipped-surrogate updates ->
predictor update). Its PPO core is ppo.py's, word for word.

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

Speed (the same maths, run elsewhere):
- the rollout runs the actor in numpy (a 2x64 MLP at batch size 1 costs far less there than in torch,
  whose per-op overhead dominates at that size);
- values and log-probabilities of the whole rollout are computed after it, in one batched torch call,
  with the same (not yet updated) networks, so they equal what a per-step computation would give;
- the parameters live in one flat tensor, so Adam and the gradient clip take one op each;
- torch runs on one thread: on a 2-core machine its default of 2 threads stalls small ops at random.
"""

import difflib
import os
import random
import sys
import time
from collections import deque
from dataclasses import dataclass
from functools import partial

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import tyro
from torch.utils.tensorboard import SummaryWriter

from wrappers import EpisodicReward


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
    """continue the run in this run directory from its checkpoint, with the run's own flags"""

    # Algorithm specific arguments
    env: str = "Hopper-v5"
    """the Gymnasium id of the task (MuJoCo v5: Hopper, Walker2d, HalfCheetah, Swimmer, Ant, Humanoid)"""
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


def check_args(args: Args) -> None:
    """Stop with a one-line error naming the first bad value, before anything is built."""
    for flag in ("total_timesteps", "num_envs", "num_steps", "num_minibatches", "update_epochs",
                 "torch_threads", "save_every", "learning_rate", "clip_coef", "max_grad_norm",
                 "rnd_lr", "rnd_output_dim", "rnd_num_minibatches"):
        if not getattr(args, flag) > 0:
            sys.exit(f"error: --{flag.replace('_', '-')} must be > 0, got {getattr(args, flag)}")
    for flag in ("ent_coef", "vf_coef", "rnd_coef"):
        if not getattr(args, flag) >= 0:
            sys.exit(f"error: --{flag.replace('_', '-')} must be >= 0, got {getattr(args, flag)}")
    if args.seed < 0:
        sys.exit(f"error: --seed must be >= 0, got {args.seed}")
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
    if args.env not in gym.registry:
        close = difflib.get_close_matches(args.env, list(gym.registry), n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(close)}?" if close else "; see gymnasium.registry for ids"
        sys.exit(f"error: unknown --env {args.env!r}{hint}")


def make_env(env_id: str, episodic: bool):
    def thunk():
        env = gym.make(env_id)
        # Below the episodic wrapper, so the logged episode return is the true external (dense) sum.
        env = gym.wrappers.RecordEpisodeStatistics(env)
        if episodic:
            env = EpisodicReward(env)
        return env

    return thunk


def check_spaces(envs: gym.vector.VectorEnv, env_id: str) -> None:
    """This agent is for continuous control: a flat Box observation and a Box action."""
    obs_space, act_space = envs.single_observation_space, envs.single_action_space
    if not isinstance(act_space, gym.spaces.Box):
        sys.exit(f"error: --env {env_id} has a {type(act_space).__name__} action space; only Box "
                 "(continuous) actions are supported")
    if not (isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1):
        sys.exit(f"error: --env {env_id} has observation space {obs_space}; only flat Box "
                 "observations are supported")


class RunningMeanStd:
    """Running mean and variance of a stream, merged batch by batch (the batch form of Welford's
    update: the same statistics as Gymnasium's normalisation wrappers, in fewer numpy calls)."""

    def __init__(self, shape=()):
        self.mean = np.zeros(shape)
        self.var = np.ones(shape)
        self.count = 1e-4

    def update(self, batch: np.ndarray) -> None:
        total = self.count + batch.shape[0]
        new_mean = self.mean + (batch.mean(0) - self.mean) * (batch.shape[0] / total)
        self.var = (self.var * self.count + ((batch - self.mean) * (batch - new_mean)).sum(0)) / total
        self.mean, self.count = new_mean, total

    def normalize(self, x: np.ndarray, clip: float) -> np.ndarray:
        """Whiten x by the statistics and clip it to [-clip, clip], as float32 network input."""
        return np.clip((x - self.mean) / np.sqrt(self.var + 1e-8), -clip, clip).astype(np.float32)

    def state_dict(self) -> dict:
        return {"mean": torch.as_tensor(self.mean), "var": torch.as_tensor(self.var), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.mean, self.var, self.count = state["mean"].numpy(), state["var"].numpy(), state["count"]


class ReturnScaler:
    """Divide a reward stream by the running std of its discounted return (CleanRL's NormalizeReward),
    once per rollout: the statistics take in the rollout's returns, then divide all its rewards.

    An episodic reward is one spike of the size of a whole episode's return (hundreds to thousands),
    which would swamp the value loss unscaled; one global divisor keeps the ranking of episodes. The
    scaled spike is about sqrt(episode length), so unlike CleanRL we do not clip it at 10: that would
    give every episode longer than ~100 steps the same reward and erase the signal that ranks them.
    """

    def __init__(self, num_envs: int, gamma: float):
        self.return_rms = RunningMeanStd()
        self.discounted_return = np.zeros(num_envs)
        self.gamma = gamma

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        returns = np.zeros_like(rewards)
        for step in range(len(rewards)):
            self.discounted_return = self.discounted_return * self.gamma + rewards[step]
            returns[step] = self.discounted_return
            self.discounted_return[dones[step]] = 0.0
        self.return_rms.update(returns.reshape(-1))
        return rewards / np.sqrt(self.return_rms.var + 1e-8)


def layer_init(layer: nn.Linear, std: float = np.sqrt(2), bias_const: float = 0.0) -> nn.Linear:
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


LOG_SQRT_2PI = 0.5 * np.log(2 * np.pi)


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int):
        super().__init__()
        self.critic = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, act_dim), std=0.01),
        )
        self.actor_logstd = nn.Parameter(torch.zeros(act_dim))

    def get_value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

    def log_prob(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        # The diagonal Gaussian's log-density written out: torch.distributions costs more than the maths.
        z = (action - self.actor_mean(obs)) * torch.exp(-self.actor_logstd)
        return (-0.5 * z.pow(2) - self.actor_logstd - LOG_SQRT_2PI).sum(-1)

    def entropy(self) -> torch.Tensor:
        # The log-std does not depend on the state, so neither does the entropy.
        return (self.actor_logstd + 0.5 + LOG_SQRT_2PI).sum()

    def numpy_actor(self) -> list[np.ndarray]:
        """The actor's parameters as numpy arrays that share the tensors' memory (no copy)."""
        params = [p for layer in self.actor_mean if isinstance(layer, nn.Linear) for p in (layer.weight, layer.bias)]
        return [p.detach().numpy() for p in params] + [self.actor_logstd.detach().numpy()]


def flatten_parameters(module: nn.Module) -> nn.Parameter:
    """Move all of a module's parameters, and their gradients, into one flat tensor each.

    Each layer's tensors become views into the flat ones, so the maths is unchanged, but gradient
    clipping and Adam then take one op on one tensor instead of one per layer tensor, which counts for
    these small networks, whose update is bound by per-op overhead. Train the returned parameter (its
    .grad is the flat gradient); zero it with zero_grad(set_to_none=False) so that the views stay in place.
    """
    params = list(module.parameters())
    flat = nn.Parameter(torch.cat([p.detach().reshape(-1) for p in params]))
    flat.grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        p.data = flat.data[offset:offset + p.numel()].view_as(p)
        p.grad = flat.grad[offset:offset + p.numel()].view_as(p)
        offset += p.numel()
    return flat


def sample_action(actor: list[np.ndarray], obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Draw a ~ N(mean(obs), std) with the numpy copy of the actor (the rollout's hot path)."""
    w1, b1, w2, b2, w3, b3, logstd = actor
    hidden = np.tanh(np.tanh(obs @ w1.T + b1) @ w2.T + b2)
    mean = hidden @ w3.T + b3
    return mean + np.exp(logstd) * rng.standard_normal(mean.shape, dtype=np.float32)


def rnd_network(obs_dim: int, output_dim: int) -> nn.Sequential:
    """The target f and the predictor f^ share this 2x64 shape (Sec. 5.1); each gets its own random init."""
    return nn.Sequential(
        layer_init(nn.Linear(obs_dim, 64)), nn.ReLU(),
        layer_init(nn.Linear(64, 64)), nn.ReLU(),
        layer_init(nn.Linear(64, output_dim)),
    )


def rnd_input(raw_obs: np.ndarray, rnd_obs_rms: RunningMeanStd) -> torch.Tensor:
    """The reference RND's input: the observation whitened by RND's own running statistics, clipped to [-5, 5]."""
    return torch.from_numpy(rnd_obs_rms.normalize(raw_obs, clip=5.0))


def rnd_bonus(predictor: nn.Module, target: nn.Module, inputs: torch.Tensor) -> torch.Tensor:
    """r_exp = ||f^(s') - f(s')||^2 (paper Sec. 3.3), for a whole batch at once."""
    with torch.no_grad():
        return (predictor(inputs) - target(inputs)).pow(2).sum(-1)


def train_predictor(predictor: nn.Module, target: nn.Module, optimizer: torch.optim.Optimizer,
                    inputs: torch.Tensor, epochs: int, num_minibatches: int, update_proportion: float) -> float:
    """Regress f^ onto the fixed f; return the mean loss. Each minibatch trains on a random
    `update_proportion` of its samples (the reference RND's mask, which slows the predictor so that the
    bonus does not vanish at once)."""
    with torch.no_grad():
        targets = target(inputs)
    minibatch_size = len(inputs) // num_minibatches
    kept = max(1, int(minibatch_size * update_proportion))
    losses = []
    for _ in range(epochs):
        perm = torch.randperm(len(inputs))
        for start in range(0, minibatch_size * num_minibatches, minibatch_size):
            mb = perm[start:start + minibatch_size][:kept]  # a random subset: perm is random
            loss = (predictor(inputs[mb]) - targets[mb]).pow(2).sum(-1).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.detach())
    return torch.stack(losses).mean().item()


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
    """Generalised advantage estimation (Schulman et al. 2016) over a (steps, envs) rollout.

    dones[t] marks that the episode ended at step t (the next observation starts a new one);
    next_value is V of the observation that follows the rollout.
    """
    advantages = np.zeros_like(rewards)
    last_gae = np.zeros(rewards.shape[1])
    for step in reversed(range(rewards.shape[0])):
        following_value = next_value if step == rewards.shape[0] - 1 else values[step + 1]
        nonterminal = 1.0 - dones[step]
        delta = rewards[step] + gamma * following_value * nonterminal - values[step]
        last_gae = delta + gamma * gae_lambda * nonterminal * last_gae
        advantages[step] = last_gae
    return advantages


def check_finite(name: str, value, global_step: int) -> None:
    """Stop at the first non-finite value, before it reaches a checkpoint: the last one stays good."""
    if not np.all(np.isfinite(value)):
        sys.exit(f"error: non-finite {name} at step {global_step}; the run stopped and its last checkpoint "
                 "(from before this iteration) is kept")


def save_checkpoint(run_dir: str, checkpoint: dict) -> None:
    """Write run_dir/checkpoint.pt atomically (a temp file, then a rename): a kill mid-write leaves the
    previous checkpoint whole."""
    path = os.path.join(run_dir, "checkpoint.pt")
    torch.save(checkpoint, path + ".tmp")
    os.replace(path + ".tmp", path)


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


RESUME_MAY_CHANGE = ("resume", "runs_dir", "torch_threads", "save_every", "track", "wandb_project_name",
                     "wandb_entity")  # flags that do not change what the run computes


def resumed_args(given: Args, checkpoint: dict) -> Args:
    """The resumed run's own flags. Another flag given with --resume that differs from them stops the
    run: continuing with other flags (another env, say) would silently be another experiment."""
    saved = Args(**{**checkpoint["args"], **{name: getattr(given, name) for name in RESUME_MAY_CHANGE}})
    defaults = Args()
    for name, value in vars(given).items():
        if value != getattr(defaults, name) and value != getattr(saved, name):
            sys.exit(f"error: --resume continues a run with its own flags, but --{name.replace('_', '-')} {value} "
                     f"differs from the run's {getattr(saved, name)}")
    return saved


def main() -> None:
    args, unknown = tyro.cli(Args, return_unknown_args=True)
    if unknown:
        sys.exit(f"error: unrecognized arguments: {' '.join(unknown)} (see --help)")
    checkpoint = None
    if args.resume:
        checkpoint = load_checkpoint(os.path.join(args.resume, "checkpoint.pt"), "ppo_rnd")
        args = resumed_args(args, checkpoint)
    check_args(args)
    batch_size = args.num_envs * args.num_steps
    minibatch_size = batch_size // args.num_minibatches
    num_iterations = args.total_timesteps // batch_size
    run_name = f"{args.env}__{args.exp_name}__{args.seed}__{int(time.time())}"
    run_dir, duplicate = args.resume or os.path.join(args.runs_dir, run_name), 0
    while not args.resume and os.path.exists(run_dir):  # never mix two runs' event files (same flags, same second)
        duplicate += 1
        run_dir = os.path.join(args.runs_dir, f"{run_name}_{duplicate}")
    if args.track:
        try:
            import wandb
        except ImportError:
            sys.exit("error: --track needs wandb: pip install wandb")
        wandb.init(project=args.wandb_project_name, entity=args.wandb_entity, sync_tensorboard=True,
                   config=vars(args), name=run_name, save_code=True)

    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    rng = np.random.default_rng(args.seed)

    # SAME_STEP autoreset: the step that ends an episode already returns the next episode's first
    # observation (the last one is in infos["final_obs"]), so no dummy cross-episode transition exists.
    try:
        envs = gym.vector.SyncVectorEnv([make_env(args.env, args.episodic) for _ in range(args.num_envs)],
                                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, copy=False)
    except gym.error.Error as error:  # e.g. a registered task whose dependencies are not installed
        sys.exit(f"error: --env {args.env} cannot be made: {str(error).splitlines()[0]}")
    check_spaces(envs, args.env)
    obs_dim = envs.single_observation_space.shape[0]
    act_dim = envs.single_action_space.shape[0]
    act_low, act_high = envs.single_action_space.low, envs.single_action_space.high

    agent = Agent(obs_dim, act_dim)
    flat_params = flatten_parameters(agent)
    optimizer = torch.optim.Adam([flat_params], lr=args.learning_rate, eps=1e-5, fused=True)
    rnd_target = rnd_network(obs_dim, args.rnd_output_dim).requires_grad_(False)  # f: fixed for ever
    rnd_predictor = rnd_network(obs_dim, args.rnd_output_dim)
    rnd_optimizer = torch.optim.Adam(rnd_predictor.parameters(), lr=args.rnd_lr, fused=True)
    rnd_obs_rms = RunningMeanStd(obs_dim)

    # Observation normalisation (CleanRL's NormalizeObservation + clip to [-10, 10]). MuJoCo state
    # components differ in scale by orders of magnitude; with an episodic reward the critic must
    # regress a return that appears only at the end from these inputs, so badly scaled inputs cost more.
    obs_rms = RunningMeanStd(obs_dim)
    normalize = partial(obs_rms.normalize, clip=10.0)

    # Reward scaling (CleanRL's NormalizeReward): see ReturnScaler. The bonus gets its own scaler: the
    # reference RND divides it by the running std of its discounted return.
    reward_scaler = ReturnScaler(args.num_envs, args.gamma)
    bonus_scaler = ReturnScaler(args.num_envs, args.gamma)

    obs_buf = np.zeros((args.num_steps, args.num_envs, obs_dim), dtype=np.float32)
    actions_buf = np.zeros((args.num_steps, args.num_envs, act_dim), dtype=np.float32)
    rewards_buf = np.zeros((args.num_steps, args.num_envs))
    dones_buf = np.zeros((args.num_steps, args.num_envs), dtype=bool)
    # Steps whose value target bootstraps from the value of the episode's last observation.
    bootstrap_buf = np.zeros((args.num_steps, args.num_envs), dtype=bool)
    final_obs_buf = np.zeros((args.num_steps, args.num_envs, obs_dim), dtype=np.float32)
    # s' of each step, unnormalised, for the bonus: at an episode's end its last observation, not the reset one.
    next_raw_obs_buf = np.zeros((args.num_steps, args.num_envs, obs_dim))

    global_step, first_iteration = 0, 1
    if checkpoint:  # everything but the envs, which start fresh episodes (the open ones are dropped)
        try:
            agent.load_state_dict(checkpoint["agent"])
            optimizer.load_state_dict(checkpoint["optimizer"])
            obs_rms.load_state_dict(checkpoint["obs_rms"])
            reward_scaler.return_rms.load_state_dict(checkpoint["reward_rms"])
            torch.set_rng_state(checkpoint["torch_rng"])
            rng.bit_generator.state = checkpoint["numpy_rng"]
            rnd_predictor.load_state_dict(checkpoint["rnd_predictor"])
            rnd_target.load_state_dict(checkpoint["rnd_target"])
            rnd_optimizer.load_state_dict(checkpoint["rnd_optimizer"])
            rnd_obs_rms.load_state_dict(checkpoint["rnd_obs_rms"])
            bonus_scaler.return_rms.load_state_dict(checkpoint["bonus_rms"])
        except (KeyError, RuntimeError, ValueError) as error:
            sys.exit(f"error: {args.resume}/checkpoint.pt does not fit this run ({type(error).__name__}); "
                     "nothing was changed")
        global_step, first_iteration = checkpoint["global_step"], checkpoint["iteration"] + 1
        print(f"resuming {run_dir} at step {global_step}", flush=True)

    # On resume, purge_step drops what the interrupted process logged after its checkpoint.
    writer = SummaryWriter(run_dir, purge_step=global_step + 1 if checkpoint else None)
    if not checkpoint:
        writer.add_text("hyperparameters", "|param|value|\n|-|-|\n"
                        + "\n".join(f"|{key}|{value}|" for key, value in vars(args).items()))

    start_step, start_time = global_step, time.time()
    last_print = start_time
    recent_returns = deque(maxlen=10)
    raw_obs, _ = envs.reset(seed=args.seed + global_step)
    obs_rms.update(raw_obs)
    next_obs = normalize(raw_obs)

    for iteration in range(first_iteration, num_iterations + 1):
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = (1.0 - (iteration - 1.0) / num_iterations) * args.learning_rate
        actor = agent.numpy_actor()
        bootstrap_buf[:] = False

        for step in range(args.num_steps):
            global_step += args.num_envs
            obs_buf[step] = next_obs
            action = sample_action(actor, next_obs, rng)
            actions_buf[step] = action  # stored unclipped: the log-prob is of what the policy sampled
            raw_obs, reward, terminations, truncations, infos = envs.step(np.clip(action, act_low, act_high))
            rewards_buf[step] = reward
            dones_buf[step] = terminations | truncations
            obs_rms.update(raw_obs)
            next_obs = normalize(raw_obs)
            next_raw_obs_buf[step] = raw_obs

            if dones_buf[step].any():
                for env_idx in np.flatnonzero(dones_buf[step]):
                    next_raw_obs_buf[step, env_idx] = infos["final_obs"][env_idx]
                bootstrap_buf[step] = truncation_bootstraps(terminations, truncations, args.episodic)
                for env_idx in np.flatnonzero(bootstrap_buf[step]):
                    final_obs_buf[step, env_idx] = normalize(infos["final_obs"][env_idx])
                episode = infos["final_info"]["episode"]
                for env_idx in np.flatnonzero(infos["final_info"]["_episode"]):
                    recent_returns.append(float(episode["r"][env_idx]))
                    writer.add_scalar("charts/episodic_return", episode["r"][env_idx], global_step)
                    writer.add_scalar("charts/episodic_length", episode["l"][env_idx], global_step)

        # The bonus of the whole rollout in one batch, from the predictor as it was while acting. The
        # input statistics first take in this rollout, so even the first rollout's input is whitened.
        flat_next_raw_obs = next_raw_obs_buf.reshape(-1, obs_dim)
        rnd_obs_rms.update(flat_next_raw_obs)
        rnd_inputs = rnd_input(flat_next_raw_obs, rnd_obs_rms)
        raw_bonus = rnd_bonus(rnd_predictor, rnd_target, rnd_inputs).numpy().reshape(args.num_steps, args.num_envs)
        bonus = bonus_scaler(raw_bonus.astype(np.float64), dones_buf)
        scaled_rewards = reward_scaler(rewards_buf, dones_buf) + args.rnd_coef * bonus  # Eq. (7), nu = 1

        # Values and log-probs of the whole rollout in one batch, from the networks that acted.
        b_obs = torch.from_numpy(obs_buf.reshape(-1, obs_dim))
        b_actions = torch.from_numpy(actions_buf.reshape(-1, act_dim))
        with torch.no_grad():
            b_logprobs = agent.log_prob(b_obs, b_actions)
            values = agent.get_value(b_obs).numpy().reshape(args.num_steps, args.num_envs).astype(np.float64)
            next_value = agent.get_value(torch.from_numpy(next_obs)).numpy().astype(np.float64)
            if bootstrap_buf.any():
                final_values = agent.get_value(torch.from_numpy(final_obs_buf[bootstrap_buf])).numpy()
                scaled_rewards[bootstrap_buf] += args.gamma * final_values

        advantages = compute_advantages(scaled_rewards, values, next_value, dones_buf, args.gamma, args.gae_lambda)
        check_finite("advantages", advantages, global_step)
        returns = advantages + values

        b_advantages = torch.from_numpy(advantages.reshape(-1).astype(np.float32))
        b_returns = torch.from_numpy(returns.reshape(-1).astype(np.float32))
        b_values = torch.from_numpy(values.reshape(-1).astype(np.float32))

        # Optimise the clipped surrogate (PPO paper Eq. 7) and the clipped value loss.
        ratios = []  # detached, for the clip fraction, computed once after the update
        for _ in range(args.update_epochs):
            # Shuffle once per epoch; the minibatches are then contiguous slices (views, no copies).
            perm = torch.randperm(batch_size)
            e_obs, e_actions, e_logprobs = b_obs[perm], b_actions[perm], b_logprobs[perm]
            e_advantages, e_returns, e_values = b_advantages[perm], b_returns[perm], b_values[perm]
            for start in range(0, batch_size, minibatch_size):
                mb = slice(start, start + minibatch_size)
                logratio = agent.log_prob(e_obs[mb], e_actions[mb]) - e_logprobs[mb]
                ratio = logratio.exp()
                ratios.append(ratio.detach())

                mb_advantages = e_advantages[mb]
                if args.norm_adv:
                    mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + 1e-8)
                pg_loss = torch.max(-mb_advantages * ratio,
                                    -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)).mean()

                new_value = agent.get_value(e_obs[mb])
                if args.clip_vloss:
                    v_clipped = e_values[mb] + torch.clamp(new_value - e_values[mb], -args.clip_coef, args.clip_coef)
                    v_loss = 0.5 * torch.max((new_value - e_returns[mb]).pow(2), (v_clipped - e_returns[mb]).pow(2)).mean()
                else:
                    v_loss = 0.5 * (new_value - e_returns[mb]).pow(2).mean()

                entropy = agent.entropy()
                loss = pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss
                optimizer.zero_grad(set_to_none=False)
                loss.backward()
                nn.utils.clip_grad_norm_(flat_params, args.max_grad_norm)
                optimizer.step()

            with torch.no_grad():  # of the epoch's last minibatch, as CleanRL logs it
                approx_kl = ((ratio - 1) - logratio).mean()  # http://joschu.net/blog/kl-approx.html
            if args.target_kl is not None and approx_kl > args.target_kl:
                break
        clipfrac = ((torch.cat(ratios) - 1.0).abs() > args.clip_coef).float().mean()
        check_finite("loss", [pg_loss.item(), v_loss.item()], global_step)
        check_finite("parameters", flat_params.detach().numpy(), global_step)
        rnd_loss = train_predictor(rnd_predictor, rnd_target, rnd_optimizer, rnd_inputs, args.update_epochs,
                                   args.rnd_num_minibatches, args.update_proportion)
        check_finite("RND loss", rnd_loss, global_step)

        var_returns = np.var(returns)
        explained_var = np.nan if var_returns == 0 else 1 - np.var(returns - values) / var_returns

        sps = int((global_step - start_step) / (time.time() - start_time))
        writer.add_scalar("charts/learning_rate", optimizer.param_groups[0]["lr"], global_step)
        writer.add_scalar("losses/value_loss", v_loss.item(), global_step)
        writer.add_scalar("losses/policy_loss", pg_loss.item(), global_step)
        writer.add_scalar("losses/entropy", entropy.item(), global_step)
        writer.add_scalar("losses/approx_kl", approx_kl.item(), global_step)
        writer.add_scalar("losses/clipfrac", clipfrac.item(), global_step)
        writer.add_scalar("losses/explained_variance", explained_var, global_step)
        writer.add_scalar("charts/SPS", sps, global_step)
        writer.add_scalar("charts/intrinsic_reward_raw", raw_bonus.mean(), global_step)
        writer.add_scalar("charts/intrinsic_reward", bonus.mean(), global_step)
        writer.add_scalar("losses/rnd_loss", rnd_loss, global_step)
        writer.flush()  # an interrupted run keeps every finished iteration's curve
        if iteration % args.save_every == 0 or iteration == num_iterations:
            save_checkpoint(run_dir, {
                "script": "ppo_rnd", "args": vars(args), "iteration": iteration, "global_step": global_step,
                "agent": agent.state_dict(), "optimizer": optimizer.state_dict(), "obs_rms": obs_rms.state_dict(),
                "reward_rms": reward_scaler.return_rms.state_dict(), "torch_rng": torch.get_rng_state(),
                "numpy_rng": rng.bit_generator.state,
                "rnd_predictor": rnd_predictor.state_dict(), "rnd_target": rnd_target.state_dict(),
                "rnd_optimizer": rnd_optimizer.state_dict(), "rnd_obs_rms": rnd_obs_rms.state_dict(),
                "bonus_rms": bonus_scaler.return_rms.state_dict()})

        if time.time() - last_print >= 10 or iteration in (1, num_iterations):
            last_print = time.time()
            mean_return = f"{np.mean(recent_returns):9.1f}" if recent_returns else "      n/a"
            eta = (args.total_timesteps - global_step) / max(sps, 1)
            print(f"step {global_step:>9}/{args.total_timesteps}  return(last 10) {mean_return}  "
                  f"SPS {sps:5d}  ETA {eta / 60:6.1f} min", flush=True)

    envs.close()
    writer.close()


if __name__ == "__main__":
    main()
