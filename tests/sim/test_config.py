"""Parameter YAML files."""

from __future__ import annotations

import pytest

from controller.params import SwarmParams
from sim.config import load_swarm_params, save_swarm_params


@pytest.mark.parametrize("name", SwarmParams.presets())
def test_yaml_round_trip(tmp_path, name):
    path = tmp_path / "p.yaml"
    save_swarm_params(SwarmParams.preset(name), path)
    assert load_swarm_params(path) == SwarmParams.preset(name)


def test_preset_with_overrides(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("preset: gazebo-4-uvdar\nescape: {k_e: 6.0}\nr_b: 12.0\n")
    p = load_swarm_params(path)
    assert p.escape.k_e == 6.0 and p.r_b == 12.0 and p.passive.cohesion.d_min == 3.5


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("preset: gazebo-4-uvdar\nescape: {kk: 1}\n", "unknown parameter key 'escape.kk'"),
        ("preset: gazebo-4-uvdar\nnormal: {cohesion: {d_min: -4}}\n", "CohesionParams.d_min"),
        ("preset: nope\n", "unknown parameter preset 'nope'"),
        ("- 1\n", "must be a mapping"),
    ],
)
def test_bad_files(tmp_path, text, match):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        load_swarm_params(path)
    assert str(path) in str(info.value)
