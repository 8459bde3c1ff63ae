"""The ``uvdar-escape decode`` command: recorded UV video, image folders and ROS bags to
target positions (``uvdar.io``)."""

from __future__ import annotations

import argparse
from pathlib import Path


def _decode(args: argparse.Namespace) -> int:
    from uvdar.camera import load
    from uvdar.decode import DecoderParams, UvdarDecoder
    from uvdar.detect import DetectParams
    from uvdar.io import decode_file, nominal_rate, open_source
    from uvdar.markers import load_codes, load_layout

    camera = load(args.camera)
    layout = load_layout(args.markers)
    source = open_source(args.input, args.topic)
    fps = nominal_rate(source, args.fps)
    codes = load_codes(args.codes, bit_rate=args.bit_rate or fps)
    mask = None
    if args.mask:
        import cv2

        mask_img = cv2.imread(args.mask, cv2.IMREAD_GRAYSCALE)
        if mask_img is None:
            raise ValueError(f"{args.mask}: not a readable mask image")
        if mask_img.shape != (camera.height, camera.width):
            raise ValueError(f"{args.mask}: mask of {mask_img.shape[1]}x{mask_img.shape[0]} px does not "
                             f"match the calibration's {camera.width}x{camera.height}")
        mask = mask_img > 0
    params = DecoderParams(detector=args.detector, threshold=args.threshold,
                           detection=DetectParams(contrast=args.contrast))
    decoder = UvdarDecoder(camera, layout, codes, fps, params, mask=mask)
    summary = decode_file(source, decoder, Path(args.out), camera_name=args.camera_name,
                          video=Path(args.video) if args.video else None, progress=not args.quiet)
    timing = "--fps" if args.fps else ("the stamps" if source.stamped else "the container")
    print(f"decoded {summary.frames} frames of {args.input}: {summary.rows} target rows -> {args.out}")
    print(f"frame interval {summary.interval * 1e3:.3f} ms (from {timing}); {summary.dropped} frames lost "
          f"in {len(summary.gaps)} gaps, {summary.repeated} repeated")
    if summary.saturated or summary.cluttered:
        print(f"{summary.saturated} frames saturated (no headroom above the background), "
              f"{summary.cluttered} cluttered (too many bright pixels): no markers read in them")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands to the ``uvdar-escape`` parser (``sim.cli``)."""
    p = sub.add_parser("decode", help="decode recorded UV video into target positions",
                       description="Find, track and identify blinking UV markers and estimate each "
                                   "target's relative position with a covariance.")
    p.add_argument("input", help="video file, image folder, or ROS1/ROS2 bag")
    p.add_argument("--camera", required=True,
                   help="calibration (OCamCalib calib_results*.txt or camera YAML)")
    p.add_argument("--markers", required=True, help="LED layout file (uvdar_core format)")
    p.add_argument("--codes", required=True, help="code file (bit sequences or frequencies)")
    p.add_argument("--fps", type=float, default=None,
                   help="nominal frame rate (default: inferred from the stamps, else the container's)")
    p.add_argument("--topic", default=None, help="image topic of a ROS bag")
    p.add_argument("--bit-rate", type=float, default=None,
                   help="bits per second of the codes (default: the frame rate, as in uvdar_core)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--video", default=None, help="annotated output video (mp4)")
    p.add_argument("--detector", choices=["blobs", "fast"], default="blobs",
                   help="connected components (default) or the real system's FAST-like ring test")
    p.add_argument("--threshold", type=int, default=50,
                   help="absolute floor of marker pixels, DN (the threshold moves with the background "
                   "above it)")
    p.add_argument("--contrast", type=int, default=36,
                   help="least rise of a marker above the local background, DN")
    p.add_argument("--camera-name", default="camera", help="value of the CSV's camera column")
    p.add_argument("--mask", default=None,
                   help="image of the camera's size: markers only where it is non-zero")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_decode)
