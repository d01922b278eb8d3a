"""The twin's mode cross-entropy (``nest_torch.loss.NestLoss``) against the hand values of
``crates/nest-model/tests/loss.rs``: the winner and distance targets, the central mode's NLL
and the central mode mass ``β`` (``q ← (1 − β) q + β e_0``)."""

from __future__ import annotations

import math

import pytest

torch = pytest.importorskip("torch")

from nest_torch.loss import NestLoss  # noqa: E402


def case():
    """B = 1, K = 2, T = 2 (loss.rs's ``case([2, 0])``): mode 1 wins, ADE 1.5 and 0.25."""
    loc = torch.tensor([[[[0.0, 0.0], [0.0, 0.0]], [[1.0, 0.5], [2.0, 0.0]]]])
    scale = torch.tensor([[[[1.0, 1.0], [1.0, 1.0]], [[0.5, 1.0], [2.0, 0.25]]]])
    logits = torch.tensor([[0.3, -0.2]], requires_grad=True)
    future = torch.tensor([[[1.0, 0.0], [2.0, 0.0]]])
    mask = torch.ones(1, 2)
    return loc, scale, logits, future, mask


LSE = math.log(math.exp(0.3) + math.exp(-0.2))
LP0, LP1 = 0.3 - LSE, -0.2 - LSE


def test_the_winner_and_distance_targets_match_the_hand_values() -> None:
    loc, scale, logits, future, mask = case()
    hard = NestLoss()(loc, scale, logits, future, mask)
    assert hard.winner.tolist() == [1]
    assert abs(hard.ce.item() + LP1) < 1e-6
    q0 = 1.0 / (1.0 + math.exp((1.5 - 0.25) / 0.5))
    soft = NestLoss(distance_temperature=0.5)(loc, scale, logits, future, mask)
    assert abs(soft.ce.item() + (q0 * LP0 + (1 - q0) * LP1)) < 1e-6


@pytest.mark.parametrize("beta", [0.0, 0.6, 1.0])
def test_the_central_mode_mass_moves_a_share_of_the_target_onto_generator_0(beta) -> None:
    loc, scale, logits, future, mask = case()
    q0 = 1.0 / (1.0 + math.exp((1.5 - 0.25) / 0.5))
    m0, m1 = (1 - beta) * q0 + beta, (1 - beta) * (1 - q0)
    parts = NestLoss(distance_temperature=0.5, central_mode_mass=beta)(
        loc, scale, logits, future, mask)
    assert abs(parts.ce.item() + (m0 * LP0 + m1 * LP1)) < 1e-6
    plain = NestLoss()(loc, scale, logits, future, mask)
    assert abs(parts.nll.item() - plain.nll.item()) < 1e-7
    parts.total.backward()
    grad = logits.grad[0].tolist()
    assert abs(grad[0] - (math.exp(LP0) - m0)) < 1e-6
    assert abs(grad[1] - (math.exp(LP1) - m1)) < 1e-6
    winner = NestLoss(central_mode_mass=beta)(loc, scale, logits, future, mask)
    assert abs(winner.ce.item() + (beta * LP0 + (1 - beta) * LP1)) < 1e-6


def test_the_central_mode_adds_generator_0s_nll() -> None:
    loc, scale, logits, future, mask = case()
    w = 0.7
    ln2 = math.log(2.0)
    parts = NestLoss(central_mode_weight=w)(loc, scale, logits, future, mask)
    assert abs(parts.nll.item() - ((ln2 + 0.25) + w * (2 * ln2 + 1.5))) < 1e-6
