"""Forces of chapters 2 and 4: hand-computed values for every branch, a per-neighbour
reference loop written from the equations, and degenerate inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from controller import forces
from controller.params import (
    CohesionParams,
    EscapeForceParams,
    FollowingParams,
    ObstacleParams,
    SeparationParams,
)

COH = CohesionParams(d_min=4.0, d_c=6.0, k_1c=0.1, k_2c=1.0)  # Table 2.1
SEP = SeparationParams(d_max=4.0, d_s=2.0, k_1s=0.075, k_2s=1.45)  # Table 2.2
OBS = ObstacleParams(k_o1=4.0, k_o2=4.0, r_o=1.5, d_o_max=6.0)  # Figures 2.10, 2.11
ESC = EscapeForceParams(k_e=7.0, d_e2=15.0)  # Figure 4.3
FOL = FollowingParams(k_f=3.0, d_f=1.0)  # Figure 4.5
X = np.array([1.0, 0.0, 0.0])


# --- reference: one neighbour at a time, scalar maths straight from the equations -------

def ref_cohesion(rel, p):
    total = np.zeros(3)
    for v in rel:
        d = math.sqrt(sum(c * c for c in v))
        p2 = d - p.l
        if p2 <= p.d_min:
            eps = 0.0
        elif p2 < p.d_c:
            eps = p.k_1c * (p2 - p.d_min) ** 2
        else:
            eps = p.k_2c * math.log(p.k_3c * (p2 - p.d_c) + 1) + p.k_1c * (p.d_c - p.d_min) ** 2
        if d > 0:
            total += eps * np.asarray(v) / d
    return total / len(rel) if len(rel) else total


def ref_separation(rel, p):
    total = np.zeros(3)
    for v in rel:
        d = math.sqrt(sum(c * c for c in v))
        p2 = d - p.l if d > p.l + p.l_min else p.l_min
        c = p.k_1s * (p.d_s - p.d_max) ** 2 - p.k_2s * (
            math.sqrt(p.d_s) / p.d_s - math.sqrt(p.d_max) / p.d_max)
        if p2 > p.d_max:
            eps = 0.0
        elif p2 > p.d_s:
            eps = p.k_1s * (p2 - p.d_max) ** 2
        else:
            eps = p.k_2s * (math.sqrt(p2) / p2 - math.sqrt(p.d_max) / p.d_max) + c
        if d > 0:
            total -= eps * np.asarray(v) / d
    return total


def ref_obstacle(rel, vel, p):
    total = np.zeros(3)
    for v in rel:
        d = math.sqrt(sum(c * c for c in v))
        p_o2 = d - p.r_o if d > p.r_o + p.l_min else p.l_min
        inv = math.sqrt(p_o2) / p_o2 - math.sqrt(p.d_o_max) / p.d_o_max
        e1 = p.k_o1 * inv if p_o2 < p.d_o_max else 0.0
        e2 = p.k_o2 * inv if p_o2 < p.d_o_max else 0.0
        if d == 0:
            continue  # a coincident point has no direction
        u = np.asarray(v) / d
        P = np.eye(3) - np.outer(u, u)  # (2.20)
        vp = P @ vel
        n_vp = np.linalg.norm(vp)
        total += -e1 * u + (e2 * vp / n_vp if n_vp > 1e-9 * np.linalg.norm(vel) else 0.0)
    return total / len(rel) if len(rel) else total


def ref_escape(rel, p):
    total = np.zeros(3)
    for v in rel:
        d = math.sqrt(sum(c * c for c in v))
        p2 = d - p.l if d > p.l + p.l_min else p.l_min
        eps = p.k_e * (math.sqrt(p2) / p2 - math.sqrt(p.d_e2) / p.d_e2) if p2 < p.d_e2 else 0.0
        if d > 0:
            total -= eps * np.asarray(v) / d
    return total / len(rel) if len(rel) else total


def ref_following(vel, p):
    total = np.zeros(3)
    for v in vel:
        s = math.sqrt(sum(c * c for c in v))
        if s > 0:
            total += p.k_f * math.log(p.k_v * s + p.d_f) * np.asarray(v) / s
    return total / len(vel) if len(vel) else total


# --- hand-computed values, one per branch ---------------------------------------------

@pytest.mark.parametrize(
    ("distance", "eps"),
    [
        (3.0, 0.0),  # p2 = 2 < d_min
        (5.0, 0.0),  # p2 = d_min: boundary, both first branches give 0
        (6.0, 0.1),  # p2 = 5: 0.1 (5 - 4)^2
        (7.0, 0.4),  # p2 = d_C: quadratic branch meets the log branch at c = 0.4
        (10.0, math.log(4.0) + 0.4),  # p2 = 9: log(9 - 6 + 1) + c
    ],
)
def test_cohesion_branches(distance, eps):
    np.testing.assert_allclose(forces.cohesion([distance * X], COH), eps * X, atol=1e-12)


def test_cohesion_is_a_mean():
    f = forces.cohesion([[6.0, 0, 0], [0, 10.0, 0]], COH)
    np.testing.assert_allclose(f, [0.05, (math.log(4.0) + 0.4) / 2, 0.0], atol=1e-12)


C_SEP = 0.075 * 4 - 1.45 * (1 / math.sqrt(2) - 0.5)  # (2.13)


@pytest.mark.parametrize(
    ("distance", "eps"),
    [
        (6.0, 0.0),  # p2 = 5 > d_max
        (5.0, 0.0),  # p2 = d_max
        (4.0, 0.075),  # p2 = 3: 0.075 (3 - 4)^2
        (3.0, 0.075 * 4),  # p2 = d_S: both branches give 0.3
        (2.0, 1.45 * (1.0 - 0.5) + C_SEP),  # p2 = 1 < d_S
        (0.5, 1.45 * (100.0 - 0.5) + C_SEP),  # ||p|| < l: p2 = l_min (2.12)
    ],
)
def test_separation_branches(distance, eps):
    np.testing.assert_allclose(forces.separation([distance * X], SEP), -eps * X, rtol=1e-12,
                               atol=1e-12)


def test_separation_is_a_sum():
    np.testing.assert_allclose(forces.separation([4 * X, 4 * X], SEP), -0.15 * X, atol=1e-12)


def test_mean_separation_divides_by_the_neighbours_that_repel():
    # Two at 4 m (shifted distance 3 m: epsilon 0.075) and one beyond d_max that does not repel.
    pts = [4 * X, 4 * X, 9 * X]
    np.testing.assert_allclose(forces.separation(pts, SEP, mean=True), -0.075 * X, atol=1e-12)
    np.testing.assert_allclose(forces.separation([9 * X], SEP, mean=True), 0.0, atol=1e-12)


def test_topological_neighbourhood_keeps_the_k_nearest_within_r_b():
    rel = np.array([[3.0, 0, 0], [1.0, 0, 0], [12.0, 0, 0], [2.0, 0, 0], [0, 5.0, 0]])
    assert forces.neighbourhood(rel, 10.0).tolist() == [True, True, False, True, True]
    assert forces.neighbourhood(rel, 10.0, k=2).tolist() == [False, True, False, True, False]
    assert forces.neighbourhood(rel, 2.5, k=3).tolist() == [False, True, False, True, False]  # r_B first


def test_alignment():
    f = forces.alignment([[1.0, 0, 0], [0, 2.0, 0]], 0.1)
    np.testing.assert_allclose(f, [0.05, 0.1, 0.0])


EPS_OBS = 4 * (1 / math.sqrt(1.5) - 1 / math.sqrt(6.0))


@pytest.mark.parametrize(
    ("point", "velocity", "expected"),
    [
        ([3.0, 0, 0], [1.0, 1.0, 0], [-EPS_OBS, EPS_OBS, 0]),  # repulsive + orthogonal
        ([3.0, 0, 0], [2.0, 0, 0], [-EPS_OBS, 0, 0]),  # v parallel to p_O: v^P = 0
        ([3.0, 0, 0], [0, 0, 0], [-EPS_OBS, 0, 0]),  # hovering
        ([10.0, 0, 0], [0, 1.0, 0], [0, 0, 0]),  # p_O2 = 8.5 > d_O,max
        ([1.0, 0, 0], [0, 1.0, 0], [-4 * (100 - 1 / math.sqrt(6)), 4 * (100 - 1 / math.sqrt(6)), 0]),
    ],
)
def test_obstacle_branches(point, velocity, expected):
    np.testing.assert_allclose(forces.obstacle([point], velocity, OBS), expected, rtol=1e-12,
                               atol=1e-12)


@pytest.mark.parametrize(
    ("distance", "eps"),
    [(5.0, 7 * (0.5 - 1 / math.sqrt(15))), (16.0, 0.0), (20.0, 0.0),
     (0.5, 7 * (100 - 1 / math.sqrt(15)))],
)
def test_escape_branches(distance, eps):
    np.testing.assert_allclose(forces.escape([distance * X], ESC), -eps * X, rtol=1e-12, atol=1e-12)


def test_following():
    np.testing.assert_allclose(forces.following([[2.0, 0, 0]], FOL), [3 * math.log(3), 0, 0])
    np.testing.assert_allclose(forces.following([[2.0, 0, 0], [0, 0, 0]], FOL),
                               [1.5 * math.log(3), 0, 0])


# --- degenerate inputs ------------------------------------------------------------------

EMPTY = np.zeros((0, 3))


@pytest.mark.parametrize(
    "call",
    [
        lambda a: forces.cohesion(a, COH),
        lambda a: forces.separation(a, SEP),
        lambda a: forces.alignment(a, 0.1),
        lambda a: forces.obstacle(a, [1.0, 0, 0], OBS),
        lambda a: forces.escape(a, ESC),
        lambda a: forces.following(a, FOL),
    ],
)
def test_empty_and_coincident_give_finite_forces(call):
    np.testing.assert_array_equal(call(EMPTY), np.zeros(3))
    np.testing.assert_array_equal(call(np.zeros((2, 3))), np.zeros(3))
    near = np.array([[1e-9, 0.0, 0.0]])
    assert np.all(np.isfinite(call(near)))


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        forces.cohesion(np.zeros((3, 2)), COH)


def test_neighbourhood_radius():
    mask = forces.neighbourhood([[1, 0, 0], [0, 9.99, 0], [10, 0, 0], [0, 0, 12]], 10.0)
    np.testing.assert_array_equal(mask, [True, True, False, False])


# --- vectorised against the loop on random inputs ---------------------------------------

points = arrays(np.float64, st.tuples(st.integers(0, 12), st.just(3)),
                elements=st.floats(-20, 20, allow_nan=False))
velocity = arrays(np.float64, (3,), elements=st.floats(-5, 5, allow_nan=False))


@settings(max_examples=150, deadline=None, derandomize=True)
@given(points, velocity)
def test_vectorised_forces_match_the_loop(rel, vel):
    np.testing.assert_allclose(forces.cohesion(rel, COH), ref_cohesion(rel, COH), atol=1e-9)
    np.testing.assert_allclose(forces.separation(rel, SEP), ref_separation(rel, SEP), atol=1e-9)
    np.testing.assert_allclose(forces.obstacle(rel, vel, OBS), ref_obstacle(rel, vel, OBS),
                               atol=1e-9)
    np.testing.assert_allclose(forces.escape(rel, ESC), ref_escape(rel, ESC), atol=1e-9)
    np.testing.assert_allclose(forces.following(rel, FOL), ref_following(rel, FOL), atol=1e-9)
    expected_alignment = 0.1 * rel.mean(axis=0) if len(rel) else np.zeros(3)
    np.testing.assert_allclose(forces.alignment(rel, 0.1), expected_alignment, atol=1e-12)


def test_braking_curve_branches():
    from controller.forces import braking_curve

    a, p = 1.0, 2.0  # linear up to a/p = 0.5 m/s, i.e. 0.25 m; then sqrt(2 a r - a^2/p^2)
    np.testing.assert_allclose(braking_curve([-1.0, 0.0, 0.1, 0.25, 2.0], a, p),
                               [0.0, 0.0, 0.2, 0.5, np.sqrt(4.0 - 0.25)])
    r = np.linspace(0.0, 10.0, 1001)
    assert np.all(np.diff(braking_curve(r, a, p)) >= 0)  # monotone and continuous at a/p^2
    assert abs(braking_curve(0.25 + 1e-9, a, p) - 0.5) < 1e-6


def test_level_flight_cancels_the_vertical_terms_but_the_obstacles():
    from controller.params import LevelParams

    p = LevelParams(k_z=1.5, c_z=2.0)
    total = np.array([[1.0, -2.0, 3.0], [0.5, 0.0, -4.0]])
    obstacle = np.array([[0.0, 0.0, 1.0], [0.2, 0.0, 0.0]])  # part of total: the ground pushes up
    z, z_ref, v_z = np.array([9.0, 10.0]), np.array([10.0, 10.0]), np.array([0.5, -1.0])
    term = forces.level(total, obstacle, z, z_ref, v_z, p)
    np.testing.assert_allclose(term[:, :2], 0.0)  # the horizontal plane keeps its forces
    vertical = (total + term)[:, 2]
    np.testing.assert_allclose(vertical, obstacle[:, 2] + 1.5 * (z_ref - z) - 2.0 * v_z)  # hold + obstacle
    with pytest.raises(ValueError, match="k_z"):
        LevelParams(k_z=0.0)


def test_the_escape_gain_floor_holds_within_d_e2_only():
    floor = EscapeForceParams(k_e=7.0, d_e2=15.0, min_gain=1.0)  # beyond the thesis (min_gain)
    d = np.array([2.0, 6.0, 12.0, 15.5, 16.0, 30.0])  # (4.3): p2 = d - 1, so 15.5 is inside d_E2
    thesis, floored = forces.escape_gain(d, ESC), forces.escape_gain(d, floor)
    np.testing.assert_allclose(floored[:2], thesis[:2])  # (4.2) is stronger there
    assert thesis[2] < 1.0 and floored[2] == 1.0 and floored[3] == 1.0
    np.testing.assert_array_equal(floored[4:], 0.0)  # p2 >= d_E2: no force, as (4.2)
    with pytest.raises(ValueError, match="min_gain"):
        EscapeForceParams(k_e=7.0, d_e2=15.0, min_gain=0.0)


def test_the_obstacle_force_yields_to_a_neighbour_closed_on_too_fast():
    """BrakingParams.obstacle_yield: a MAV flying away from a tree behind it (velocity along
    F_O) towards a neighbour 2.2 m ahead that it closes on at 2.7 m/s (the braking curve allows
    sqrt(2 (2.2 - 1) - 1/4) = 1.47 m/s) loses F_O's part towards that neighbour and keeps the
    part across; flying towards the tree, or with the neighbour not closed on, it keeps all."""
    from controller.params import BrakingParams

    p = BrakingParams()
    f_o = np.array([80.0, 80.0, 0.0])  # the tree pushes to +x+y
    rel_pos = np.array([[0.0, 2.2, 0.0]])  # the neighbour ahead, +y
    rel_vel = np.array([[0.0, -2.7, 0.0]])  # closing on it at 2.7 m/s
    away = np.array([-0.6, 1.85, 0.0])  # v . F_O > 0: moving away from the tree already
    np.testing.assert_allclose(forces.yield_obstacle(f_o, away, rel_pos, rel_vel, p), [80.0, 0.0, 0.0])
    towards = np.array([-1.0, -0.5, 0.0])  # v . F_O < 0: the obstacle keeps its priority
    np.testing.assert_allclose(forces.yield_obstacle(f_o, towards, rel_pos, rel_vel, p), f_o)
    slow = np.array([[0.0, -1.0, 0.0]])  # 1 m/s: within the curve
    np.testing.assert_allclose(forces.yield_obstacle(f_o, away, rel_pos, slow, p), f_o)
    behind = np.array([[0.0, -2.2, 0.0]])  # F_O pushes away from a neighbour: nothing to remove
    np.testing.assert_allclose(forces.yield_obstacle(f_o, away, behind, -rel_vel, p), f_o)
    # Two neighbours closed on: no part towards the nearest is left
    two = forces.yield_obstacle(f_o, away, np.array([[0.0, 2.2, 0.0], [2.0, 2.0, 0.0]]),
                                np.array([[0.0, -2.7, 0.0], [-2.5, -2.5, 0.0]]), p)
    assert two @ np.array([1.0, 1.0, 0.0]) / np.sqrt(2) <= 1e-9 and two[1] <= 1e-9
    with pytest.raises(ValueError, match="obstacle_yield"):
        BrakingParams(obstacle_yield="yes")


@settings(max_examples=100, deadline=None, derandomize=True)
@given(arrays(np.float64, (3, 4, 3), elements=st.floats(-4, 4)),
       arrays(np.float64, (3, 4, 3), elements=st.floats(-3, 3)),
       arrays(np.float64, (3, 3), elements=st.floats(-60, 60)),
       arrays(np.float64, (3, 3), elements=st.floats(-2, 2)), st.integers(0, 4))
def test_the_batched_obstacle_yield_matches_the_per_agent_one(rel, rel_vel, f_o, vel, k):
    from controller.params import BrakingParams

    p = BrakingParams()
    rel = rel[:, :k]
    rel_vel = rel_vel[:, :k]
    dist = np.linalg.norm(rel, axis=2)
    keep = dist > 1e-6
    unit = np.where(keep[..., None], rel / np.where(keep, dist, 1.0)[..., None], 0.0)
    excess = forces.excess_batch(dist, unit, keep, rel_vel, p)
    batch = forces.obstacle_yield(f_o, vel, dist, unit, excess)
    for b in range(3):
        one = forces.yield_obstacle(f_o[b], vel[b], rel[b][keep[b]], rel_vel[b][keep[b]], p)
        np.testing.assert_allclose(batch[b], one, atol=1e-9)
