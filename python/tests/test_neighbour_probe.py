"""Tests of ``python/scripts/neighbour_probe.py`` against hand-built samples.

- the lane slots pick the nearest neighbour ahead / behind in the target's lane and the
  lanes beside it, with velocities relative to the target, and leave empty slots at zero;
- the ridge regression recovers an exact linear map (vanishing ``lam``);
- ``rmse_at`` equals the masked RMSE computed by hand.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

np = pytest.importorskip("numpy")
pytest.importorskip("safetensors")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "neighbour_probe.py"
spec = importlib.util.spec_from_file_location("neighbour_probe", SCRIPT)
probe = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe)

T_H, T_F = 3, 25


def batch(positions, velocities):
    """One sample, agents at constant `positions` [(x, y)] with `velocities` [(vx, vy)]."""
    n = len(positions)
    agents = np.zeros((1, n, T_H, 8))
    for a, ((x, y), (vx, vy)) in enumerate(zip(positions, velocities)):
        for t in range(T_H):
            agents[0, a, t, :4] = (x + vx * probe.DT * (t - T_H + 1), y, vx, vy)
    return {
        "agents": agents,
        "agent_mask": np.ones((1, n, T_H)),
        "agent_valid": np.ones((1, n)),
        "future": np.zeros((1, T_F, 2)),
        "future_mask": np.ones((1, T_F)),
    }


def slot(features, k):
    width = T_H * 6 + T_H + 1
    return features[0, k * width : (k + 1) * width]


def test_slots_pick_the_nearest_neighbour_of_each_lane_side():
    b = batch(
        # target; leader 20 m ahead; a farther car in the same lane; behind in the lane to the
        # left (y = +3.9 m: lane +1); ahead in the lane to the right (y = -3.6 m: lane -1)
        [(0.0, 0.0), (20.0, 0.5), (45.0, -0.3), (-12.0, 3.9), (8.0, -3.6)],
        [(30.0, 0.0), (27.0, 0.0), (31.0, 0.0), (33.0, 0.0), (29.0, 0.0)],
    )
    f = probe.neighbour_features(b)
    assert f.shape == (1, 6 * (T_H * 6 + T_H + 1))
    order = {s: i for i, s in enumerate(probe.SLOTS)}
    leader = slot(f, order[(0, 1)])
    assert leader[-1] == 1.0
    hist = leader[: T_H * 6].reshape(T_H, 6)
    np.testing.assert_allclose(hist[-1, :2], [20.0, 0.5])
    np.testing.assert_allclose(hist[:, 2], 27.0 - 30.0)  # velocity relative to the target
    left_behind = slot(f, order[(1, -1)]).reshape(-1)
    assert left_behind[-1] == 1.0
    np.testing.assert_allclose(left_behind[: T_H * 6].reshape(T_H, 6)[-1, :3], [-12.0, 3.9, 3.0])
    right_ahead = slot(f, order[(-1, 1)])
    assert right_ahead[-1] == 1.0
    np.testing.assert_allclose(right_ahead[: T_H * 6].reshape(T_H, 6)[-1, :2], [8.0, -3.6])
    for empty in ((0, -1), (1, 1), (-1, -1)):
        assert not slot(f, order[empty]).any()


def test_padded_and_unobserved_neighbours_are_ignored():
    b = batch([(0.0, 0.0), (20.0, 0.0), (10.0, 0.0)], [(30.0, 0.0)] * 3)
    b["agent_valid"][0, 2] = 0.0  # padding, though nearer
    f = probe.neighbour_features(b)
    order = {s: i for i, s in enumerate(probe.SLOTS)}
    np.testing.assert_allclose(slot(f, order[(0, 1)])[: T_H * 6].reshape(T_H, 6)[-1, 0], 20.0)
    b["agent_mask"][0, 1, -1] = 0.0  # not annotated at the current step: no leader at all
    assert not probe.neighbour_features(b).any()


def test_ridge_recovers_a_linear_map():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 4)) * [1.0, 10.0, 0.1, 3.0] + [0.0, 5.0, -1.0, 2.0]
    w = np.array([[1.0, -2.0], [0.5, 0.0], [3.0, 1.0], [-1.0, 0.25]])
    y = x @ w + [0.3, -0.7]
    f = probe.ridge(x, y, np.ones(500), lam=1e-12)
    q = rng.normal(size=(7, 4))
    np.testing.assert_allclose(f(q), q @ w + [0.3, -0.7], atol=1e-8)


def test_rmse_at_is_the_masked_rmse():
    b = batch([(0.0, 0.0)], [(0.0, 0.0)])
    b["future"] = np.zeros((2, T_F, 2))
    b["future_mask"] = np.ones((2, T_F))
    b["future_mask"][1, 24] = 0.0  # the second sample has no 5 s point
    pred = np.zeros((2, T_F, 2))
    pred[0, 4] = (3.0, 4.0)  # 1 s: errors 5 and 0
    pred[0, 24] = (1.0, 0.0)
    pred[1, 24] = (100.0, 0.0)  # masked
    r = probe.rmse_at(pred, b)
    np.testing.assert_allclose(r[0], np.sqrt(25.0 / 2.0))
    np.testing.assert_allclose(r[4], 1.0)
    np.testing.assert_allclose(r[1:4], 0.0)
