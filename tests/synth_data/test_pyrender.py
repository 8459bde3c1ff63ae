"""The pyrender (EGL) renderer against the analytic one: same LEDs, same places, same occlusion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from synth_data import scene as sc
from synth_data.analytic import AnalyticRenderer
from synth_data.pyrender_renderer import PyrenderRenderer
from synth_data.scenario import load_scenario
from tests.synth_data.helpers import QUIET, blob_centroids, simple_scene

pytestmark = pytest.mark.slow


def lit_times(scenario, cam, n):
    """``n`` frame times, spread over the run, at which some LED is lit and visible."""
    renderer = AnalyticRenderer(scenario.scene, cam, scenario.sensor)
    times = scenario.frame_times
    lit = []
    for t in times[::7]:
        truth = renderer.render(t).truth
        if np.any(truth.on & truth.visible):
            lit.append(t)
    return lit[:: max(1, len(lit) // n)][:n]


def matched_gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances between mutually nearest blob centroids of two frames."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0)
    gap = np.linalg.norm(a[:, None] - b[None], axis=2)
    ia, ib = gap.argmin(axis=1), gap.argmin(axis=0)
    mutual = ib[ia] == np.arange(len(a))
    return gap[np.arange(len(a))[mutual], ia[mutual]]


@pytest.mark.parametrize("name", ["hover-3", "forest-pass"])
def test_led_blobs_agree_within_half_a_pixel(name):
    """Blobs pair up one to one and sit within 0.5 px of each other. Where a tree's edge
    hides part of the stand-in sphere, pyrender's LED moves to the visible part's centroid
    and can merge with a neighbour: such blobs may go unpaired (at most 1 in 10)."""
    scenario = load_scenario(name)
    scene = dataclasses.replace(scenario.scene, distractors=sc.Distractors())  # LEDs only
    sensor = dataclasses.replace(scenario.sensor, subsamples=1)  # pyrender has no motion blur
    gaps, blobs = [], 0
    for cam in scene.rig:
        fast = AnalyticRenderer(scene, cam, sensor, seed=1)
        exact = PyrenderRenderer(scene, cam, sensor, seed=1)
        for t in lit_times(dataclasses.replace(scenario, scene=scene), cam, 5):
            a, p = fast.render(t), exact.render(t)
            np.testing.assert_array_equal(a.truth.visible, p.truth.visible)
            ca, _, _ = blob_centroids(a.image, 40)
            cp, _, _ = blob_centroids(p.image, 40)
            gaps.append(matched_gaps(ca, cp))
            blobs += max(len(ca), len(cp))
    gaps = np.concatenate(gaps)
    assert blobs >= 10 and len(gaps) >= 0.9 * blobs
    assert gaps.max() < 0.5


def test_tree_hides_the_led_in_both():
    scene = simple_scene([((0.0, 5.0, 3.0), -np.pi / 2)],
                         obstacles=sc.Obstacles(cylinders=[[0.0, 2.5, 0.3, 0.0, 10.0]]))
    frame = PyrenderRenderer(scene, scene.rig["left"], QUIET).render(0.0)
    assert not frame.truth.visible[0]
    clear = simple_scene([((0.0, 5.0, 3.0), -np.pi / 2)])
    frame = PyrenderRenderer(clear, clear.rig["left"], QUIET).render(0.0)
    assert frame.truth.visible[0] and frame.image.max() > 200


def test_trees_are_dark_against_the_uv_sky():
    scene = simple_scene([((0.0, 5.0, 3.0), np.pi / 2)],
                         obstacles=sc.Obstacles(cylinders=[[0.0, 3.0, 0.5, 0.0, 10.0]]))
    sensor = dataclasses.replace(QUIET, sky_level=40.0, ground_level=5.0)
    img = PyrenderRenderer(scene, scene.rig["left"], sensor).render(0.0).image.astype(float)
    centre_col = int(round(scene.rig["left"].model.yc))
    assert img[60, centre_col] < img[60, 40] - 10  # the trunk covers the optical axis column
