"""The analytic UV renderer: LED positions against truth, photometry, blinking, occlusion,
determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from synth_data import analytic, psf
from synth_data import scene as sc
from synth_data.analytic import AnalyticRenderer, SensorParams
from synth_data.scenario import load_scenario
from tests.synth_data.helpers import (
    QUIET,
    blob_centroids,
    led_errors,
    merged_offsets,
    simple_scene,
)
from uvdar.markers import CodeSet


@pytest.fixture(scope="module")
def hover3():
    return load_scenario("hover-3")


@pytest.mark.slow
def test_hover3_lit_visible_leds_within_075_px(hover3):
    """Every lit, visible LED of hover-3 (all 10 s, both cameras) is drawn within 0.75 px
    of its truth pixel. LEDs whose images overlap (arm ends a few px apart at range) are
    checked through their merged blob, whose centroid must lie in their hull."""
    errors, missing, merged, lit, crowded = [], [], [], 0, 0
    for cam in hover3.scene.rig:
        renderer = AnalyticRenderer(hover3.scene, cam, hover3.sensor, seed=0)
        times = hover3.frame_times
        for start in range(0, len(times), 120):
            for frame in renderer.render_batch(times[start:start + 120]):
                e, n, c, m = led_errors(frame)
                errors.append(e)
                missing.append(m)
                merged.append(merged_offsets(frame))
                lit, crowded = lit + n, crowded + c
    errors, missing, merged = map(np.concatenate, (errors, missing, merged))
    assert lit > 3000
    assert len(errors) > 0.6 * lit  # isolated LEDs, each compared on its own
    assert len(missing) == 0  # every isolated lit LED clears the threshold
    assert errors.max() < 0.75, f"worst {errors.max():.3f} px, mean {errors.mean():.3f} px"
    assert len(merged) > 100 and merged.max() < 0.75


def test_frames_are_8bit_mono_at_camera_resolution(hover3):
    frame = AnalyticRenderer(hover3.scene, hover3.scene.rig.cameras[0], hover3.sensor).render(1.0)
    assert frame.image.shape == (480, 752) and frame.image.dtype == np.uint8
    assert len(frame.truth) == 24


def test_same_seed_same_frames_bit_for_bit(hover3):
    cam = hover3.scene.rig.cameras[0]
    times = np.arange(10) / 60.0
    a = [f.image for f in AnalyticRenderer(hover3.scene, cam, hover3.sensor, seed=7).render_batch(times)]
    b = [f.image for f in AnalyticRenderer(hover3.scene, cam, hover3.sensor, seed=7).render_batch(times)]
    c = [f.image for f in AnalyticRenderer(hover3.scene, cam, hover3.sensor, seed=8).render_batch(times)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


def test_batch_equals_single_frames_geometry(hover3):
    cam = hover3.scene.rig.cameras[1]
    r = AnalyticRenderer(hover3.scene, cam, hover3.sensor)
    batch = r.render_batch([0.5, 2.0])
    single = r.render(2.0)
    np.testing.assert_array_equal(batch[1].truth.uv, single.truth.uv)
    np.testing.assert_array_equal(batch[1].truth.visible, single.truth.visible)


def total_signal(scene: sc.Scene, sensor: SensorParams = QUIET) -> float:
    frame = AnalyticRenderer(scene, scene.rig["left"], sensor).render(0.0)
    return float(frame.image.astype(np.float64).sum())


def test_inverse_square_and_emission_cone():
    dim = dataclasses.replace(QUIET, led_flux=8000.0)  # peaks stay under saturation
    near = total_signal(simple_scene([((0.0, 4.0, 3.0), -np.pi / 2)]), dim)
    far = total_signal(simple_scene([((0.0, 8.0, 3.0), -np.pi / 2)]), dim)
    # camera at y = 0.1 m, LED at 0.15 m before the centre: 3.75 m and 7.75 m
    assert far / near == pytest.approx((3.75 / 7.75) ** 2, rel=0.03)  # 1/d^2
    tilted = total_signal(simple_scene([((0.0, 4.0, 3.0), -np.pi / 2 + np.pi / 3)]), dim)
    assert tilted / near == pytest.approx(0.5, rel=0.03)  # cos 60 deg, exponent 1
    away = total_signal(simple_scene([((0.0, 4.0, 3.0), np.pi / 2)]), dim)
    assert away == 0.0


def test_led_off_draws_nothing_and_blinks_follow_the_code():
    blink = CodeSet(bits=(np.array([1, 0], bool), np.ones(2, bool), np.zeros(2, bool)), bit_rate=60.0)
    scene = simple_scene([((0.0, 5.0, 3.0), -np.pi / 2)], codes=blink)
    r = AnalyticRenderer(scene, scene.rig["left"], QUIET)
    lit, dark = r.render(0.5 / 60), r.render(1.5 / 60)
    assert lit.truth.on[0] and not dark.truth.on[0]
    assert lit.image.max() > 200 and dark.image.max() == 0


def test_clock_offset_shifts_the_code():
    blink = CodeSet(bits=(np.array([1, 0], bool), np.ones(2, bool), np.zeros(2, bool)), bit_rate=60.0)
    scene = simple_scene([((0.0, 5.0, 3.0), -np.pi / 2)], codes=blink)
    shifted = dataclasses.replace(scene, targets=(dataclasses.replace(scene.targets[0],
                                                                      clock_offset=1 / 60),))
    r = AnalyticRenderer(shifted, shifted.rig["left"], QUIET)
    assert not r.render(0.5 / 60).truth.on[0]


@pytest.mark.parametrize(
    "obstacles",
    [
        sc.Obstacles(cylinders=[[0.0, 2.5, 0.3, 0.0, 10.0]]),  # a tree between
        sc.Obstacles(boxes=[[-1.0, 2.0, 0.0, 1.0, 3.0, 5.0]]),  # a house between
    ],
    ids=["cylinder", "box"],
)
def test_obstacles_occlude(obstacles):
    scene = simple_scene([((0.0, 5.0, 3.0), -np.pi / 2)], obstacles=obstacles)
    frame = AnalyticRenderer(scene, scene.rig["left"], QUIET).render(0.0)
    assert not frame.truth.visible[0] and frame.image.max() == 0
    assert np.isfinite(frame.truth.uv[0]).all()  # it would image there


def test_another_mav_occludes():
    scene = simple_scene([((0.0, 8.0, 3.0), -np.pi / 2), ((0.0, 4.0, 3.0), np.pi / 2)],
                         hub_radius=0.15)
    frame = AnalyticRenderer(scene, scene.rig["left"], QUIET).render(0.0)
    assert not frame.truth.visible[0]  # behind target 1's hub


def test_motion_blur_streaks_along_the_motion():
    sensor = dataclasses.replace(QUIET, exposure=0.02, subsamples=8, led_flux=3000.0)
    moving = sc.Scene(
        observer=sc.Static((0.0, 0.0, 3.0)), rig=simple_scene([((0, 4, 3), 0)]).rig,
        targets=(sc.Target(0, sc.Linear((0.0, 4.0, 3.0), (10.0, 0.0, 0.0)),
                           simple_scene([((0, 4, 3), -np.pi / 2)]).targets[0].layout),),
        codebook=simple_scene([((0, 4, 3), 0)]).codebook)
    frame = AnalyticRenderer(moving, moving.rig["left"], sensor).render(0.0)
    rows, cols = np.nonzero(frame.image > 5)
    assert np.ptp(cols) > 3 * max(np.ptp(rows), 1)  # horizontal streak for motion along x
    cent, _, _ = blob_centroids(frame.image, 5)
    assert np.linalg.norm(cent[0] - frame.truth.uv[0]) < 0.75


def test_background_sky_brighter_than_ground_and_noise():
    scene = simple_scene([((0.0, 5.0, 3.0), np.pi / 2)])  # LED faces away: background only
    frame = AnalyticRenderer(scene, scene.rig["left"], SensorParams()).render(0.0)
    img = frame.image.astype(float)
    assert img[40:80].mean() > img[400:440].mean() + 4  # sky rows above ground rows
    assert img[40:80, 300:400].std() > 1.5  # read and shot noise


def test_sun_is_a_large_saturated_disc():
    scene = dataclasses.replace(simple_scene([((0.0, 5.0, 3.0), np.pi / 2)]),
                                distractors=sc.Distractors(sun_direction=np.array([0.0, 0.9, 0.43])))
    img = AnalyticRenderer(scene, scene.rig["left"], SensorParams()).render(0.0).image
    assert (img == 255).sum() > 200


def test_bad_sensor_values():
    with pytest.raises(ValueError, match="exposure"):
        SensorParams(exposure=-1e-3)


def _bright_background(renderer):
    """A sky gradient from 0 to 400 DN (its fixed-point noise wraps in int16 at the top)."""
    h, w = renderer.height, renderer.width
    renderer.set_background(np.repeat(np.linspace(0.0, 400.0, h, dtype=np.float32)[:, None], w, axis=1))
    renderer._background = lambda up, key=None: None  # keep it for every pose


@pytest.mark.parametrize("case", ["leds", "glints", "bright-background", "sun"])
def test_sparse_frames_hold_the_pixels_of_the_dense_render(hover3, case):
    scene = hover3.scene
    if case == "glints":
        glints = np.array([[3.0, 2.0, 1.5, 4e3], [-2.0, 5.0, 2.0, 2e4]])
        scene = dataclasses.replace(scene, distractors=sc.Distractors(glints=glints))
    if case == "sun":
        sun = sc.Distractors(sun_direction=np.array([0.0, 0.9, 0.43]))
        scene = dataclasses.replace(scene, distractors=sun)
    times = np.arange(8) / 60.0 + 0.5
    for cam in scene.rig.cameras:
        dense, sparse = (AnalyticRenderer(scene, cam, hover3.sensor, seed=11) for _ in range(2))
        if case == "bright-background":
            _bright_background(dense)
            _bright_background(sparse)
        blocks = []
        for d, s in zip(dense.render_batch(times), sparse.render_batch(times, sparse=True)):
            np.testing.assert_array_equal(s.image.dense(), d.image)
            assert s.t == d.t and np.array_equal(s.truth.uv, d.truth.uv, equal_nan=True)
            vs, us, inside = s.image.block_pixels()
            np.testing.assert_array_equal(s.image.pixels[inside], d.image[vs[inside], us[inside]])
            blocks.append(len(s.image.rows) / (s.image.grid[0] * s.image.grid[1]))
            if case == "bright-background":
                assert s.image.base_peak == 255  # the wrapping sum bounds nothing
        if case == "sun":
            assert min(blocks) == 1.0  # drawn dense, handed over whole
        else:
            assert 0 < max(blocks) < 0.05  # only where light was drawn


def _swarm_scene(within: bool = False) -> sc.Scene:
    """Four-LED MAVs from 1.2 m to 45 m off the observer, one crossing fast (motion blur),
    blinking; with ``within``, the targets' LEDs placed by a scene that also holds the
    observer (``Scene.within``)."""
    rng = np.random.default_rng(3)
    base = load_scenario("hover-3").scene
    layout = base.targets[0].layout
    book = base.codebook
    ranges = np.concatenate([[1.2, 2.0], rng.uniform(3.0, 45.0, 14)])
    angle = rng.uniform(-np.pi, np.pi, len(ranges))
    tracks = [sc.Static((r * np.cos(a), r * np.sin(a), 3.0 + rng.uniform(-1, 1)), yaw=rng.uniform(-3, 3))
              for r, a in zip(ranges, angle)]
    tracks.append(sc.Linear((-3.0, 3.0, 3.2), (25.0, 0.0, 0.0)))
    vehicles = tuple(sc.Target(k % 2, tr, layout, clock_offset=0.3 * k / 60.0) for k, tr in enumerate(tracks))
    observer = sc.Target(0, sc.Static((0.0, 0.0, 3.0)), layout)
    common = dict(rig=base.rig, codebook=book, hub_radius=0.1)
    if not within:
        return sc.Scene(observer=observer.trajectory, targets=vehicles, **common)
    swarm = sc.Scene(observer=observer.trajectory, targets=(observer,) + vehicles, **common)
    return sc.Scene(observer=observer.trajectory, targets=vehicles,
                    within=(swarm, np.arange(1, len(tracks) + 1)), **common)


def test_each_source_in_its_own_window_draws_the_pixels_of_the_batch_window(monkeypatch):
    """Each LED's PSF is drawn in the least window that holds all it gives above 0.2 DN,
    not in the brightest LED's: the frames are the same, bit for bit (a near, saturated LED
    beside LEDs 45 m off, and one streaking)."""
    scene = _swarm_scene()
    times = np.arange(12) / 60.0 + 0.3
    for cam in scene.rig.cameras:
        own = AnalyticRenderer(scene, cam, SensorParams(), seed=5).render_batch(times)
        with monkeypatch.context() as m:
            m.setattr(psf, "RADIUS_STEPS", ())  # every LED in the batch's window
            batch = AnalyticRenderer(scene, cam, SensorParams(), seed=5).render_batch(times)
        for a, b in zip(own, batch):
            np.testing.assert_array_equal(a.image, b.image)
        assert max(int(f.image.max()) for f in own) == 255


def test_frames_without_truth_and_with_leds_placed_within_a_swarm_are_the_same_frames():
    """The closed loop's frames (no truth, so the LEDs dark towards the camera are not
    projected; every vehicle's LEDs placed once for all observers) are the frames."""
    alone, within = _swarm_scene(), _swarm_scene(within=True)
    times = np.arange(6) / 60.0 + 0.2
    cam = alone.rig.cameras[0]
    full = AnalyticRenderer(alone, cam, SensorParams(), seed=2).render_batch(times, sparse=True)
    lean = AnalyticRenderer(within, cam, SensorParams(), seed=2).render_batch(times, sparse=True, truth=False)
    for a, b in zip(full, lean):
        assert a.truth is not None and b.truth is None
        np.testing.assert_array_equal(a.image.dense(), b.image.dense())
    within.set_active_window(3, 0.25)  # forwarded to the scene that places the LEDs
    alone.set_active_window(3, 0.25)
    for a, b in zip(alone.leds_world(times), within.leds_world(times)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="within"):
        sc.Scene(observer=alone.observer, rig=alone.rig, targets=alone.targets[:2], codebook=alone.codebook,
                 within=(within.within[0], np.array([2, 1])))


@pytest.mark.parametrize("chunk", [1 << 18, 2000])
def test_many_cameras_in_one_pass_render_the_frames_each_renders_alone(monkeypatch, chunk):
    """render_many (every camera of every MAV of a swarm at a control step, in passes over
    many cameras) gives each camera the frames it renders alone, bit for bit, truth too;
    cameras that cannot share a pass (here one with glints) are rendered alone."""
    monkeypatch.setattr(analytic, "_CHUNK_POINTS", chunk)  # 2000: a pass per camera or two
    scene = _swarm_scene(within=True)
    parent = scene.within[0]
    observers = []
    for i in range(3):  # three members of the swarm, each seeing the others
        seen = np.array([j for j in range(len(parent.targets)) if j != i])
        observers.append(sc.Scene(observer=parent.targets[i].trajectory, rig=parent.rig,
                                  codebook=parent.codebook, targets=tuple(parent.targets[j] for j in seen),
                                  within=(parent, seen)))
    glints = sc.Distractors(glints=np.array([[3.0, 2.0, 3.5, 4e3]]))
    observers.append(dataclasses.replace(observers[0], distractors=glints))
    times = np.arange(6) / 60.0 + 0.4
    made = lambda: [AnalyticRenderer(o, cam, SensorParams(), seed=10 * i + k)  # noqa: E731
                    for i, o in enumerate(observers) for k, cam in enumerate(o.rig.cameras)]
    for truth in (False, True):
        together = analytic.render_many(made(), times, truth=truth)
        alone = [r.render_batch(times, sparse=True, truth=truth) for r in made()]
        for a, b in zip(together, alone):
            for fa, fb in zip(a, b):
                np.testing.assert_array_equal(fa.image.dense(), fb.image.dense())
                assert (fa.truth is None) == (fb.truth is None) == (not truth)
                if truth:
                    np.testing.assert_array_equal(fa.truth.uv, fb.truth.uv)
                    np.testing.assert_array_equal(fa.truth.visible, fb.truth.visible)
    assert sum(len(f.image.rows) for fs in together for f in fs) > 100
    keys = {analytic._pass_key(r) for r in made()}
    assert keys == {None, analytic._pass_key(made()[0])}  # one pass for the plain scenes, the glints alone
