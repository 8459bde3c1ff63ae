"""Identification by time: recordings that lose, repeat and jitter frames, decoded from the
decoder's API and from ROS 1 and ROS 2 bags as a user decodes them (no --fps); the image
encodings of bags."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest

from sim.cli import main
from synth_data import perturb
from synth_data.scenario import load_scenario
from synth_data.scoring import coverage, identity_errors
from synth_data.uvdar_style import UvdarStyleRenderer
from uvdar import DATA
from uvdar.decode import UvdarDecoder
from uvdar.markers import load_layout
from uvdar.timing import FrameClock, frame_interval

FPS = 60.0
TOPIC = "/uvdar/camera/image_raw"


@pytest.mark.parametrize(("timing", "count"), [
    (perturb.Timing(drop_rate=0.1), 600),
    (perturb.Timing(drop_every=3), 600),
    (perturb.Timing(repeat_rate=0.1), 600),
    (perturb.Timing(jitter=0.004), 600),
    (perturb.Timing(drop_rate=0.04, repeat_rate=0.04, jitter=0.003), 120),
], ids=["drops-10%", "every-3rd", "repeats-10%", "jitter-4ms", "all-120-frames"])
def test_the_frame_interval_from_stamps(timing, count):
    rng = np.random.default_rng(0)
    _, stamps = perturb.mistime(count, 59.94, timing, rng)
    assert frame_interval(stamps) == pytest.approx(1 / 59.94, rel=2e-3)


def test_the_frame_interval_needs_two_times():
    with pytest.raises(ValueError, match="fewer than two distinct"):
        frame_interval([3.0, 3.0, 3.0])
    with pytest.raises(ValueError, match="back in time"):
        frame_interval([0.0, 0.1, 0.05])


@pytest.mark.parametrize(("rate", "jitter"), [(60.0, 0.003), (59.94, 0.003), (60.6, 0.002)],
                         ids=["jitter-3ms", "ntsc-rate", "one-percent-fast"])
def test_the_clock_places_every_frame_on_its_grid_frame(rate, jitter):
    """Stamps jittered by 3 ms (up to a third of a frame), and cameras off the nominal 60 fps:
    every kept frame lands on its own grid frame, lost frames are counted, repeats are repeats."""
    rng = np.random.default_rng(1)
    timing = perturb.Timing(drop_rate=0.04, repeat_rate=0.02, jitter=jitter)
    index, stamps = perturb.mistime(3000, rate, timing, rng)
    clock = FrameClock(1 / FPS)
    slots = []
    for t in stamps:
        clock.advance(t)
        slots.append(clock.slot)
    np.testing.assert_array_equal(slots, index)
    assert clock.dropped == index[-1] + 1 - len(np.unique(index))
    assert clock.repeated == len(index) - len(np.unique(index))
    with pytest.raises(ValueError, match="comes before"):
        clock.advance(stamps[-1] - 0.1)


@pytest.fixture(scope="module")
def hover_style():
    """Six seconds of hover-3's left camera in the standard UVDAR simulation's style on a
    62 DN background, with each frame's truth."""
    sc = load_scenario("hover-3")
    cam = sc.scene.rig["left"]
    renderer = UvdarStyleRenderer(sc.scene, cam, sc.sensor)
    renderer.background = 62
    times = np.arange(360) / FPS
    frames = [f for k in range(0, 360, 120) for f in renderer.render_batch(times[k:k + 120])]
    return sc, frames


def decode_api(sc, frames, index, stamps):
    cam = sc.scene.rig["left"]
    decoder = UvdarDecoder(cam.model, load_layout(), sc.scene.codebook.codes, FPS)
    out = []
    for j, (k, t) in enumerate(zip(index, stamps)):
        est = decoder.process(frames[k].image, j, t)
        out += [(int(k), int(est.code[i]), est.position[i]) for i in range(len(est))]
    return out, decoder


@pytest.mark.parametrize("timing", [perturb.Timing(drop_rate=0.04), perturb.Timing(drop_every=23),
                                    perturb.Timing(repeat_rate=0.05), perturb.Timing(jitter=0.003)],
                         ids=["drops-4%", "every-23rd", "repeats-5%", "jitter-3ms"])
def test_lost_repeated_and_jittered_frames_keep_the_codes(hover_style, timing):
    """The issue's figures: with 4 % of the frames lost (or every 23rd, or repeats, or jitter)
    the decoder still decodes >= 95 % of the (frame, MAV) pairs it decodes from the whole
    sequence, and <= 1 % of its rows name the wrong MAV."""
    sc, frames = hover_style
    full, _ = decode_api(sc, frames, np.arange(len(frames)), np.arange(len(frames)) / FPS)
    n_full, wrong_full, pairs_full = identity_errors(full, frames)
    index, stamps = perturb.mistime(len(frames), FPS, timing, np.random.default_rng(5))
    rows, decoder = decode_api(sc, frames, index, stamps)
    n, wrong, pairs = identity_errors(rows, frames)
    assert coverage(pairs, pairs_full, index) >= 0.95
    assert wrong <= 0.01 * n
    assert wrong_full <= 0.01 * n_full
    assert decoder.clock.dropped == index[-1] + 1 - len(np.unique(index))


def write_bag(path, version, frames, index, stamps, encoding="mono8", compressed=False):
    """A ROS 1 (``version`` 1) or ROS 2 bag of the frames ``index`` stamped ``stamps`` (s, from
    1e9 s), as a camera driver records them."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    name = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    msg_t, header_t = ts.types[name], ts.types["std_msgs/msg/Header"]
    time_t = ts.types["builtin_interfaces/msg/Time"]
    if version == 1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(path, version=8), ts.serialize_cdr
    with writer as w:
        conn = w.add_connection(TOPIC, msg_t.__msgtype__, typestore=ts)
        for seq, (k, t) in enumerate(zip(index, stamps)):
            ns = 10**9 + int(round(t * 1e9))
            stamp = time_t(sec=ns // 10**9, nanosec=ns % 10**9)
            header = (header_t(seq=seq, stamp=stamp, frame_id="uv") if version == 1
                      else header_t(stamp=stamp, frame_id="uv"))
            img = frames[k].image
            if compressed:
                data = np.frombuffer(cv2.imencode(".png", img)[1].tobytes(), np.uint8)
                msg = msg_t(header=header, format="png", data=data)
            else:
                data, step = _encode(img, encoding)
                msg = msg_t(header=header, height=img.shape[0], width=img.shape[1],
                            encoding=encoding.split("-")[0], is_bigendian=0, step=step, data=data)
            w.write(conn, ns + 2_000_000, serialize(msg, msg_t.__msgtype__))  # recorded 2 ms later


def _encode(img, encoding):
    if encoding == "mono8":
        return img.ravel(), img.shape[1]
    if encoding.startswith("mono16"):  # full 16-bit range, or a 12-bit camera's data
        wide = (img.astype(np.uint16) << 8) | 0x80 if encoding == "mono16" else img.astype(np.uint16) << 4
        return np.frombuffer(wide.astype("<u2").tobytes(), np.uint8), 2 * img.shape[1]
    if encoding in ("rgb8", "bgr8"):
        col = np.repeat(img[:, :, None], 3, axis=2)
        return col.ravel(), 3 * img.shape[1]
    if encoding == "bayer_rggb8":
        return img.ravel(), img.shape[1]
    return np.zeros(2 * img.size, np.uint8), 2 * img.shape[1]  # yuv422: refused


def decode_bag(bag, out, extra=()):
    return main(["decode", str(bag), "--topic", TOPIC, "--camera", str(DATA / "calib_results_bf_uv_fe.txt"),
                 "--markers", str(DATA / "quadrotor.txt"), "--codes", str(DATA / "manchesterPropeties.txt"),
                 "--out", str(out), "--quiet", *extra])


def read_rows(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return [(int(round(float(r["t"]) * FPS)), int(r["code"]),
             np.array([float(r["x"]), float(r["y"]), float(r["z"])])) for r in rows]


@pytest.mark.slow
@pytest.mark.parametrize("version", [1, 2], ids=["ros1", "ros2"])
def test_bags_with_lost_frames_decode_without_fps(hover_style, tmp_path, capsys, version):
    """A bag as uvdar_core users record it, 4 % of its frames lost at random, decoded by its own
    stamps (no --fps): the interval comes from the stamps, the decode reports the losses, and
    coverage and identity hold as with every frame."""
    sc, frames = hover_style
    every = np.arange(len(frames))
    full = tmp_path / "full.bag" if version == 1 else tmp_path / "full"
    write_bag(full, version, frames, every, every / FPS)
    index, stamps = perturb.mistime(len(frames), FPS, perturb.Timing(drop_rate=0.04, jitter=0.002),
                                    np.random.default_rng(11))
    lossy = tmp_path / "lossy.bag" if version == 1 else tmp_path / "lossy"
    write_bag(lossy, version, frames, index, stamps)
    assert decode_bag(full, tmp_path / "full.csv") == 0
    capsys.readouterr()
    assert decode_bag(lossy, tmp_path / "lossy.csv") == 0
    report = capsys.readouterr().out
    lost = len(frames) - len(index)
    assert f"{lost} frames lost" in report and "from the stamps" in report and "16.6" in report
    full, rows = read_rows(tmp_path / "full.csv"), read_rows(tmp_path / "lossy.csv")
    _, _, pairs_full = identity_errors(full, frames)
    n, wrong, pairs = identity_errors(rows, frames)
    assert coverage(pairs, pairs_full, index) >= 0.95
    assert wrong <= 0.01 * n


@pytest.mark.parametrize("encoding", ["mono16", "mono16-12bit", "rgb8", "bgr8", "bayer_rggb8",
                                      "compressed-png"])
def test_bag_encodings_are_converted(hover_style, tmp_path, encoding):
    """16-bit mono (full range, or a 12-bit camera's: scaled by the recording's bit depth),
    colour, Bayer and PNG-compressed frames decode to the rows the same frames give as mono8."""
    sc, frames = hover_style
    index = np.arange(120)
    write_bag(tmp_path / "mono.bag", 1, frames, index, index / FPS)
    compressed = encoding == "compressed-png"
    write_bag(tmp_path / "other.bag", 1, frames, index, index / FPS, encoding=encoding, compressed=compressed)
    assert decode_bag(tmp_path / "mono.bag", tmp_path / "mono.csv") == 0
    assert decode_bag(tmp_path / "other.bag", tmp_path / "other.csv") == 0
    mono, other = read_rows(tmp_path / "mono.csv"), read_rows(tmp_path / "other.csv")
    assert len(mono) > 100
    if encoding == "bayer_rggb8":  # demosaicing a grey frame blurs the discs a little
        assert abs(len(other) - len(mono)) <= 0.05 * len(mono)
    else:
        assert [r[:2] for r in other] == [r[:2] for r in mono]
        np.testing.assert_allclose([r[2] for r in other], [r[2] for r in mono], atol=1e-3)


def test_an_unsupported_encoding_is_refused_in_one_line(hover_style, tmp_path, capsys):
    _, frames = hover_style
    index = np.arange(5)
    write_bag(tmp_path / "yuv.bag", 1, frames, index, index / FPS, encoding="yuv422")
    assert decode_bag(tmp_path / "yuv.bag", tmp_path / "o.csv") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unsupported image encoding 'yuv422'" in err[0]
    assert not (tmp_path / "o.csv").exists()
