"""Photometric calibration of a UV camera for the analytic renderer: how bright a marker
spot can look at each distance (``uvdar.pose.Photometry``).

As one would calibrate a real camera: a MAV hovers on the camera's optical axis at a series
of distances, turned through the yaws that show its spots at every angle, and the brightest
blob the decoder's detector finds at each distance is kept. Saturation, the point-spread
function and the detector's background subtraction are all in the measurement.
"""

from __future__ import annotations

import numpy as np

from synth_data import scene as sc
from synth_data.analytic import AnalyticRenderer, SensorParams
from uvdar.camera import CameraRig, MountedCamera
from uvdar.decode import DecoderParams, UvdarDecoder
from uvdar.markers import CodeBook, CodeSet, LedLayout
from uvdar.pose import Photometry

DISTANCES = np.geomspace(0.5, 40.0, 20)  # m
# rad: an arm end's two LEDs point 90 deg apart, so 0 to 45 deg shows a spot from one LED
# head-on to both at 45 deg (sqrt 2 times the flux with a cosine cone).
YAWS = np.linspace(0.0, np.pi / 4, 4)


def calibrate_photometry(camera: MountedCamera, layout: LedLayout, codes: CodeSet,
                         sensor: SensorParams | None = None, params: DecoderParams | None = None,
                         fps: float = 60.0, frames: int = 12, seed: int = 0,
                         distances: np.ndarray = DISTANCES, slack: float = 1.1) -> Photometry:
    """The brightest blob (summed DN above the background, as ``UvdarDecoder`` detects it)
    of a MAV with ``layout`` blinking ``codes``' first target, ``distances`` m along the
    optical axis of ``camera``, over the yaws ``YAWS`` and ``frames`` frames each. Each
    distance is taken ``slack`` times farther: the summed intensity varies from frame to frame
    (shot noise, the blink edges), and the brightest of a few frames can be outdone later."""
    book = CodeBook(codes)
    rig = CameraRig((camera,))
    decoder = UvdarDecoder(camera.model, layout, codes, fps, params)
    axis = camera.R_body_cam[:, 2]
    altitude = np.array([0.0, 0.0, 20.0])  # far from the ground plane
    times = (np.arange(frames) + 1) / fps
    brightest = np.zeros(len(distances))
    for k, d in enumerate(distances):
        for yaw in YAWS:
            where = altitude + camera.t_body_cam + d * axis
            target = sc.Target(0, sc.Static(tuple(where), yaw=float(yaw)), layout, clock_offset=0.5 / fps)
            scene = sc.Scene(observer=sc.Static(tuple(altitude)), rig=rig, targets=(target,),
                             codebook=book)
            renderer = AnalyticRenderer(scene, camera, sensor, seed=seed)
            for f in renderer.render_batch(times):
                blobs = decoder.detect(f.image)
                if len(blobs):
                    brightest[k] = max(brightest[k], float(blobs.intensity.max()))
    seen = brightest > 0
    if seen.sum() < 2:
        raise ValueError("photometric calibration: the spot was seen at fewer than two distances")
    return Photometry(slack * np.asarray(distances, dtype=np.float64)[seen], brightest[seen])
