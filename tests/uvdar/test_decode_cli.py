"""``uvdar-escape decode`` end to end: video, image folder, ROS bag, and bad inputs."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest

from sim.cli import main
from synth_data.io import render_dataset
from synth_data.scenario import load_scenario
from uvdar import DATA

CAMERA = str(DATA / "calib_results_bf_uv_fe.txt")
MARKERS = str(DATA / "quadrotor.txt")
CODES = str(DATA / "manchesterPropeties.txt")
COLUMNS = ["frame", "t", "camera", "target", "x", "y", "z", "cov_xx", "cov_xy", "cov_xz", "cov_yy",
           "cov_yz", "cov_zz", "n_markers", "code"]


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """Two seconds of hover-3 rendered to FFV1 video and to PNGs."""
    import dataclasses

    out = tmp_path_factory.mktemp("render")
    sc = dataclasses.replace(load_scenario("hover-3"), duration=2.0)
    render_dataset(sc, out / "mkv", progress=False)
    render_dataset(sc, out / "png", fmt="png", progress=False)
    return out


def decode(args):
    return main(["decode", *args, "--camera", CAMERA, "--markers", MARKERS, "--codes", CODES, "--quiet"])


def read(path):
    with open(path) as fh:
        return list(csv.reader(fh))


def test_video_and_image_folder_decode_alike(rendered, tmp_path):
    assert decode([str(rendered / "mkv" / "left.mkv"), "--fps", "60", "--out", str(tmp_path / "v.csv"),
                   "--video", str(tmp_path / "annotated.mp4")]) == 0
    assert decode([str(rendered / "png" / "left"), "--fps", "60", "--out", str(tmp_path / "i.csv")]) == 0
    video, images = read(tmp_path / "v.csv"), read(tmp_path / "i.csv")
    assert video[0] == COLUMNS and len(video) == len(images)
    # Lossless video and PNGs give the same rows; the video's times are its container's
    # stamps (Matroska: whole ms), the folder's frame / fps.
    assert [r[:1] + r[2:] for r in video] == [r[:1] + r[2:] for r in images]
    assert max(abs(float(a[1]) - float(b[1])) for a, b in zip(video[1:], images[1:])) <= 0.0005
    assert len(video) > 100
    assert {r[3] for r in video[1:]} >= {"0", "2"}  # targets of the left camera
    cap = cv2.VideoCapture(str(tmp_path / "annotated.mp4"))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 120


def test_ros2_bag_with_gaps(rendered, tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    image_t = ts.types["sensor_msgs/msg/Image"]
    header_t, time_t = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    pngs = sorted((rendered / "png" / "left").glob("*.png"))
    bag = tmp_path / "bag"
    with Writer(bag, version=8) as w:
        conn = w.add_connection("/uvdar/image", image_t.__msgtype__, typestore=ts)
        for k, f in enumerate(pngs):
            if k in (50, 51):  # two dropped frames
                continue
            img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
            ns = 10**9 + round(k * 1e9 / 60)
            msg = image_t(header=header_t(stamp=time_t(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="uv"),
                          height=480, width=752, encoding="mono8", is_bigendian=0, step=752,
                          data=img.ravel())
            w.write(conn, ns, ts.serialize_cdr(msg, image_t.__msgtype__))
    out = tmp_path / "bag.csv"
    assert decode([str(bag), "--topic", "/uvdar/image", "--fps", "60", "--out", str(out)]) == 0
    rows = read(out)
    assert len(rows) > 100
    # ``frame`` counts the frames as read; ``t`` keeps the stamps' gap (frames 50, 51 lost).
    at_50 = {float(r[1]) for r in rows[1:] if r[0] == "50"}
    assert at_50 and all(abs(t - 52 / 60) < 1e-6 for t in at_50)
    assert max(int(r[0]) for r in rows[1:]) <= 117


def test_a_folder_of_12_bit_tiffs_decodes_as_8_bit_pngs(rendered, tmp_path):
    """16-bit images holding a 12-bit camera's values (0-4095) are read at the recording's
    depth, not divided by 256 into darkness."""
    tiffs = tmp_path / "tiff"
    tiffs.mkdir()
    for f in sorted((rendered / "png" / "left").glob("*.png")):
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE).astype(np.uint16) << 4
        cv2.imwrite(str(tiffs / (f.stem + ".tiff")), img)
    assert decode([str(tiffs), "--fps", "60", "--out", str(tmp_path / "t.csv")]) == 0
    assert decode([str(rendered / "png" / "left"), "--fps", "60", "--out", str(tmp_path / "p.csv")]) == 0
    tiff_rows, png_rows = read(tmp_path / "t.csv"), read(tmp_path / "p.csv")
    assert len(png_rows) > 100 and tiff_rows == png_rows


def corrupt_video(d):
    (d / "bad.mkv").write_bytes(b"not a video")
    return d / "bad.mkv"


def empty_folder(d):
    (d / "empty").mkdir()
    return d / "empty"


@pytest.mark.parametrize(
    ("make", "extra", "match"),
    [
        (lambda d: d / "missing.mkv", [], "no such input"),
        (corrupt_video, [], "not a readable video"),
        (empty_folder, [], "folder holds no images"),
        (lambda d: d / "nothing-here", ["--topic", "/x"], "no such input"),
    ],
)
def test_bad_inputs_exit_2_with_one_line(tmp_path, capsys, make, extra, match):
    src = make(tmp_path)
    out = tmp_path / "o.csv"
    assert decode([str(src), "--fps", "60", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not out.exists() and not (tmp_path / "o.csv.partial").exists()


def test_images_without_timing_need_fps(rendered, tmp_path, capsys):
    assert decode([str(rendered / "png" / "left"), "--out", str(tmp_path / "o.csv")]) == 2
    assert "give --fps" in capsys.readouterr().err


def test_calibration_size_mismatch(rendered, tmp_path, capsys):
    small = tmp_path / "small"
    small.mkdir()
    for f in sorted((rendered / "png" / "left").glob("*.png"))[:3]:
        cv2.imwrite(str(small / f.name), cv2.resize(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), (376, 240)))
    assert decode([str(small), "--fps", "60", "--out", str(tmp_path / "o.csv")]) == 2
    assert "does not match the calibration" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()


def test_mask_hides_part_of_the_image(rendered, tmp_path):
    mask = np.zeros((480, 752), np.uint8)  # everything masked: nothing decoded
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    assert decode([str(rendered / "png" / "left"), "--fps", "60", "--out", str(tmp_path / "m.csv"),
                   "--mask", str(tmp_path / "mask.png")]) == 0
    assert len(read(tmp_path / "m.csv")) == 1  # the header only
