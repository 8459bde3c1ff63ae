"""Presets hold the thesis tables; validation names the offending field."""

from __future__ import annotations

import dataclasses

import pytest

from controller.params import CohesionParams, PassiveTrigger, SeparationParams, SwarmParams


def test_every_thesis_table_has_a_preset():
    assert set(SwarmParams.presets()) >= {
        "thesis-2.1-2.2", "thesis-4.1-4.2", "matlab-50", "gazebo-6-states", "gazebo-4-uvdar",
        "boids-states", "boids-uvdar", "obstacles-6-states", "obstacles-4-uvdar",
        "experiment-comm", "experiment-nocomm",
    }


@pytest.mark.parametrize(
    ("name", "path", "value"),
    [
        ("gazebo-4-uvdar", "r_b", 10.0),  # Table B.3
        ("gazebo-4-uvdar", "passive.cohesion.d_min", 3.5),  # Table 4.1
        ("gazebo-4-uvdar", "passive.cohesion.k_2c", 1.5),
        ("gazebo-4-uvdar", "passive.separation.k_2s", 1.95),  # Table 4.2
        ("gazebo-4-uvdar", "escape.k_e", 5.0),
        ("gazebo-4-uvdar", "escape.t_nd", 2.0),
        ("gazebo-4-uvdar", "following.k_f", 0.1),
        ("gazebo-6-states", "escape.delta_th", 0.75),  # Table B.2
        ("gazebo-6-states", "passive.cohesion.k_2c", 0.42),
        ("gazebo-6-states", "following.k_f", 3.0),
        ("matlab-50", "r_b", 15.0),  # Table B.1
        ("matlab-50", "escape.d_e2", 10.0),
        ("boids-states", "obstacle.r_o", 1.6),  # Table B.4
        ("boids-uvdar", "obstacle.k_o1", 3.0),  # Table B.5
        ("obstacles-6-states", "obstacle.k_o2", 6.0),  # Table B.6
        ("obstacles-4-uvdar", "obstacle.r_o", 1.6),  # Table B.7
        ("experiment-nocomm", "escape.d_e1", 9.5),  # Table C.2
        ("experiment-nocomm", "escape.d_e2", 12.0),
        ("experiment-nocomm", "escape.t_esc", 25.0),
        ("experiment-comm", "escape.k_e", 7.0),  # Table C.1
        ("thesis-2.1-2.2", "normal.separation.k_1s", 0.075),  # Table 2.2
        ("thesis-2.1-2.2", "normal.cohesion.k_1c", 0.1),  # Table 2.1
    ],
)
def test_preset_values(name, path, value):
    obj = SwarmParams.preset(name)
    for part in path.split("."):
        obj = getattr(obj, part)
    assert obj == value


def test_uvdar_presets_use_the_led_code_and_boids_have_no_escape():
    assert SwarmParams.preset("gazebo-4-uvdar").escape.passive_trigger is PassiveTrigger.LED_CODE
    assert SwarmParams.preset("gazebo-6-states").escape.passive_trigger is PassiveTrigger.VELOCITY
    assert not SwarmParams.preset("boids-uvdar").has_escape
    assert SwarmParams.preset("experiment-comm").obstacle is None


@pytest.mark.parametrize("name", SwarmParams.presets())
def test_dict_round_trip(name):
    p = SwarmParams.preset(name)
    assert SwarmParams.from_dict(p.to_dict()) == p


def test_override_on_a_base():
    base = SwarmParams.preset("gazebo-4-uvdar")
    p = SwarmParams.from_dict({"escape": {"k_e": 6.0}, "r_b": 12.0}, base=base)
    assert p.escape.k_e == 6.0 and p.r_b == 12.0 and p.escape.d_e2 == base.escape.d_e2


def test_unknown_key_is_named():
    with pytest.raises(ValueError, match="'escape.k_x'"):
        SwarmParams.from_dict({"escape": {"k_x": 1.0}}, base=SwarmParams.preset("gazebo-4-uvdar"))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: CohesionParams(d_min=-1.0, d_c=6, k_1c=0.1, k_2c=1), "CohesionParams.d_min"),
        (lambda: CohesionParams(d_min=4, d_c=6, k_1c=0.0, k_2c=1), "CohesionParams.k_1c"),
        (lambda: SeparationParams(d_max=2, d_s=4, k_1s=0.1, k_2s=1), "d_s"),
        (lambda: dataclasses.replace(SwarmParams.preset("matlab-50"), r_b=0.0), "r_b"),
    ],
)
def test_non_positive_values_are_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown parameter preset 'nope'"):
        SwarmParams.preset("nope")


THESIS_PRESETS = ["thesis-2.1-2.2", "thesis-4.1-4.2", "matlab-50", "gazebo-6-states", "gazebo-4-uvdar",
                  "boids-states", "boids-uvdar", "obstacles-6-states", "obstacles-4-uvdar",
                  "experiment-comm", "experiment-nocomm"]


@pytest.mark.parametrize("name", THESIS_PRESETS)
def test_thesis_presets_keep_the_thesis_neighbourhood(name):
    """Every neighbour within r_B, Separation summed (section 2.1, (2.10)): beyond-the-thesis
    terms are in the tuned presets only."""
    p = SwarmParams.preset(name)
    assert p.neighbourhood is None and p.braking is None and p.level is None


def test_tuned_presets_add_what_large_swarms_need():
    for name in ("matlab-50-tuned", "swarm-states", "swarm-uvdar", "swarm-uvdar-level"):
        p = SwarmParams.preset(name)
        assert p.neighbourhood is not None and p.neighbourhood.k >= 4 and p.braking is not None
    assert SwarmParams.from_dict({"neighbourhood": {"k": 5}}, base=SwarmParams.preset("matlab-50")) \
        .neighbourhood.k == 5
    with pytest.raises(ValueError, match="NeighbourhoodParams.k"):
        SwarmParams.from_dict({"neighbourhood": {"k": 0}})
