"""ppo_rnd.py: the RND bonus, its normalisation, the fixed target, an end-to-end run, seeding, bad input."""

import numpy as np
import torch

import ppo_rnd
from conftest import SMOKE_FLAGS, read_scalars, run_main
from test_ppo import PPO_TAGS

RND_TAGS = PPO_TAGS | {"charts/intrinsic_reward", "charts/intrinsic_reward_raw", "losses/rnd_loss"}


def generators(*seeds):
    return [torch.Generator().manual_seed(seed) for seed in seeds]


def test_trained_states_get_a_much_smaller_bonus_than_unseen_ones_and_the_target_stays_fixed():
    target = ppo_rnd.rnd_network(6, 16, generators(0)).requires_grad_(False)
    predictor = ppo_rnd.rnd_network(6, 16, generators(1))
    target_before = [p.clone() for p in target.parameters()]
    optimizer = torch.optim.Adam(predictor.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    seen = torch.from_numpy(rng.normal(-1.0, 0.3, (1, 512, 6)).astype(np.float32))
    unseen = torch.from_numpy(rng.normal(1.5, 0.3, (1, 512, 6)).astype(np.float32))
    bonus_before = ppo_rnd.rnd_bonus(predictor, target, seen).mean()
    for _ in range(40):
        ppo_rnd.train_predictor(predictor, target, optimizer, seen, epochs=5, num_minibatches=4, update_proportion=0.5,
                                generators=generators(2))
    seen_bonus = ppo_rnd.rnd_bonus(predictor, target, seen).mean()
    unseen_bonus = ppo_rnd.rnd_bonus(predictor, target, unseen).mean()
    assert seen_bonus < 0.1 * bonus_before
    assert seen_bonus < 0.1 * unseen_bonus
    for before, after in zip(target_before, target.parameters()):
        assert torch.equal(before, after)


def test_bonus_is_the_squared_prediction_error_of_each_seeds_own_networks():
    target, predictor = ppo_rnd.rnd_network(3, 4, generators(0, 1)), ppo_rnd.rnd_network(3, 4, generators(2, 3))
    x = torch.randn(2, 5, 3)
    expected = ((predictor(x) - target(x)) ** 2).sum(-1).detach()
    torch.testing.assert_close(ppo_rnd.rnd_bonus(predictor, target, x), expected)
    alone = ppo_rnd.rnd_network(3, 4, generators(1)), ppo_rnd.rnd_network(3, 4, generators(3))
    torch.testing.assert_close(ppo_rnd.rnd_bonus(alone[1], alone[0], x[1:]), expected[1:])  # seed 1 as if alone


def test_update_proportion_limits_the_samples_each_step_trains_on():
    target, predictor = ppo_rnd.rnd_network(3, 4, generators(0)), ppo_rnd.rnd_network(3, 4, generators(1))
    sizes = []
    predictor.register_forward_hook(lambda module, inputs, output: sizes.append(inputs[0].shape[1]))
    optimizer = torch.optim.Adam(predictor.parameters())
    ppo_rnd.train_predictor(predictor, target, optimizer, torch.randn(1, 400, 3), epochs=2, num_minibatches=4,
                            update_proportion=0.25, generators=generators(2))
    assert sizes == [25] * 8  # 2 epochs x 4 minibatches of 100, each training on 25


def test_bonus_normalisation_on_a_hand_made_stream():
    """The bonus is divided by the running std of its discounted sum, CleanRL's: cut only at a terminal
    step, before its reward is added; no mean is subtracted."""
    scaler = ppo_rnd.ReturnScaler(num_seeds=1, num_envs=1, gamma=0.5)
    bonus = np.full((1, 4, 1), 2.0)  # (seeds, steps, envs)
    terminations = np.array([False, False, True, False]).reshape(1, 4, 1)
    sums = np.array([2.0, 3.0, 2.0, 3.0])  # 2, 2*0.5+2, cut before the terminal step's 2, then 2*0.5+2
    # the statistics start from variance 1 with weight 1e-4, as Gymnasium's do
    count = 1e-4 + 4
    var = (1e-4 * 1.0 + 4 * sums.var() + sums.mean() ** 2 * 1e-4 * 4 / count) / count
    np.testing.assert_allclose(scaler(bonus, terminations), bonus / np.sqrt(var + 1e-8))
    assert np.all(scaler(bonus, terminations) > 0)  # no mean subtraction: a positive bonus stays positive


def test_end_to_end_writes_every_tag(tmp_path, monkeypatch):
    scalars = read_scalars(run_main("ppo_rnd", SMOKE_FLAGS, tmp_path, monkeypatch))
    assert RND_TAGS <= set(scalars)
    raw = [value for _, value in scalars["charts/intrinsic_reward_raw"]]
    assert all(value > 0 for value in raw)
    assert all(value > 0 for _, value in scalars["losses/rnd_loss"])
    # The predictor trains and the target stays as it was drawn (seed 1: the agent's weights, f, then f^).
    checkpoint = torch.load(next(tmp_path.glob("*/checkpoint.pt")), weights_only=True)
    generator = torch.Generator().manual_seed(1)
    ppo_rnd.Agent(11, 3, [generator])
    target, predictor = (ppo_rnd.rnd_network(11, 64, [generator]).state_dict() for _ in range(2))
    assert all(torch.equal(checkpoint["rnd_target"][name], target[name]) for name in target)
    assert not any(torch.equal(checkpoint["rnd_predictor"][name], predictor[name]) for name in predictor)


def test_same_seed_gives_identical_numbers(tmp_path, monkeypatch):
    first, second = (read_scalars(run_main("ppo_rnd", SMOKE_FLAGS + ["--seed", "3"], tmp_path, monkeypatch))
                     for _ in range(2))
    for tag in ("charts/episodic_return", "charts/intrinsic_reward", "losses/rnd_loss", "losses/value_loss"):
        assert first[tag] == second[tag]

