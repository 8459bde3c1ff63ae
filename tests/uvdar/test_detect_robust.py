"""Marker detection on frames this project's renderers do not make as they are: any background
level, gradients, vignetting, noise, exposure ramps, the sun, salt, glare; and its bounded
paths (dense frames, saturated frames)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from synth_data import perturb
from synth_data.analytic import AnalyticRenderer
from synth_data.scenario import load_scenario
from synth_data.uvdar_style import UvdarStyleRenderer
from uvdar.decode import DecoderParams, UvdarDecoder
from uvdar.detect import DetectParams, detect_blobs, detect_fast_ring, estimate_background, find_blobs
from uvdar.markers import load_codes, load_layout


@pytest.fixture(scope="module")
def hover():
    """One second of hover-3's left camera: uvdar-style discs on black, and analytic frames."""
    sc = load_scenario("hover-3")
    cam = sc.scene.rig["left"]
    style = UvdarStyleRenderer(sc.scene, cam, sc.sensor)
    style.background = 0
    times = sc.frame_times[:60]
    return sc, style.render_batch(times), AnalyticRenderer(sc.scene, cam, sc.sensor).render_batch(times)


def match_truth(found_uv, truth_uv, tol=1.5):
    """(found markers within ``tol`` px of a lit LED, false ones, lit LEDs found)."""
    if len(found_uv) == 0 or len(truth_uv) == 0:
        return 0, len(found_uv), 0
    d = np.linalg.norm(found_uv[:, None] - truth_uv[None], axis=2)
    near = d.min(axis=1) <= tol
    return int(near.sum()), int((~near).sum()), int((d.min(axis=0) <= tol).sum())


def lit(frame):
    return frame.truth.uv[frame.truth.on & frame.truth.visible]


def detection_scores(frames, make, detector):
    """Precision and recall of ``detector`` over ``frames`` turned into test frames by ``make``
    (a spot of two LEDs within a px counts once)."""
    good = bad = hit = total = 0
    for k, f in enumerate(frames):
        truth = lit(f)
        if len(truth) == 0:
            continue
        blobs = detector(make(k, f.image))
        g, b, h = match_truth(blobs.uv, truth)
        good, bad, hit = good + g, bad + b, hit + h
        total += len(np.unique(np.round(truth), axis=0))
    return good / max(good + bad, 1), hit / max(total, 1)


RNG = np.random.default_rng(7)
BACKGROUNDS = {
    "black": lambda k, im: im,
    "grey-62": lambda k, im: perturb.add_light(im, 62),
    "grey-118": lambda k, im: perturb.add_light(im, 118),
    "grey-200": lambda k, im: perturb.add_light(im, 200),
    "sky-gradient-noise": lambda k, im: perturb.read_noise(
        perturb.add_light(im, perturb.gradient(im.shape, 105, 35)), 4.0, np.random.default_rng(k)),
    "vignetting": lambda k, im: perturb.add_light(im, perturb.vignetting(im.shape, 150, 30)),
    "exposure-ramp": lambda k, im: perturb.add_light(im, 2.5 * k),
    "sun": lambda k, im: perturb.sun(perturb.add_light(im, 30), (620, 90), 35),
}


@pytest.mark.parametrize("background", list(BACKGROUNDS))
@pytest.mark.parametrize("detector", [detect_blobs, detect_fast_ring], ids=["blobs", "fast"])
def test_markers_on_any_background_with_the_defaults(hover, background, detector):
    """The standard UVDAR simulation's LED discs (255 DN) over flat backgrounds up to 200 DN, a
    sky gradient with 4 DN read noise, vignetting, an exposure ramp and the sun: with their
    defaults both detectors find the LEDs and nothing else. The ring test, like the real
    system's, passes only spots narrower than its ring (far LEDs)."""
    _, frames, _ = hover
    precision, recall = detection_scores(frames, BACKGROUNDS[background], detector)
    assert precision >= 0.99
    assert recall >= (0.95 if detector is detect_blobs else 0.5)


def test_rendered_leds_over_daylight_and_gradients(hover):
    """The analytic renderer's spots (PSF, halo, shot noise) with a daylight level and a
    gradient added: the dim far LEDs rise above the moving background as on a dark sky."""
    _, _, frames = hover
    dark = detection_scores(frames, lambda k, im: im, detect_blobs)
    for make in (lambda k, im: perturb.add_light(im, 90),
                 lambda k, im: perturb.add_light(im, perturb.gradient(im.shape, 110, 20))):
        precision, recall = detection_scores(frames, make, detect_blobs)
        assert precision >= 0.99 and recall >= dark[1] - 0.05


def test_background_follows_the_frame_and_the_threshold_keeps_the_floor():
    flat = np.full((480, 752), 90, np.uint8)
    bg = estimate_background(flat)
    assert np.all(bg.level == 90) and np.all(bg.threshold == 90 + 36) and bg.noise == 0.0
    dark = estimate_background(np.zeros((480, 752), np.uint8))
    assert np.all(dark.threshold == 50)  # the absolute floor
    noisy = perturb.read_noise(np.full((480, 752), 40, np.uint8), 8.0, np.random.default_rng(0))
    est = estimate_background(noisy)
    assert 6.5 < est.noise < 9.5  # the rise becomes 8 sigma: no noise pixel passes
    assert len(detect_blobs(noisy)) == 0
    odd = estimate_background(np.full((483, 757), 10, np.uint8))  # partial last cells
    assert odd.level.shape == (61, 95)


def test_a_saturated_frame_warns_once_per_decoder(hover, caplog):
    sc, frames, _ = hover
    cam = sc.scene.rig["left"]
    decoder = UvdarDecoder(cam.model, load_layout(), load_codes(), 60.0)
    with caplog.at_level(logging.WARNING, logger="uvdar"):
        for k, f in enumerate(frames[:10]):
            assert len(decoder.process(perturb.add_light(f.image, 240), k, k / 60)) == 0
    assert decoder.saturated_frames == 10
    warnings = [r for r in caplog.records if "no headroom" in r.getMessage()]
    assert len(warnings) == 1


def test_a_cluttered_frame_warns_once_per_decoder(caplog):
    cam = load_scenario("hover-3").scene.rig["left"].model
    decoder = UvdarDecoder(cam, load_layout(), load_codes(), 60.0)
    rng = np.random.default_rng(2)
    with caplog.at_level(logging.WARNING, logger="uvdar"):
        for k in range(5):
            noise = perturb.salt(np.zeros((480, 752), np.uint8), 0.1, rng)
            assert len(decoder.process(noise, k, k / 60)) == 0
    assert decoder.cluttered_frames == 5 and decoder.saturated_frames == 0
    assert len([r for r in caplog.records if "no markers read" in r.getMessage()]) == 1


def test_glare_beside_bright_leds_is_not_a_marker(hover):
    """Fragments and streaks 1.5-3 px outside near, saturated LEDs (lens flare, filter
    reflections) at 160 DN: each fragment is glare, not a marker; the LEDs keep their centroids."""
    _, frames, _ = hover
    rng = np.random.default_rng(3)
    near = 0
    for f in frames:
        if len(lit(f)) == 0:
            continue
        img = f.image.copy()
        for u, v in lit(f)[:2]:  # two LEDs as close, saturated discs
            yy, xx = np.ogrid[:480, :752]
            img[(xx - u) ** 2 + (yy - v) ** 2 <= 16] = 255
        flared, fragments = perturb.glare(img, rng)
        assert len(fragments) > 0
        clean, flare = detect_blobs(img), detect_blobs(flared)
        assert len(flare) == len(clean)
        order = lambda uv: uv[np.lexsort(uv.T[::-1])]  # noqa: E731 - by column, then row
        np.testing.assert_allclose(order(flare.uv), order(clean.uv), atol=0.6)
        near += len(fragments)
    assert near >= 100


def test_far_leds_a_few_pixels_apart_are_not_glare():
    """Two LEDs of a MAV 15-20 m away: 3.5 px apart, one a tenth as bright (turned away)."""
    img = np.zeros((480, 752), np.uint8)
    img[200, 300:302] = 255
    img[201, 300:302] = 255
    img[200, 304] = 70
    found = detect_blobs(img)
    assert len(found) == 2


def test_dense_frames_label_as_sparse_ones():
    """Past ``sparse_limit`` bright pixels one OpenCV pass labels the frame: the same markers."""
    rng = np.random.default_rng(0)
    img = perturb.salt(np.full((480, 752), 20, np.uint8), 0.01, rng)
    for _ in range(60):
        u, v = rng.integers(10, 740), rng.integers(10, 470)
        img[v - 2:v + 3, u - 2:u + 3] = 250
    sparse = detect_blobs(img, params=DetectParams(sparse_limit=10**6, max_markers=10**5))
    dense = detect_blobs(img, params=DetectParams(sparse_limit=100, max_markers=10**5))
    assert len(sparse) > 3000
    np.testing.assert_array_equal(dense.uv, sparse.uv)
    np.testing.assert_array_equal(dense.area, sparse.area)


@pytest.mark.parametrize("content", ["all-255", "salt-2%", "salt-5%", "salt-35%", "sun-disc", "400-spots"])
def test_any_frame_gives_at_most_max_markers(content):
    rng = np.random.default_rng(1)
    img = np.full((480, 752), 30, np.uint8)
    if content == "all-255":
        img[:] = 255
    elif content.startswith("salt"):
        img = perturb.salt(img, float(content[5:-1]) / 100, rng)
    elif content == "sun-disc":
        img = perturb.sun(img, (376, 240), 80)
    else:
        for _ in range(400):
            u, v = rng.integers(5, 747), rng.integers(5, 475)
            img[v - 1:v + 2, u - 1:u + 2] = 255
    blobs, bg = find_blobs(img)
    assert len(blobs) <= DetectParams().max_markers
    if content == "all-255":
        assert len(blobs) == 0 and bg.headroom == 0.0
    if content == "sun-disc":
        assert len(blobs) == 0  # the disc is the background; its rim is no marker
    if content == "400-spots":
        assert len(blobs) == DetectParams().max_markers  # the brightest of them
    # More bright pixels than markers make (3 % of the frame): clutter, nothing read.
    assert bg.cluttered == (content in ("salt-5%", "salt-35%"))
    if bg.cluttered:
        assert len(blobs) == 0 and bg.bright > 0.03
    camera = load_scenario("hover-3").scene.rig["left"].model
    decoder = UvdarDecoder(camera, load_layout(), load_codes(), 60.0, DecoderParams())
    for k in range(12):
        decoder.process(img, k, k / 60)
    assert len(decoder.tracker) <= decoder.params.tracker.max_tracks


@pytest.mark.parametrize("hint", [None, 0, 50, 98, 160, 254])
def test_the_frame_before_s_level_changes_the_cost_not_the_markers(hover, hint):
    _, frames, _ = hover
    frame = max(frames, key=lambda f: len(lit(f)))
    img = perturb.add_light(frame.image, perturb.gradient((480, 752), 90, 40))
    plain, _ = find_blobs(img)
    hinted, _ = find_blobs(img, hint=hint)
    assert len(plain) > 0
    np.testing.assert_array_equal(hinted.uv, plain.uv)
