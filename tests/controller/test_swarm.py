"""The vectorised swarm controller makes the same decisions as one EscapeController per agent."""

from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np
import pytest

from controller import evasion
from controller.escape import AgentState, EscapeController, EscapeMode, Message, Neighbours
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
@pytest.mark.parametrize("preset", ["gazebo-6-states", "gazebo-4-uvdar", "matlab-50", "boids-states",
                                    "obstacles-4-uvdar+slide", "gazebo-6-states+change",
                                    "gazebo-4-uvdar+change", "gazebo-6-states+lateral",
                                    "obstacles-4-uvdar+lateral", "gazebo-6-states+topological",
                                    "gazebo-4-uvdar+topological", "swarm-states", "swarm-uvdar-level+level",
                                    "obstacles-4-uvdar+level", "gazebo-6-states+commit",
                                    "gazebo-6-states+alarm", "gazebo-4-uvdar+alarm",
                                    "gazebo-6-states+predict", "swarm-states+predict", "gazebo-4-uvdar+guard",
                                    "gazebo-6-states+guard", "gazebo-4-uvdar+fountain",
                                    "gazebo-6-states+fountain", "obstacles-4-uvdar+yield",
                                    "obstacles-4-uvdar+brake"])
@pytest.mark.parametrize("communication", [False, True])
def test_swarm_controller_equals_per_agent_controllers(preset, communication, seed):
    name, _, slide = preset.partition("+")
    params = SwarmParams.preset(name)
    if slide == "slide":  # beyond the thesis: Active agents slide along obstacles with their escape
        params = SwarmParams.from_dict({"obstacle": {"slide_escape": 0.5}}, base=params)
    if slide == "change":  # beyond the thesis: the change test, alone or besides the LED code
        change = {"passive_trigger": "change", "change": {}} if name == "gazebo-6-states" else \
            {"change": {"drift": 0.5, "threshold": 0.3, "smoothing": 1.0}}
        params = SwarmParams.from_dict({"escape": change}, base=params)
    if slide == "lateral":  # beyond the thesis: the escape leaves the predator's path
        params = SwarmParams.from_dict({"escape": {"lateral": {}}}, base=params)
    if slide == "alarm":  # beyond the thesis: Passive agents flee from the predator they infer
        alarm = {"alarm": {"following": 0.5}, "lateral": {}}
        if name == "gazebo-6-states":
            alarm.update(passive_trigger="change", change={})
        params = SwarmParams.from_dict({"escape": alarm}, base=params)
    if slide == "predict":  # beyond the thesis: the change test on the residual of a Boids prediction
        predict = {"passive_trigger": "change",  # states one or two steps late
                   "change": {"predict": {"latency": 1 + seed % 2}, "drift": 0.2, "threshold": 0.01}}
        params = SwarmParams.from_dict({"escape": predict}, base=params)
    if slide == "guard":  # beyond the thesis: a predator near a neighbour makes the agent Active;
        # the Escape force at least min_gain within d_E2
        guard = {"guard": 8.0, "lateral": {}, "min_gain": 1.0}
        params = SwarmParams.from_dict({"escape": guard}, base=params)
    if slide in ("yield", "brake"):  # beyond the thesis: braking, the obstacle force yielding or not
        params = SwarmParams.from_dict({"braking": {"obstacle_yield": slide == "yield"}}, base=params)
    if slide == "fountain":  # beyond the thesis: the group parts round the predator's line
        fountain = {"guard": 8.0, "fountain": {"cue": 0.8, "link": 6.0}}
        params = SwarmParams.from_dict({"escape": fountain}, base=params)
    if slide == "commit":  # beyond the thesis: the lateral escape keeps the side it has taken
        params = SwarmParams.from_dict({"escape": {"lateral": {"commit_margin": 1.0}}}, base=params)
    if slide == "topological":  # beyond the thesis: the k nearest within r_B, Separation averaged
        params = SwarmParams.from_dict({"neighbourhood": {"k": 3, "mean_separation": seed % 3 > 0}},
                                       base=params)
    if slide == "level":  # beyond the thesis: level flight (the obstacle force keeps its vertical part)
        params = SwarmParams.from_dict({"level": {"k_z": 1.5, "c_z": 2.5}}, base=params)
    if seed % 2:  # the hover gate of (4.8) as the built-in states-sharing scenarios use it
        params = SwarmParams.from_dict({"escape": {"delta_min_speed": 0.2}}, base=params) \
            if params.has_escape else params
    rng = np.random.default_rng(seed * 1000 + zlib.crc32(f"{preset}{communication}".encode()) % 1000)
    pos = rng.normal(0, 4, (N, 3)) + [0, 0, 5]
    vel = rng.normal(0, 1, (N, 3))
    agents = [EscapeController(i, params, communication) for i in range(N)]
    swarm = SwarmController(N, params, communication)
    seen_modes = set()
    flew = set()  # the modes of agents that knew the predator's line (FountainParams)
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
        if swarm.memory.fountain is not None:
            flew |= {MODES[m] for m in batch.mode[swarm.memory.fountain.known]}
        for i, agent in enumerate(agents):
            m = ids[i] >= 0
            messages = [Message(9, t, "active", np.array(msgs[i]).reshape(-1, 3))] if msgs[i] else []
            d = agent.step(AgentState(pos[i], vel[i]),
                           Neighbours(ids[i][m], rel[i][m], nv[i][m], code[i][m]),
                           pred[i], obst[i], messages, t)
            assert MODES[batch.mode[i]] is d.mode, (k, i)
            np.testing.assert_allclose(batch.desired_position[i], d.desired_position, atol=1e-9)
            for term in ("cohesion", "separation", "alignment", "obstacle", "escape", "following", "braking",
                         "level"):
                if term in batch.force:
                    np.testing.assert_allclose(batch.force[term][i], getattr(d.forces, term), atol=1e-9,
                                               err_msg=f"{term} step {k} agent {i}")
            if params.level is not None:  # level: the vertical force is the hold plus the obstacles'
                z_force = sum(batch.force.values())[i, 2]
                hold = 1.5 * (swarm.memory.z_ref[i] - pos[i, 2]) - 2.5 * vel[i, 2]
                np.testing.assert_allclose(z_force, hold + batch.force["obstacle"][i, 2], atol=1e-9)
            seen_modes.add(d.mode)
        pos = batch.desired_position
        vel = np.clip(batch.desired_velocity, -3, 3)
    if params.has_escape:
        assert len(seen_modes) >= 2  # the run went through transitions
    if slide == "fountain":
        # Active agents drew the line and flew it back once Normal again; without communication
        # Passive ones read it too
        assert {m.value for m in flew} >= ({"active", "normal"} if communication else
                                           {"active", "normal", "passive"})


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


def test_an_active_agent_at_a_wall_can_slide_off_the_predators_path():
    """Beyond the thesis (ObstacleParams.slide_escape). An Active agent 1.5 m from a wall
    (inside r_O = 1.6 m), running along it towards -y, with the predator behind it on the -y
    side: the thesis' orthogonal force (2.22) drives it on along its velocity, towards the
    predator's path; with slide_escape 0.5 s it slides along v + 0.5 s F_E, to +y, away.
    Outside r_O the thesis' force is left as it is."""
    from controller.escape import EscapeMode
    from controller.params import ObstacleParams

    base = SwarmParams.preset("obstacles-4-uvdar")
    assert base.obstacle.slide_escape == 0.0  # the thesis unless a scenario asks
    wall = np.column_stack([np.full(5, -1.5), np.linspace(-1.0, 1.0, 5), np.zeros(5)])
    own_v = np.array([-1.0, -1.5, 0.0])
    near = np.array([[1.0, -1.5, 5.0]])  # world; the agent is at (0, 0, 5)

    def obstacle_force(params, predator=near, gap=0.0):
        pos = np.array([[gap, 0.0, 5.0]])  # gap: m further from the wall
        obs = SwarmObservation(pos, own_v[None], np.full((1, 0), -1), np.zeros((1, 0, 3)),
                               np.zeros((1, 0, 3)), np.zeros((1, 0), bool), Padded.empty(1),
                               Padded.from_rows([wall - [gap, 0.0, 0.0]]), Padded.empty(1))
        active = np.array([MODES.index(EscapeMode.ACTIVE)], np.int8)
        terms = SwarmController(1, params, False).forces(obs, active, Padded.from_rows([predator]))
        return terms["obstacle"][0], terms["escape"][0]

    f_thesis, f_e = obstacle_force(base)
    assert f_e[1] > 0  # the escape points away from the predator: +y along the wall
    assert f_thesis[1] < -50  # within r_O (2.22) is huge, along the velocity: -y
    sliding = SwarmParams.from_dict({"obstacle": {"slide_escape": 0.5}}, base=base)
    f_slide, _ = obstacle_force(sliding)
    assert f_slide[1] > 50
    assert f_slide[0] > 100 and f_thesis[0] > 100  # both push it off the wall (2.17)
    # From 12.6 m the escape is weak (0.18) and v still leads: the thesis' direction.
    f_far, _ = obstacle_force(sliding, np.array([[7.0, -10.5, 5.0]]))
    assert f_far[1] < -50
    # 2.5 m from the wall, outside r_O: exactly the thesis' force, though the escape is strong.
    f_out, f_e_out = obstacle_force(sliding, near + [1.0, 0.0, 0.0], gap=1.0)
    assert f_e_out[1] > 1.0
    np.testing.assert_array_equal(f_out, obstacle_force(base, near + [1.0, 0.0, 0.0], gap=1.0)[0])
    assert f_out[1] < 0
    for bad in (-1.0, float("nan"), True, "0.5"):
        with pytest.raises(ValueError, match="slide_escape"):
            ObstacleParams(k_o1=6.0, k_o2=6.0, r_o=1.6, d_o_max=6.0, slide_escape=bad)


@pytest.mark.parametrize("over", [False, True])
def test_a_passive_agent_back_with_its_group_after_the_fountain_turns_normal(over):
    """Tmr (4.4.3) keeps a Passive agent Passive for t_esc (30 s); with the fountain, one back
    with its group after the escape (``Fountain.over``) turns Normal, in both controllers."""
    params = SwarmParams.from_dict({"escape": {"guard": 10.0, "fountain": {}}},
                                   base=SwarmParams.preset("gazebo-4-uvdar"))
    lines = replace(evasion.Fountain.empty(1), over=np.array([over]))
    agent = EscapeController(0, params)
    agent.memory = replace(agent.memory, mode=EscapeMode.PASSIVE, t_passive_start=0.0, fountain=lines)
    d = agent.step(AgentState([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]), Neighbours(np.zeros(0), np.zeros((0, 3)),
                   np.zeros((0, 3))), np.zeros((0, 3)), np.zeros((0, 3)), [], 1.0)
    swarm = SwarmController(1, params, False)
    swarm.memory = replace(swarm.memory, mode=np.array([2], np.int8), t_passive_start=np.zeros(1),
                           fountain=lines)
    none = Padded(np.zeros((1, 0, 3)), np.zeros((1, 0), bool))
    obs = SwarmObservation(np.array([[0.0, 0.0, 5.0]]), np.zeros((1, 3)), np.full((1, 0), -1),
                           np.zeros((1, 0, 3)), np.zeros((1, 0, 3)), np.zeros((1, 0), bool), none, none, none)
    batch = swarm.step(obs, 1.0)
    assert d.mode is (EscapeMode.NORMAL if over else EscapeMode.PASSIVE)
    assert MODES[batch.mode[0]] is d.mode
