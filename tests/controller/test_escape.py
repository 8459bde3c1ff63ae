"""Every mode transition of sections 4.4 and 4.5, the total force per mode and (2.32)."""

from __future__ import annotations

import numpy as np
import pytest

from controller import forces
from controller.escape import (
    AgentState,
    EscapeController,
    EscapeMode,
    LedCode,
    Message,
    Neighbours,
    desired_position,
    velocity_variance,
)
from controller.params import SwarmParams

STATES = SwarmParams.preset("gazebo-6-states")  # delta_TH trigger, t_nd 3, t_esc 30
UVDAR = SwarmParams.preset("gazebo-4-uvdar")  # LED-code trigger, t_nd 2
HOME = AgentState(position=[0.0, 0.0, 5.0], velocity=[0.0, 0.0, 0.0])
NONE = np.zeros((0, 3))


def neighbours(velocity=(0.5, 0.0, 0.0), active_code=False):
    return Neighbours(ids=[1], rel_pos=[[5.0, 0.0, 0.0]], velocity=[velocity],
                      active_code=[active_code])


def step(ctrl, t, predators=NONE, nb=None, messages=()):
    return ctrl.step(HOME, nb if nb is not None else neighbours(), predators, NONE, messages, t)


# --- without communication (4.4) --------------------------------------------------------

def test_predator_within_d_e1_makes_active():
    ctrl = EscapeController(0, STATES)
    assert step(ctrl, 0.0).mode is EscapeMode.NORMAL
    d = step(ctrl, 0.1, predators=[[8.0, 0, 0]])
    assert d.mode is EscapeMode.ACTIVE
    assert d.led_code is LedCode.ACTIVE
    np.testing.assert_allclose(d.message.predators, [[8.0, 0, 5.0]])  # world frame
    assert d.forces.escape[0] < 0  # away from the predator


def test_predator_beyond_d_e1_does_not_activate():
    ctrl = EscapeController(0, STATES)
    assert step(ctrl, 0.0, predators=[[11.0, 0, 0]]).mode is EscapeMode.NORMAL


def test_active_holds_between_d_e1_and_d_e2_and_ends_beyond_d_e2():
    ctrl = EscapeController(0, STATES)
    step(ctrl, 0.0, predators=[[8.0, 0, 0]])
    assert step(ctrl, 0.1, predators=[[12.0, 0, 0]]).mode is EscapeMode.ACTIVE
    assert step(ctrl, 0.2, predators=[[16.0, 0, 0]]).mode is EscapeMode.NORMAL


def test_active_ends_after_t_nd_without_detection():
    ctrl = EscapeController(0, STATES)
    step(ctrl, 0.0, predators=[[8.0, 0, 0]])
    held = step(ctrl, 2.9)  # t_nd = 3 s not yet over
    assert held.mode is EscapeMode.ACTIVE
    assert held.forces.escape[0] < 0  # still escaping from where it was last seen
    assert step(ctrl, 3.2).mode is EscapeMode.NORMAL


def test_velocity_variance_makes_passive():
    assert velocity_variance([[-1.0, 0, 0]], [[1.0, 0, 0]])[0] == pytest.approx(1.0)
    ctrl = EscapeController(0, STATES)
    step(ctrl, 0.0, nb=neighbours((1.0, 0, 0)))
    assert step(ctrl, 0.1, nb=neighbours((1.1, 0, 0))).mode is EscapeMode.NORMAL  # delta 0.05
    d = step(ctrl, 0.2, nb=neighbours((-1.0, 0, 0)))  # delta 2.1/2.1 = 1 > 0.75
    assert d.mode is EscapeMode.PASSIVE
    assert d.led_code is LedCode.IDENTITY
    np.testing.assert_array_equal(d.forces.escape, np.zeros(3))


def test_led_code_makes_passive_and_velocity_does_not():
    ctrl = EscapeController(0, UVDAR)
    step(ctrl, 0.0, nb=neighbours((1.0, 0, 0)))
    assert step(ctrl, 0.1, nb=neighbours((-1.0, 0, 0))).mode is EscapeMode.NORMAL
    assert step(ctrl, 0.2, nb=neighbours(active_code=True)).mode is EscapeMode.PASSIVE


def test_passive_ends_after_t_esc():
    ctrl = EscapeController(0, UVDAR)
    step(ctrl, 0.0, nb=neighbours(active_code=True))
    assert step(ctrl, 29.9).mode is EscapeMode.PASSIVE
    assert step(ctrl, 30.1).mode is EscapeMode.NORMAL


def test_passive_to_active_on_a_predator():
    ctrl = EscapeController(0, UVDAR)
    step(ctrl, 0.0, nb=neighbours(active_code=True))
    assert step(ctrl, 0.1, predators=[[5.0, 0, 0]]).mode is EscapeMode.ACTIVE


def test_passive_force_uses_passive_parameters_and_following():
    ctrl = EscapeController(0, UVDAR)
    nb = neighbours((1.0, 0.0, 0.0), active_code=True)
    d = step(ctrl, 0.0, nb=nb)
    assert d.mode is EscapeMode.PASSIVE
    np.testing.assert_allclose(d.forces.cohesion, forces.cohesion(nb.rel_pos, UVDAR.passive.cohesion))
    np.testing.assert_allclose(d.forces.separation,
                               forces.separation(nb.rel_pos, UVDAR.passive.separation))
    np.testing.assert_allclose(d.forces.following, forces.following(nb.velocity, UVDAR.following))
    assert d.forces.following[0] > 0


# --- with communication (4.5) -----------------------------------------------------------

def active_message(predator_world):
    return Message(sender=3, t=0.0, mode=EscapeMode.ACTIVE, predators=[predator_world])


def test_message_with_near_predator_makes_active():
    ctrl = EscapeController(0, STATES, communication=True)
    d = step(ctrl, 0.0, messages=[active_message([12.0, 0, 5.0])])  # 12 m < d_E2 = 15 m
    assert d.mode is EscapeMode.ACTIVE
    np.testing.assert_allclose(d.forces.escape,
                               forces.escape([[12.0, 0, 0]], STATES.escape.force))


def test_message_with_far_predator_makes_passive():
    ctrl = EscapeController(0, STATES, communication=True)
    assert step(ctrl, 0.0, messages=[active_message([20.0, 0, 5.0])]).mode is EscapeMode.PASSIVE


def test_all_normal_messages_revert_to_normal():
    ctrl = EscapeController(0, STATES, communication=True)
    step(ctrl, 0.0, messages=[active_message([20.0, 0, 5.0])])
    normal = Message(sender=3, t=0.1, mode=EscapeMode.NORMAL)
    assert step(ctrl, 0.1, messages=[normal]).mode is EscapeMode.NORMAL


def test_communication_ignores_velocity_variance():
    ctrl = EscapeController(0, STATES, communication=True)
    step(ctrl, 0.0, nb=neighbours((1.0, 0, 0)))
    assert step(ctrl, 0.1, nb=neighbours((-1.0, 0, 0))).mode is EscapeMode.NORMAL


def test_own_detection_beats_messages():
    ctrl = EscapeController(0, STATES, communication=True)
    normal = Message(sender=3, t=0.0, mode=EscapeMode.NORMAL)
    assert step(ctrl, 0.0, predators=[[5.0, 0, 0]], messages=[normal]).mode is EscapeMode.ACTIVE


# --- Boids alone, neighbourhood, integration, determinism -------------------------------

def test_boids_alone_never_escapes():
    ctrl = EscapeController(0, SwarmParams.preset("boids-states"))
    d = step(ctrl, 0.0, predators=[[2.0, 0, 0]], nb=neighbours(active_code=True))
    assert d.mode is EscapeMode.NORMAL
    np.testing.assert_array_equal(d.forces.escape, np.zeros(3))


def test_neighbours_beyond_r_b_do_not_count():
    ctrl = EscapeController(0, STATES)  # r_B = 8 m
    far = Neighbours(ids=[1, 2], rel_pos=[[5.0, 0, 0], [0, 9.0, 0]],
                     velocity=[[0, 0, 0], [3.0, 0, 0]])
    d = step(ctrl, 0.0, nb=far)
    np.testing.assert_allclose(d.forces.cohesion, forces.cohesion([[5.0, 0, 0]],
                                                                  STATES.normal.cohesion))
    np.testing.assert_array_equal(d.forces.alignment, np.zeros(3))


def test_desired_position_is_2_32():
    own = AgentState(position=[1.0, 2.0, 3.0], velocity=[1.0, 0.0, -1.0])
    p, v = desired_position(own, [2.0, 4.0, 0.0], 0.5)
    np.testing.assert_allclose(p, [1.0 + 0.5 + 0.25, 2.0 + 0.5, 3.0 - 0.5])  # p + v dt + a dt^2/2
    np.testing.assert_allclose(v, [2.0, 2.0, -1.0])  # (2.29)


def test_controller_integrates_between_steps():
    ctrl = EscapeController(0, STATES)
    step(ctrl, 0.0)
    d = step(ctrl, 0.1)
    expected, _ = desired_position(HOME, d.forces.total, 0.1)
    np.testing.assert_allclose(d.desired_position, expected)


def test_same_inputs_same_decisions():
    runs = []
    for _ in range(2):
        ctrl = EscapeController(0, STATES)
        out = [step(ctrl, 0.1 * k, predators=[[9.0 - k, 0, 0]] if k > 3 else NONE,
                    nb=neighbours((np.sin(k), 0, 0))) for k in range(10)]
        runs.append(np.array([d.desired_position for d in out]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_time_going_back_is_an_error():
    ctrl = EscapeController(0, STATES)
    step(ctrl, 1.0)
    with pytest.raises(ValueError, match="earlier"):
        step(ctrl, 0.5)


def test_obstacle_clustering_counts_each_obstacle_once():
    from controller.escape import ObstacleClustering

    wall = np.stack([np.full(41, 3.0), np.linspace(-2, 2, 41), np.zeros(41)], axis=1)
    pole = np.array([[-2.5, 0.0, 0.0]])
    pts = np.concatenate([wall, pole])
    per_point = EscapeController(0, STATES).step(HOME, Neighbours.empty(), NONE, pts, [], 0.0)
    clustered = EscapeController(0, STATES, clustering=ObstacleClustering()).step(
        HOME, Neighbours.empty(), NONE, pts, [], 0.0)
    expected = forces.obstacle([[3.0, 0.0, 0.0], [-2.5, 0.0, 0.0]], HOME.velocity, STATES.obstacle)
    np.testing.assert_allclose(clustered.forces.obstacle, expected, atol=1e-3)
    assert per_point.forces.obstacle[0] < 0 < clustered.forces.obstacle[0]  # the nearer pole wins
