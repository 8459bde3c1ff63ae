"""UVDAR decoding: detectors, tracking through blinking, code identification, pose, end to end."""

from __future__ import annotations

import numpy as np
import pytest

from synth_data.analytic import AnalyticRenderer
from synth_data.scenario import load_scenario
from synth_data.uvdar_style import UvdarStyleRenderer, disc_size
from uvdar.decode import DecoderParams, UvdarDecoder
from uvdar.detect import Blobs, detect_blobs, detect_fast_ring
from uvdar.markers import CodeSet, LedLayout, load_codes, load_layout
from uvdar.pose import SpreadModel, estimate_position
from uvdar.track import FrequencyMatcher, MarkerTracker, SequenceMatcher, TrackerParams


def frame_with(points, size=(480, 752), background=40):
    img = np.full(size, background, np.uint8)
    for (u, v), r in points:
        if r == 0:
            img[v, u] = 255
        else:
            yy, xx = np.ogrid[: size[0], : size[1]]
            img[(xx - u) ** 2 + (yy - v) ** 2 <= r * r] = 255
    return img


@pytest.mark.parametrize("detector", [detect_blobs, detect_fast_ring])
def test_single_pixel_points(detector):
    img = frame_with([((100, 50), 0), ((400, 300), 0), ((700, 470), 0)])
    found = detector(img, threshold=100)
    assert len(found) == 3
    np.testing.assert_allclose(sorted(found.uv.tolist()), [[100, 50], [400, 300], [700, 470]], atol=1e-6)


def test_large_blobs_need_the_component_detector_and_the_sun_is_rejected():
    img = frame_with([((200, 200), 6), ((500, 100), 20)])  # a close LED and the sun
    blobs = detect_blobs(img, threshold=100, max_area=400)
    assert len(blobs) == 1 and np.allclose(blobs.uv[0], [200, 200], atol=1e-6)
    assert len(detect_fast_ring(img, threshold=100)) == 0  # the ring lies inside the blob


def test_detectors_agree_with_truth_on_rendered_frames():
    sc = load_scenario("hover-3")
    frames = AnalyticRenderer(sc.scene, sc.scene.rig["left"], sc.sensor).render_batch(np.arange(60) / 60)
    gaps = []
    for f in frames:
        found = detect_blobs(f.image)
        truth = f.truth.uv[f.truth.on & f.truth.visible]
        if len(found) and len(truth):
            gaps.extend(np.linalg.norm(found.uv[:, None] - truth[None], axis=2).min(axis=1))
    assert len(gaps) > 100 and np.median(gaps) < 0.3


def test_components_label_as_a_graph_search_does():
    """The union-find labelling of bright pixels against scipy's connected components of the
    8-neighbour graph: the same components, numbered the same (raster order of their first
    pixel), from sparse dots to dense noise, large blobs and skipped rows."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from uvdar.kernels import components

    rng = np.random.default_rng(0)
    for density in (0.01, 0.05, 0.2, 0.45, 0.7):
        img = rng.random((40, 60)) < density
        img[5:15, 10:25] = True  # a blob ten rows tall
        img[20:22] = False  # rows without pixels between rows with them
        vs, us = np.nonzero(img)  # raster order
        us, vs = us.astype(np.int64), vs.astype(np.int64)
        near = (np.abs(us[:, None] - us[None]) <= 1) & (np.abs(vs[:, None] - vs[None]) <= 1)
        count, labels = connected_components(coo_matrix(near), directed=False)
        first = np.full(count, np.inf)  # raster index of each component's first pixel
        np.minimum.at(first, labels, vs * 60 + us)
        expected = np.argsort(np.argsort(first))[labels]
        n, found = components(us, vs)
        assert n == count
        np.testing.assert_array_equal(found, expected)
    n, found = components(np.zeros(0, np.int64), np.zeros(0, np.int64))
    assert n == 0 and len(found) == 0


def test_tracks_keep_dark_leds_and_record_their_bits():
    code = np.array([1, 1, 0, 1, 0, 0, 1, 0], bool)
    tracker = MarkerTracker()
    for k in range(24):
        uv = np.array([[100.0 + 0.8 * k, 200.0]]) if code[k % 8] else np.zeros((0, 2))
        tracker.update(k, Blobs(uv, np.ones(len(uv)), np.ones(len(uv), dtype=np.int64)))
    assert len(tracker.tracks) == 1
    np.testing.assert_array_equal(tracker.tracks[0].bits[-8:], np.roll(code, -(24 % 8)).astype(int))


@pytest.mark.parametrize(("steady_gate", "noise_taken"), [(None, True), (4.0, False)])
def test_a_steady_track_s_gate_can_shrink_to_keep_noise_out(steady_gate, noise_taken):
    """A LED tracked for 20 frames moving 0.8 px a frame, then dark: a noise pixel 5 px from its
    prediction joins the track (bit 1) within the fixed 8 px gate, not within a gate of 4 RMS
    innovations (at least 3 px)."""
    tracker = MarkerTracker(TrackerParams(steady_gate=steady_gate))
    one = lambda uv: Blobs(np.array([uv], float), np.ones(1), np.ones(1, dtype=np.int64))  # noqa: E731
    for k in range(20):
        tracker.update(k, one([100.0 + 0.8 * k, 200.0]))
    tracker.update(20, one([100.0 + 0.8 * 20, 205.0]))
    bits = tracker.tracks[0].bits
    assert bits[-1] == int(noise_taken) and len(tracker) == (1 if noise_taken else 2)
    with pytest.raises(ValueError, match="steady_gate"):
        TrackerParams(steady_gate=0.0)


@pytest.mark.parametrize(("ratio", "taken"), [(None, True), (8.0, False)])
def test_a_far_marker_behind_a_near_one_does_not_light_its_dark_frames(ratio, taken):
    """A near LED (2000 DN) tracked for 20 frames; in a frame it is dark, a far vehicle's LED
    behind it, 1 px off and 20 times dimmer, lights: it joins the near track (bit 1, an error
    in its code) unless a blob that much dimmer than the track's last sighting is another
    marker's (its own track)."""
    tracker = MarkerTracker(TrackerParams(intensity_ratio=ratio))
    one = lambda uv, dn: Blobs(np.array([uv], float), np.array([dn]), np.ones(1, dtype=np.int64))  # noqa: E731
    for k in range(20):
        tracker.update(k, one([300.0, 200.0], 2000.0))
    tracker.update(20, one([301.0, 200.0], 100.0))
    assert tracker.tracks[0].bits[-1] == int(taken) and len(tracker) == (1 if taken else 2)
    tracker.update(21, one([300.0, 200.0], 1200.0))  # within the ratio: its own marker, dimmer
    assert tracker.tracks[0].bits[-1] == 1
    with pytest.raises(ValueError, match="intensity_ratio"):
        TrackerParams(intensity_ratio=0.5)


@pytest.mark.parametrize(("margin", "lit"), [(None, False), (1.0, True)])
def test_two_spots_blended_into_one_blob_light_both_tracks(margin, lit):
    """Two LEDs 5 px apart tracked apart; in a frame they blend into one blob of 20 px^2 between
    them (both on): the assignment gives it to one track, and the other reads a dark bit unless
    a blob whose radius and ``blend_margin`` cover its prediction lights it. A dim blob (a far
    LED behind) lights no bright track."""
    tracker = MarkerTracker(TrackerParams(blend_margin=margin))
    two = Blobs(np.array([[300.0, 200.0], [305.0, 200.0]]), np.array([2000.0, 700.0]), np.array([9, 9]))
    for k in range(20):
        tracker.update(k, two)
    tracker.update(20, Blobs(np.array([[302.0, 200.0]]), np.array([2900.0]), np.array([20])))
    assert [t.bits[-1] for t in tracker.tracks] == [1, int(lit)]
    tracker.update(21, Blobs(np.array([[303.0, 200.0]]), np.array([50.0]), np.array([20])))
    assert [t.bits[-1] for t in tracker.tracks][:2] == [0, 0]  # a far LED's own track, not theirs
    with pytest.raises(ValueError, match="blend_margin"):
        TrackerParams(blend_margin=-1.0)


def test_cyclic_matching_identifies_every_code_from_any_phase_with_one_error():
    codes = load_codes()
    matcher = SequenceMatcher(codes, max_errors=1)
    rng = np.random.default_rng(0)
    histories, expected = [], []
    for i, bits in enumerate(codes.bits):
        for shift in (0, 5, 11):
            h = np.roll(bits.astype(int), -shift)
            h[rng.integers(len(h))] ^= 1  # one bit error
            histories.append(list(h))
            expected.append(i)
    found, errors = matcher.match(histories)
    np.testing.assert_array_equal(found, expected)
    assert errors.max() == 1


def test_frequencies_at_60_fps():
    codes = load_codes(load_codes.__defaults__[0].parent / "frequencies_2020.txt")
    matcher = FrequencyMatcher(codes, fps=60.0)
    t = (np.arange(60) + 0.5) / 60.0
    histories = [list(codes.is_on(k, t).astype(int)) for k in range(len(codes))]
    found, _ = matcher.match(histories)
    np.testing.assert_array_equal(found, np.arange(len(codes)))


def test_single_marker_gives_a_bearing_with_long_range_covariance():
    model = SpreadModel.from_layout(load_layout())
    est = estimate_position(np.array([[0.0, 0.0, 1.0]]), model)
    eig = np.linalg.eigvalsh(est.covariance)
    assert eig[-1] > 100 * eig[0]  # long along the bearing, tight across it
    np.testing.assert_allclose(est.position / np.linalg.norm(est.position), [0, 0, 1])


def decode_run(renderer_cls, threshold):
    sc = load_scenario("hover-3")
    scene, book = sc.scene, sc.scene.codebook
    ok = bad = 0
    rel = []
    for cam in scene.rig:
        frames = renderer_cls(scene, cam, sc.sensor).render_batch(sc.frame_times)
        dec = UvdarDecoder(cam.model, scene.targets[0].layout, book.codes, sc.fps,
                           DecoderParams(threshold=threshold))
        for k, f in enumerate(frames):
            est = dec.process(f.image, k, f.t)
            for j in range(len(est)):
                shown = f.truth.code == est.code[j]
                if not shown.any():
                    bad += 1
                    continue
                ok += 1
                centre = f.truth.xyz[shown].mean(axis=0)
                r = np.linalg.norm(centre)
                if 3.0 <= r <= 12.0:
                    rel.append(np.linalg.norm(est.position[j] - centre) / r)
    return ok, bad, np.asarray(rel)


@pytest.mark.slow
@pytest.mark.parametrize(("renderer", "threshold"), [(AnalyticRenderer, 50), (UvdarStyleRenderer, 100)],
                         ids=["analytic", "uvdar-style"])
def test_hover3_decodes_to_the_accuracy_of_the_issue(renderer, threshold):
    ok, bad, rel = decode_run(renderer, threshold)
    assert ok > 1500
    assert ok / (ok + bad) >= 0.99  # code identification
    assert np.median(rel) <= 0.15 and len(rel) > 1000  # median position error, 3-12 m


def test_uvdar_style_disc_size_formula():
    assert disc_size(np.array([1.0]), np.array([1.0]))[0] == round(1.3398 + 31.4704 / 1.0154**2)
    assert disc_size(np.array([-0.5]), np.array([1.0]))[0] == 0


def test_frame_size_must_match_the_calibration():
    sc = load_scenario("hover-3")
    cam = sc.scene.rig["left"].model
    dec = UvdarDecoder(cam, load_layout(), CodeSet(frequency=np.array([10.0, 15.0])), 60.0)
    with pytest.raises(ValueError, match="does not match the calibration"):
        dec.process(np.zeros((100, 100), np.uint8), 0, 0.0)


def test_camera_faster_than_the_bit_rate():
    codes = CodeSet(bits=load_codes().bits, bit_rate=30.0)
    matcher = SequenceMatcher(codes, max_errors=1, fps=60.0)  # each bit on two frames
    assert matcher.length == 36
    t = (np.arange(36) + 0.5 + 7) / 60.0
    found, _ = matcher.match([list(codes.is_on(k, t).astype(int)) for k in range(len(codes))])
    np.testing.assert_array_equal(found, np.arange(len(codes)))


@pytest.mark.parametrize(("bit_rate", "least_read"), [(50.0, 1.0), (45.0, 1.0), (75.0, 0.9), (120.0, 0.7)],
                         ids=["1.2-frames-per-bit", "1.33-frames-per-bit", "slower-0.8", "slower-0.5"])
def test_cameras_at_any_rate_read_the_codes_and_never_misread(bit_rate, least_read):
    """A camera at 60 fps and LEDs at other bit rates (a non-whole number of frames per bit, or
    fewer frames than bits: an aliased pattern) at random phases: every code read is right; a
    faster camera reads them all, a slower one those its samples tell apart."""
    codes = CodeSet(bits=load_codes().bits, bit_rate=bit_rate)
    matcher = SequenceMatcher(codes, max_errors=1, fps=60.0)
    rng = np.random.default_rng(1)
    read = []
    for _ in range(10):
        t = rng.uniform(0, 10) + np.arange(matcher.length) / 60.0
        found, _ = matcher.match([list(codes.is_on(k, t).astype(int)) for k in range(len(codes))])
        assert np.all((found == np.arange(len(codes))) | (found == -1))
        read.append(np.mean(found >= 0))
    assert np.mean(read) >= least_read


def test_rig_fusion_weights_by_information():
    from uvdar.camera import default_rig
    from uvdar.decode import TargetEstimates, fuse_rig

    rig = default_rig()
    body = np.array([0.0, 5.0, 0.0])
    left = rig["left"].body_to_camera(body[None])[0]
    right_cam = rig["right"]
    precise, vague = np.eye(3) * 0.01, np.eye(3) * 4.0
    est_l = TargetEstimates(0, 0.0, np.array([1]), left[None], precise[None], np.array([2]), np.array([1]))
    est_r = TargetEstimates(0, 0.0, np.array([1]), (right_cam.body_to_camera(body[None] + 1.0))[None][0],
                            vague[None], np.array([1]), np.array([1]))
    fused = fuse_rig({"left": est_l, "right": est_r}, rig)
    assert len(fused) == 1 and fused.n_markers[0] == 3
    assert np.linalg.norm(fused.position[0] - body) < 0.02  # dominated by the precise camera
    assert fused.covariance[0, 0, 0] < 0.01


TWO_ESCAPING = [(-2.0, 5.0, 0.0), (2.0, 5.0, 0.0)]  # body frame, m


def two_escaping_frames(params: DecoderParams) -> tuple[list, UvdarDecoder]:
    """Two MAVs left of the observer (4 m apart) switch to the shared active-mode code at
    0.5 s: the left camera's frames over 1.5 s, and a decoder for them."""
    from synth_data import scene as sc
    from uvdar.camera import default_rig
    from uvdar.markers import CodeBook

    codes = load_codes(bit_rate=60.0)
    book = CodeBook(codes)
    layout = load_layout()
    rig = default_rig()
    targets = tuple(sc.Target(k, sc.Static(p), layout, clock_offset=0.4 / 60, active_from=0.5)
                    for k, p in enumerate(TWO_ESCAPING))
    scene = sc.Scene(observer=sc.Static((0.0, 0.0, 0.0)), rig=rig, targets=targets, codebook=book)
    cam = rig["left"]
    frames = AnalyticRenderer(scene, cam, seed=0).render_batch(np.arange(1, 91) / 60.0)
    return frames, UvdarDecoder(cam.model, layout, codes, 60.0, params)


def decode_two_escaping(params: DecoderParams) -> tuple[object, np.ndarray]:
    """The left camera's estimates of ``two_escaping_frames`` after 1.5 s, and the MAVs' true
    camera-frame centres."""
    from uvdar.camera import default_rig

    frames, dec = two_escaping_frames(params)
    est = None
    for k, f in enumerate(frames):
        est = dec.process(f.image, k, f.t)
    return est, default_rig()["left"].body_to_camera(np.array(TWO_ESCAPING))


def test_frames_nobody_reads_can_skip_the_estimates():
    """``update`` follows the markers of a frame without estimating positions (render sensing
    reads the last frame of each control period only); the frames that are read give the
    estimates every frame through ``process`` gives, through the code switch and the instance
    labels of the shared code."""
    from uvdar.markers import CodeBook

    params = DecoderParams(shared_targets=(CodeBook(load_codes(bit_rate=60.0)).active_target,))
    frames, every = two_escaping_frames(params)
    _, some = two_escaping_frames(params)
    read = 0
    for k, f in enumerate(frames):
        full = every.process(f.image, k, f.t)
        if k % 6 != 5:
            some.update(f.image, k, f.t)
            continue
        part = some.process(f.image, k, f.t)
        read += len(part)
        for field in ("target", "instance", "position", "covariance", "n_markers", "code", "range_max"):
            np.testing.assert_array_equal(getattr(part, field), getattr(full, field))
    assert read >= 20  # both vehicles estimated in most of the 15 frames read


def test_vehicles_sharing_the_active_code_are_told_apart():
    from uvdar.markers import CodeBook

    active = CodeBook(load_codes(bit_rate=60.0)).active_target
    merged, _ = decode_two_escaping(DecoderParams())
    assert list(merged.target) == [active]  # one code, one estimate: the two MAVs are merged
    est, true = decode_two_escaping(DecoderParams(shared_targets=(active,)))
    assert list(est.target) == [active, active]
    # Each vehicle keeps the identity its markers showed before the switch as its instance.
    assert sorted(est.instance.tolist()) == [0, 1]
    for k in range(2):
        centre = true[int(est.instance[k])]
        assert np.linalg.norm(est.position[k] - centre) < 0.15 * np.linalg.norm(centre)


FOUR_SWITCHING = [(-1.0, 4.5, 0.0), (1.5, 5.0, 0.0), (-4.0, 3.0, 0.0), (3.5, 2.0, 0.2)]  # body frame, m


def misplaced_identities(params: DecoderParams) -> tuple[int, int]:
    """Four MAVs 3.6-5.3 m from the left camera, their clocks at bits 3, 7, 11 and 2, switch
    to the active-mode code at 1 s: how many estimates of a MAV's own identity the decoder
    gives over 2 s, and how many of them lie more than 30 % of the range off that MAV."""
    from synth_data import scene as sc
    from uvdar.camera import default_rig
    from uvdar.markers import CodeBook

    codes = load_codes(bit_rate=60.0)
    layout, rig = load_layout(), default_rig()
    cam = rig["left"]
    targets = tuple(sc.Target(k, sc.Static(p), layout, clock_offset=(bit + 0.4) / 60, active_from=1.0)
                    for k, (p, bit) in enumerate(zip(FOUR_SWITCHING, (3, 7, 11, 2))))
    scene = sc.Scene(observer=sc.Static((0.0, 0.0, 0.0)), rig=rig, targets=targets, codebook=CodeBook(codes))
    true = cam.body_to_camera(np.array(FOUR_SWITCHING))
    dec = UvdarDecoder(cam.model, layout, codes, 60.0, params)
    count = off = 0
    for k, f in enumerate(AnalyticRenderer(scene, cam, seed=0).render_batch(np.arange(1, 121) / 60.0)):
        est = dec.process(f.image, k, f.t)
        for j in np.nonzero(est.target < len(FOUR_SWITCHING))[0]:
            centre = true[int(est.target[j])]
            count += 1
            off += np.linalg.norm(est.position[j] - centre) > 0.3 * np.linalg.norm(centre)
    return count, int(off)


def test_a_marker_changing_to_the_active_code_does_not_name_another_vehicle():
    """While a MAV's LEDs change to f_AM its markers' code windows mix the two codes and match
    other MAVs' codes for a few frames; counted with that MAV's own markers they spread its
    estimate over tens of degrees (a range of decimetres: a Separation kick in the loop).
    A marker known as one vehicle's counts as another's only once it is that one's (``keep_names``)."""
    from uvdar.markers import CodeBook

    shared = (CodeBook(load_codes(bit_rate=60.0)).active_target,)
    count, off = misplaced_identities(DecoderParams(shared_targets=shared))
    assert count >= 120 and off == 0  # the four MAVs estimated in most frames before the switch
    _, off_at_once = misplaced_identities(DecoderParams(shared_targets=shared, keep_names=False))
    assert off_at_once > 0


def test_rig_fusion_does_not_triangulate_two_single_spots():
    """Straight ahead both fisheyes see one spot of a MAV 1.5 m away; each puts it at the
    decoder's default range (8 m, 6 m spread). Their 0.2 m baseline must not make that a
    confident 8 m."""
    from uvdar.camera import default_rig
    from uvdar.decode import TargetEstimates, fuse_rig

    rig = default_rig()
    model = SpreadModel.from_layout(load_layout())
    target = np.array([1.5, 0.0, 0.0])
    parts = {}
    for name in ("left", "right"):
        cam = rig[name]
        ray = cam.body_to_camera(target[None])[0]
        est = estimate_position((ray / np.linalg.norm(ray))[None], model, 0.003)
        parts[name] = TargetEstimates(0, 0.0, np.array([3]), est.position[None], est.covariance[None],
                                      np.array([1]), np.array([3]))
    fused = fuse_rig(parts, rig)
    u = fused.position[0] / np.linalg.norm(fused.position[0])
    assert np.sqrt(u @ fused.covariance[0] @ u) > 4.0  # two 6 m spreads: ~6/sqrt(2), not a few cm
    assert np.linalg.norm(fused.position[0]) == pytest.approx(model.default_range, rel=0.05)


def test_photometry_reads_a_range_bound_off_its_table():
    from uvdar.pose import Photometry

    table = Photometry(np.array([1.0, 2.0, 4.0]), np.array([400.0, 100.0, 25.0]))
    np.testing.assert_allclose(table.max_range([400.0, 100.0, 50.0, 25.0]), [1.0, 2.0, 2 * np.sqrt(2), 4.0])
    assert table.max_range(25.0 / 4)[()] == pytest.approx(8.0)  # beyond the table: flux ~ 1/d^2
    assert table.max_range(1e4)[()] == pytest.approx(1.0)  # brighter than ever: the nearest distance
    # A saturated near spot dimmer than a farther one: the bound is the farthest that bright.
    saturated = Photometry(np.array([1.0, 2.0, 3.0]), np.array([100.0, 50.0, 60.0]))
    np.testing.assert_allclose(saturated.intensity, [100.0, 60.0, 60.0])
    assert saturated.max_range(55.0)[()] > 3.0
    with pytest.raises(ValueError, match="increase"):
        Photometry(np.array([2.0, 1.0]), np.array([10.0, 20.0]))
    with pytest.raises(ValueError, match="two or more"):
        Photometry(np.array([1.0]), np.array([10.0]))


def test_the_brightness_bound_holds_for_rendered_mavs():
    """MAVs at random distances (1-20 m), bearings, yaws and velocities before the left camera,
    calibrated on the analytic renderer: the decoded range bound is never below the true distance,
    and it is tight enough to place a single spot (median 1.1-1.4 times the distance)."""
    from synth_data import scene as sc
    from synth_data.photometry import calibrate_photometry
    from uvdar.camera import default_rig
    from uvdar.markers import CodeBook

    codes, layout, rig = load_codes(bit_rate=60.0), load_layout(), default_rig()
    book, cam = CodeBook(codes), rig["left"]
    photometry = calibrate_photometry(cam, layout, codes)
    rng = np.random.default_rng(0)
    up = np.array([0.0, 0.0, 20.0])
    ratios = []
    for trial in range(20):
        d, az, el = rng.uniform(1.0, 20.0), rng.uniform(0.1, np.pi - 0.1), rng.uniform(-0.3, 0.3)
        start = up + d * np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
        motion = sc.Linear(tuple(start), tuple(rng.normal(0.0, 2.0, 3)), yaw=float(rng.uniform(0, 2 * np.pi)))
        target = sc.Target(0, motion, layout, clock_offset=0.5 / 60)
        scene = sc.Scene(observer=sc.Static(tuple(up)), rig=rig, targets=(target,), codebook=book)
        decoder = UvdarDecoder(cam.model, layout, codes, 60.0, photometry=photometry)
        for k, f in enumerate(AnalyticRenderer(scene, cam, seed=trial).render_batch(np.arange(1, 61) / 60)):
            est = decoder.process(f.image, k, f.t)
            if k >= 30 and len(est):
                true = np.linalg.norm(cam.body_to_camera(motion.pose(np.array([f.t]))[0] - up)[0])
                ratios.append(est.range_max[0] / true)
    ratios = np.asarray(ratios)
    assert len(ratios) > 400
    assert ratios.min() >= 1.0
    assert 1.1 <= np.median(ratios) <= 1.4


def test_rig_fusion_keeps_the_least_range_bound_from_the_body_origin():
    from uvdar.camera import default_rig
    from uvdar.decode import TargetEstimates, fuse_rig

    rig = default_rig()
    body = np.array([[1.0, 2.5, 0.0]])
    parts = {name: TargetEstimates(0, 0.0, np.array([2]), rig[name].body_to_camera(body), np.eye(3)[None],
                                   np.array([1]), np.array([2]), range_max=np.array([bound]))
             for name, bound in (("left", 5.0), ("right", 3.0))}
    assert fuse_rig(parts, rig).range_max[0] == pytest.approx(3.0 + 0.1)  # the camera sits 0.1 m out
    unbounded = {k: TargetEstimates(0, 0.0, v.target, v.position, v.covariance, v.n_markers, v.code)
                 for k, v in parts.items()}
    assert np.isinf(fuse_rig(unbounded, rig).range_max[0])


def test_the_spread_table_is_made_once_per_layout_and_shared_read_only():
    """Every decoder of a closed loop (three cameras on each of N MAVs) reads one table per
    layout and setting; no decoder can change it for the others."""
    layout = load_layout()
    model = SpreadModel.from_layout(layout)
    assert SpreadModel.from_layout(load_layout()) is model
    assert not model.mean.flags.writeable and not model.std.flags.writeable
    other = SpreadModel.from_layout(layout, samples=90)
    assert other is not model and other.spot_count == model.spot_count
    shifted = LedLayout(layout.position * 2.0, layout.direction, layout.signal_id, layout.led_type)
    np.testing.assert_allclose(SpreadModel.from_layout(shifted).mean, 2.0 * model.mean)
