"""ppo.py: its pieces (normalisation, GAE, truncation, flat parameters), an end-to-end run, seeding, bad input."""

import math
import subprocess

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn as nn

import ppo
from conftest import REPO, SMOKE_FLAGS, assert_clear_error, read_scalars, read_text, run_cli, run_main

PPO_TAGS = {"charts/episodic_return", "charts/episodic_length", "charts/learning_rate", "charts/SPS",
            "losses/value_loss", "losses/policy_loss", "losses/entropy", "losses/approx_kl", "losses/clipfrac",
            "losses/explained_variance"}


def test_running_mean_std_matches_numpy_on_each_seeds_stream():
    streams = np.random.default_rng(0).normal([[5.0], [-2.0]], [[3.0], [0.5]], size=(1000, 2, 4)).transpose(1, 0, 2)
    rms = ppo.RunningMeanStd(2, (4,))
    for start in range(0, 1000, 7):  # uneven batches, one of them short
        rms.update(streams[:, start:start + 7])
    for seed_index in range(2):  # each seed's row holds its own stream's statistics only
        np.testing.assert_allclose(rms.mean[seed_index], streams[seed_index].mean(0), rtol=1e-6)
        np.testing.assert_allclose(rms.var[seed_index], streams[seed_index].var(0), rtol=1e-4)


def test_gae_against_hand_computation():
    gamma, lam = 0.9, 0.5
    rewards = np.array([[[1.0], [0.0], [2.0]]])  # (seeds, steps, envs)
    values = np.array([[[0.5], [0.2], [0.1]]])
    dones = np.array([[[False], [True], [False]]])  # the first episode ends at step 1
    next_value = np.array([[0.3]])
    delta2 = 2.0 + gamma * 0.3 - 0.1
    delta1 = 0.0 - 0.2  # terminal: no bootstrap from the next episode's first value
    delta0 = 1.0 + gamma * 0.2 - 0.5
    expected = [delta0 + gamma * lam * delta1, delta1, delta2]
    advantages = ppo.compute_advantages(rewards, values, next_value, dones, gamma, lam)
    np.testing.assert_allclose(advantages[0, :, 0], expected)


def test_truncation_bootstraps_only_on_the_dense_task():
    terminated = np.array([True, False, False, True])
    truncated = np.array([False, True, False, True])  # the last env did both: termination wins
    np.testing.assert_array_equal(ppo.truncation_bootstraps(terminated, truncated, episodic=False),
                                  [False, True, False, False])
    np.testing.assert_array_equal(ppo.truncation_bootstraps(terminated, truncated, episodic=True),
                                  [False, False, False, False])


def generators(*seeds):
    return [torch.Generator().manual_seed(seed) for seed in seeds]


def test_each_seeds_flat_parameters_train_exactly_like_its_own_per_tensor_adam_and_clip():
    """Seed k's row of the flat parameters, trained side by side with another seed (one Adam, the clip per
    seed), follows what torch's per-tensor Adam and clip_grad_norm_ give seed k alone."""
    side_by_side = ppo.Agent(5, 2, generators(3, 4))
    alone = [ppo.Agent(5, 2, generators(seed)) for seed in (3, 4)]
    for k, agent in enumerate(alone):  # each seed's initial weights are those it draws alone
        torch.testing.assert_close(agent.critic.weights[0][0], side_by_side.critic.weights[0][k])
    seed_params, grad = ppo.flatten_parameters(side_by_side)
    opt_flat = torch.optim.Adam(seed_params, lr=1e-2, eps=1e-5, fused=True)
    opt_alone = [torch.optim.Adam(agent.parameters(), lr=1e-2, eps=1e-5) for agent in alone]
    obs, actions = torch.randn(2, 64, 5) * 3, torch.randn(2, 64, 2)
    for _ in range(5):
        loss = -side_by_side.log_prob(obs, actions).mean(1) + side_by_side.get_value(obs).pow(2).mean(1)
        grad.zero_()
        loss.sum().backward()
        ppo.clip_grad_norms(grad, 0.5)
        opt_flat.step()
        for k, (agent, opt) in enumerate(zip(alone, opt_alone)):
            loss = -agent.log_prob(obs[k:k + 1], actions[k:k + 1]).mean() + agent.get_value(obs[k:k + 1]).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            norm = nn.utils.clip_grad_norm_(list(agent.parameters()), 0.5)
            assert norm > 0.5  # the clip acts, per seed
            opt.step()
    for k, agent in enumerate(alone):
        for name, tensor in agent.state_dict().items():
            torch.testing.assert_close(tensor[0], side_by_side.state_dict()[name][k], rtol=1e-5, atol=1e-6)
    assert not torch.equal(alone[0].critic.weights[0], ppo.Agent(5, 2, generators(3)).critic.weights[0])  # it trained


def test_numpy_actor_matches_torch_log_prob_for_each_seed():
    agent = ppo.Agent(11, 3, generators(0, 1))
    with torch.no_grad():
        agent.actor_logstd.copy_(torch.tensor([[-0.5], [0.3]]).expand(2, 3))
        agent.actor_mean.weights[-1].normal_()  # so the mean is not ~0
    obs = np.random.default_rng(1).normal(size=(2, 4000, 11)).astype(np.float32)
    actions = ppo.sample_action(agent.numpy_actor(), obs, [np.random.default_rng(2), np.random.default_rng(3)])
    mean = agent.actor_mean(torch.from_numpy(obs)).detach().numpy()
    for k, logstd in enumerate((-0.5, 0.3)):  # actions ~ N(mean, std) of each seed's torch actor
        z = (actions[k] - mean[k]) / math.exp(logstd)
        assert abs(z.mean()) < 0.05 and abs(z.std() - 1.0) < 0.05


def test_end_to_end_writes_every_tag(tmp_path, monkeypatch):
    run_dir = run_main("ppo", SMOKE_FLAGS, tmp_path, monkeypatch)
    assert run_dir.name.startswith("Hopper-v5__ppo__1__")
    scalars = read_scalars(run_dir)
    assert PPO_TAGS <= set(scalars)
    assert [step for step, _ in scalars["charts/SPS"]] == [512, 1024, 1536, 2048]
    returns = [value for _, value in scalars["charts/episodic_return"]]
    assert returns and all(math.isfinite(r) and r > 0 for r in returns)
    lrs = [value for _, value in scalars["charts/learning_rate"]]
    assert lrs == pytest.approx([3e-4, 2.25e-4, 1.5e-4, 0.75e-4])  # annealed linearly
    text = read_text(run_dir)
    assert "|episodic|True|" in text["hyperparameters/text_summary"]
    # Provenance: the commit of this checkout, the library versions, in the TEXT tab and the checkpoint.
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    assert f"|commit|{commit}|" in text["provenance/text_summary"] and len(commit) == 40
    provenance = torch.load(run_dir / "checkpoint.pt", weights_only=True)["provenance"]
    assert provenance["commit"] == commit and provenance["torch"] == str(torch.__version__)
    assert provenance["gymnasium"] == gym.__version__ and provenance["numpy"] == np.__version__ and provenance["cpu"]


def test_same_seed_gives_identical_numbers_and_another_seed_does_not(tmp_path, monkeypatch):
    first, second, other = (read_scalars(run_main("ppo", SMOKE_FLAGS + ["--seed", seed], tmp_path, monkeypatch))
                            for seed in ("7", "7", "8"))
    for tag in ("charts/episodic_return", "losses/value_loss", "losses/policy_loss", "losses/approx_kl"):
        assert first[tag] == second[tag]
    assert first["charts/episodic_return"] != other["charts/episodic_return"]


def test_dense_task_logs_the_same_kind_of_return(tmp_path, monkeypatch):
    scalars = read_scalars(run_main("ppo", SMOKE_FLAGS + ["--no-episodic"], tmp_path, monkeypatch))
    assert PPO_TAGS <= set(scalars)




def test_bad_input_from_the_command_line_exits_non_zero_without_traceback(tmp_path):
    for flags in (["--env", "Nope-v0"], ["--num-steps", "notanumber"]):
        result = run_cli("ppo", flags, tmp_path)
        assert result.returncode != 0
        assert "Traceback" not in result.stderr and "--" in result.stderr
    assert not (tmp_path / "runs").exists()


def needs_a_missing_package():
    raise gym.error.DependencyNotInstalled("somepackage is not installed, run `pip install somepackage`\nmore text")


def test_a_task_with_missing_dependencies_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    gym.register("NeedsMissingPackage-v0", entry_point=needs_a_missing_package)
    try:
        assert_clear_error("ppo", ["--env", "NeedsMissingPackage-v0"],
                           "--env NeedsMissingPackage-v0 cannot be made: somepackage is not installed", tmp_path,
                           monkeypatch, capsys)
    finally:
        del gym.registry["NeedsMissingPackage-v0"]


@pytest.mark.parametrize("length", [20, 100, 1000])
def test_reward_scale_on_an_episodic_stream_matches_gymnasiums_normalize_reward(length):
    """CleanRL scales rewards with Gymnasium's NormalizeReward; on an episodic stream (the episode's sum
    at its last step, nothing elsewhere) ReturnScaler must divide by the same running std (it takes in a
    rollout at a time, the wrapper a step: hence 5%), as it did not when its discounted sum was cut after
    each episode's end."""
    rewards = np.zeros(40_000)
    rewards[length - 1::length] = 2.0 * length  # 2 per step, paid at the end
    scaler = ppo.ReturnScaler(num_seeds=1, num_envs=1, gamma=0.99)
    terminations = rewards != 0  # each episode ends in termination (CleanRL's sum is cut only there)
    for start in range(0, len(rewards), 2048):  # rollouts of 2048 steps
        ours = scaler(rewards[None, start:start + 2048, None], terminations[None, start:start + 2048, None])
    divisor = np.sqrt(scaler.return_rms.var[0] + 1e-8)

    class Stream(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (1,))
        action_space = gym.spaces.Box(-1, 1, (1,))
        t = 0

        def reset(self, seed=None, options=None):
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.t += 1
            return np.zeros(1, np.float32), rewards[self.t - 1], self.t % length == 0, False, {}

    reference = gym.wrappers.NormalizeReward(Stream(), gamma=0.99)
    reference.reset()
    for _ in range(len(rewards)):
        _, _, terminated, _, _ = reference.step(np.zeros(1))
        if terminated:
            reference.reset()
    assert divisor == pytest.approx(np.sqrt(reference.return_rms.var + 1e-8), rel=0.05)
    assert ours.max() == pytest.approx(2.0 * length / divisor)
