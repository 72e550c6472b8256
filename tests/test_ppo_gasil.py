"""ppo_gasil.py: the top-k buffer, episode stitching, the discriminator, an end-to-end run, seeding, bad input."""

import numpy as np
import pytest
import torch

import ppo_gasil
from conftest import SMOKE_FLAGS, read_scalars, run_main
from test_ppo import PPO_TAGS

GASIL_TAGS = PPO_TAGS | {"charts/imitation_reward", "charts/buffer_return_min", "charts/buffer_return_max",
                         "charts/buffer_size", "losses/disc_loss", "losses/disc_accuracy_policy",
                         "losses/disc_accuracy_buffer"}


def episode(length: int, marker: float, obs_dim: int = 3, act_dim: int = 2):
    return np.full((length, obs_dim), marker), np.full((length, act_dim), -marker)


def test_buffer_keeps_exactly_the_k_best_fed_in_random_order_and_stays_bounded():
    rng = np.random.default_rng(0)
    returns = rng.permutation(50).astype(float)
    buffer = ppo_gasil.TopKBuffer(k=5)
    max_len = 0
    for ret in returns:
        length = int(rng.integers(1, 30))
        max_len = max(max_len, length)
        buffer.offer(ret, *episode(length, marker=ret))
        assert len(buffer.episodes) <= 5 and len(buffer.obs) <= 5 * max_len
        assert len(buffer.obs) == sum(len(obs) for _, obs, _ in buffer.episodes)
    assert sorted(buffer.returns) == [45.0, 46.0, 47.0, 48.0, 49.0]
    for ret, obs, actions in buffer.episodes:  # each return kept with its own pairs
        assert np.all(obs == ret) and np.all(actions == -ret)


def test_buffer_ranks_by_the_external_return_it_is_given_and_ties_do_not_enter():
    buffer = ppo_gasil.TopKBuffer(k=2)
    assert buffer.offer(10.0, *episode(3, 1.0))
    assert buffer.offer(20.0, *episode(3, 2.0))
    assert not buffer.offer(10.0, *episode(3, 3.0))  # ties the worst: the held one stays
    assert not buffer.offer(5.0, *episode(3, 4.0))
    assert buffer.offer(15.0, *episode(3, 5.0))
    assert sorted(buffer.returns) == [15.0, 20.0]


def test_an_episode_split_across_rollouts_is_stitched():
    unfinished = []
    obs = np.arange(10, dtype=float).reshape(10, 1)
    actions = -obs
    dones = np.zeros(10, dtype=bool)
    dones[[3, 9]] = True  # rollout 1: steps 0-3 end an episode, 4-9 end another
    first = list(ppo_gasil.finished_episodes(unfinished, obs[:6], actions[:6], dones[:6]))
    assert [last for last, *_ in first] == [3] and unfinished  # steps 4-5 stay open
    obs[:6] = 99.0  # the rollout buffer is reused: the open piece must not change with it
    second = list(ppo_gasil.finished_episodes(unfinished, obs[6:], actions[6:], dones[6:]))
    (last, stitched_obs, stitched_actions), = second
    assert last == 3  # its last step in the second rollout
    np.testing.assert_array_equal(stitched_obs[:, 0], [4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(stitched_actions[:, 0], [-4, -5, -6, -7, -8, -9])
    assert not unfinished


def test_discriminator_separates_two_sets_and_the_bonus_is_larger_on_buffer_like_pairs():
    """Seed 0 trains on its buffer; seed 1, whose buffer is empty, does not train (nor draws random numbers)."""
    generators = [torch.Generator().manual_seed(seed) for seed in (0, 1)]
    disc = ppo_gasil.Discriminator(4, 2, generators)
    disc_params, disc_grad = ppo_gasil.flatten_parameters(disc)
    optimizer = torch.optim.Adam(disc_params, lr=3e-3)
    untrained = {name: tensor[1].clone() for name, tensor in disc.state_dict().items()}
    policy_obs, policy_actions = torch.randn(2, 1024, 4) + 1.0, torch.randn(2, 1024, 2) + 1.0
    buffer_obs, buffer_actions = torch.randn(300, 4) - 1.0, torch.randn(300, 2) - 1.0
    second_state = generators[1].get_state()
    for _ in range(20):
        (loss, accuracy_policy, accuracy_buffer) = ppo_gasil.train_discriminator(
            disc, optimizer, disc_params, disc_grad, policy_obs, policy_actions, [buffer_obs, None],
            [buffer_actions, None], epochs=2, num_minibatches=4, generators=generators)
    assert accuracy_policy[0] > 0.9 and accuracy_buffer[0] > 0.9 and loss[0] < 0.5
    assert np.isnan([loss[1], accuracy_policy[1], accuracy_buffer[1]]).all()
    assert all(torch.equal(disc.state_dict()[name][1], tensor) for name, tensor in untrained.items())
    assert torch.equal(generators[1].get_state(), second_state)
    bonus_policy = ppo_gasil.imitation_bonus(disc, policy_obs, policy_actions)[0].mean()
    bonus_buffer = ppo_gasil.imitation_bonus(disc, buffer_obs.expand(2, -1, -1), buffer_actions.expand(2, -1, -1))[0].mean()
    assert bonus_buffer > 3 * bonus_policy
    torch.testing.assert_close(ppo_gasil.imitation_bonus(disc, policy_obs[:, :5], policy_actions[:, :5]),
                               -torch.log(torch.sigmoid(disc.logits(policy_obs[:, :5], policy_actions[:, :5]))).detach())


def test_end_to_end_writes_every_tag(tmp_path, monkeypatch, capsys):
    scalars = read_scalars(run_main("ppo_gasil", SMOKE_FLAGS + ["--buffer-size", "3"], tmp_path, monkeypatch))
    assert GASIL_TAGS <= set(scalars)
    # The buffer ranks by the external return (the one logged), though the policy's reward holds -log D.
    assert [size for _, size in scalars["charts/buffer_size"]][-1] == 3
    logged_returns = sorted(value for _, value in scalars["charts/episodic_return"])
    assert scalars["charts/buffer_return_max"][-1][1] == pytest.approx(logged_returns[-1])  # ranked by R_ext
    assert scalars["charts/buffer_return_min"][-1][1] == pytest.approx(logged_returns[-3])
    assert "imitation bonus on" in capsys.readouterr().out


def test_same_seed_gives_identical_numbers(tmp_path, monkeypatch):
    first, second = (read_scalars(run_main("ppo_gasil", SMOKE_FLAGS + ["--seed", "5"], tmp_path, monkeypatch))
                     for _ in range(2))
    for tag in ("charts/episodic_return", "charts/imitation_reward", "losses/disc_loss", "losses/value_loss"):
        assert first[tag] == second[tag]

