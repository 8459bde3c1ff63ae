"""Every Renderer implementation honours the contract: frames of the camera's size, one
truth row per LED, deterministic per seed."""

from __future__ import annotations

import numpy as np
import pytest

import synth_data.pyrender_renderer  # noqa: F401  (registers the subclass)
from synth_data.analytic import AnalyticRenderer
from synth_data.core import Frame
from synth_data.scenario import load_scenario


def implementations():
    found, todo = [], [AnalyticRenderer]
    while todo:
        cls = todo.pop()
        found.append(cls)
        todo.extend(cls.__subclasses__())
    return found


@pytest.mark.parametrize("cls", implementations(), ids=lambda c: c.__name__)
def test_renderer_contract(cls):
    scenario = load_scenario("hover-3")
    cam = scenario.scene.rig["left"]
    frames = [cls(scenario.scene, cam, scenario.sensor, seed=5).render(0.25) for _ in range(2)]
    for f in frames:
        assert isinstance(f, Frame) and f.camera == "left" and f.t == 0.25
        assert f.image.shape == (cam.model.height, cam.model.width) and f.image.dtype == np.uint8
        assert len(f.truth) == scenario.scene.n_leds
    np.testing.assert_array_equal(frames[0].image, frames[1].image)
    assert len(implementations()) >= 2
