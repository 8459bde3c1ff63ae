"""The vectorised swarm controller makes the same decisions as one EscapeController per agent."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from controller.escape import AgentState, EscapeController, Message, Neighbours
from controller.params import SwarmParams
from controller.swarm import MODES, Padded, SwarmController, SwarmObservation

N = 7


def random_inputs(rng, k, pos, vel):
    """Observations of step k: neighbours (some beyond r_B), predators, points, messages."""
    n = len(pos)
    predator = np.array([30.0 - 2.0 * k, 0.0, 5.0])  # sweeps through the swarm
    nbr, pred, obst, msgs, codes = [], [], [], [], []
    for i in range(n):
        others = [j for j in range(n) if j != i and rng.random() > 0.15]  # some dropouts
        nbr.append(others)
        rel_pred = predator - pos[i]
        sees = rng.random() > 0.3 and np.linalg.norm(rel_pred) < 25.0
        pred.append(rel_pred[None] if sees else np.zeros((0, 3)))
        obst.append(rng.normal(0, 5, (rng.integers(0, 6), 3)))
        codes.append(rng.random(len(others)) > 0.9)
        reported = [predator + rng.normal(0, 0.5, 3)] if rng.random() > 0.6 else []
        msgs.append(reported)
    return nbr, pred, obst, msgs, codes


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("preset", ["gazebo-6-states", "gazebo-4-uvdar", "matlab-50", "boids-states"])
@pytest.mark.parametrize("communication", [False, True])
def test_swarm_controller_equals_per_agent_controllers(preset, communication, seed):
    params = SwarmParams.preset(preset)
    if seed % 2:  # the hover gate of (4.8) as the built-in states-sharing scenarios use it
        params = SwarmParams.from_dict({"escape": {"delta_min_speed": 0.2}}, base=params) \
            if params.has_escape else params
    rng = np.random.default_rng(seed * 1000 + zlib.crc32(f"{preset}{communication}".encode()) % 1000)
    pos = rng.normal(0, 4, (N, 3)) + [0, 0, 5]
    vel = rng.normal(0, 1, (N, 3))
    agents = [EscapeController(i, params, communication) for i in range(N)]
    swarm = SwarmController(N, params, communication)
    seen_modes = set()
    for k in range(40):
        t = 0.1 * k
        nbr, pred, obst, msgs, codes = random_inputs(rng, k, pos, vel)
        width = max(len(x) for x in nbr)
        ids = np.full((N, width), -1)
        rel = np.zeros((N, width, 3))
        nv = np.zeros((N, width, 3))
        code = np.zeros((N, width), bool)
        nv_noise = rng.normal(0, 0.6, (N, N, 3))
        for i, others in enumerate(nbr):
            ids[i, : len(others)] = others
            rel[i, : len(others)] = pos[others] - pos[i]
            nv[i, : len(others)] = vel[others] + nv_noise[i, others]
            code[i, : len(others)] = codes[i]
        obs = SwarmObservation(pos, vel, ids, rel, nv, code, Padded.from_rows(pred),
                               Padded.from_rows(obst), Padded.from_rows([np.array(m).reshape(-1, 3)
                                                                         for m in msgs]))
        batch = swarm.step(obs, t)
        for i, agent in enumerate(agents):
            m = ids[i] >= 0
            messages = [Message(9, t, "active", np.array(msgs[i]).reshape(-1, 3))] if msgs[i] else []
            d = agent.step(AgentState(pos[i], vel[i]),
                           Neighbours(ids[i][m], rel[i][m], nv[i][m], code[i][m]),
                           pred[i], obst[i], messages, t)
            assert MODES[batch.mode[i]] is d.mode, (k, i)
            np.testing.assert_allclose(batch.desired_position[i], d.desired_position, atol=1e-9)
            for term in ("cohesion", "separation", "alignment", "obstacle", "escape", "following"):
                np.testing.assert_allclose(batch.force[term][i], getattr(d.forces, term), atol=1e-9,
                                           err_msg=f"{term} step {k} agent {i}")
            seen_modes.add(d.mode)
        pos = batch.desired_position
        vel = np.clip(batch.desired_velocity, -3, 3)
    if params.has_escape:
        assert len(seen_modes) >= 2  # the run went through transitions


def test_braking_pushes_apart_only_what_closes_too_fast():
    """Two MAVs 4 m apart closing head-on at 2 m/s each: the braking curve allows
    sqrt(2 a (4 - r_0) - a^2/p^2) = 2.40 m/s, so each is pushed back along the line of sight by
    gain (4 - 2.40); flying apart, or without the term (the thesis), nothing."""
    from controller.params import BrakingParams

    base = SwarmParams.preset("gazebo-4-uvdar")
    params = SwarmParams.from_dict({"braking": {}}, base=base)
    assert params.braking == BrakingParams()

    def brake(v, p):
        pos = np.array([[0.0, 0.0, 5.0], [4.0, 0.0, 5.0]])
        vel = np.array([[v, 0.0, 0.0], [-v, 0.0, 0.0]])
        obs = SwarmObservation(pos, vel, np.array([[1], [0]]), (pos[::-1] - pos)[:, None, :],
                               vel[::-1][:, None, :], np.zeros((2, 1), bool), Padded.empty(2),
                               Padded.empty(2), Padded.empty(2))
        return SwarmController(2, p, False).forces(obs, np.zeros(2, np.int8), Padded.empty(2))

    allowed = np.sqrt(2 * 1.0 * 3.0 - 1.0 / 4.0)
    np.testing.assert_allclose(brake(2.0, params)["braking"],
                               [[-(4.0 - allowed), 0, 0], [4.0 - allowed, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(brake(-2.0, params)["braking"], 0.0)
    assert "braking" not in brake(2.0, base)
    # The per-agent controller adds the same term.
    agent = EscapeController(0, params, False)
    d = agent.step(AgentState(np.array([0.0, 0.0, 5.0]), np.array([2.0, 0.0, 0.0])),
                   Neighbours(np.array([1]), np.array([[4.0, 0.0, 0.0]]), np.array([[-2.0, 0.0, 0.0]]),
                              np.array([False])), np.zeros((0, 3)), np.zeros((0, 3)), [], 0.0)
    np.testing.assert_allclose(d.forces.braking, [-(4.0 - allowed), 0, 0], atol=1e-12)
