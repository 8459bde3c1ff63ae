"""Small scenes built in code, and a blob finder that measures rendered LEDs."""

from __future__ import annotations

import cv2
import numpy as np

from synth_data import scene as sc
from synth_data.analytic import SensorParams
from synth_data.core import Frame
from uvdar.camera import default_rig
from uvdar.markers import CodeBook, CodeSet, LedLayout

ALWAYS_ON = CodeSet(bits=(np.ones(4, bool), np.ones(4, bool), np.ones(4, bool),
                          np.zeros(4, bool)), bit_rate=60.0)
QUIET = SensorParams(read_noise=0.0, gain=0.0, sky_level=0.0, ground_level=0.0, halo_fraction=0.0)


def one_led_layout(yaw: float = -np.pi / 2) -> LedLayout:
    """A single LED 0.15 m to the MAV's right (outside its hub), pointing along ``yaw``
    (default: towards -y, the observer of ``simple_scene``)."""
    return LedLayout.from_angles([[0.0, -0.15, 0.0]], [0.0], [yaw], [0])


def simple_scene(targets: list[tuple[tuple[float, float, float], float]],
                 obstacles: sc.Obstacles | None = None, codes: CodeSet = ALWAYS_ON,
                 hub_radius: float = 0.1) -> sc.Scene:
    """Observer at (0, 0, 3) facing +x; one-LED targets at the given (position, LED yaw)."""
    tg = tuple(sc.Target(target=i, trajectory=sc.Static(pos), layout=one_led_layout(yaw))
               for i, (pos, yaw) in enumerate(targets))
    return sc.Scene(observer=sc.Static((0.0, 0.0, 3.0)), rig=default_rig(), targets=tg,
                    codebook=CodeBook(codes, predator_target=None),
                    obstacles=obstacles or sc.Obstacles(), hub_radius=hub_radius)


def blob_centroids(image: np.ndarray, threshold: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intensity-weighted centroids ``(k,2)`` (u, v) of blobs above ``threshold``, their
    label image and summed intensities above the median background."""
    bg = float(np.median(image))
    mask = (image > threshold).astype(np.uint8)
    n, labels = cv2.connectedComponents(mask, connectivity=8)
    w = np.clip(image.astype(np.float64) - bg, 0, None) * (labels > 0)
    idx = labels.ravel()
    sums = np.bincount(idx, weights=w.ravel(), minlength=n)
    vv, uu = np.indices(image.shape)
    cu = np.bincount(idx, weights=(w * uu).ravel(), minlength=n)
    cv = np.bincount(idx, weights=(w * vv).ravel(), minlength=n)
    cent = np.column_stack([cu, cv])[1:] / np.maximum(sums[1:, None], 1e-9)
    return cent, labels, sums[1:]


def lit_led_blobs(frame: Frame, threshold: int):
    """Truth pixels ``(k,2)`` of the lit, visible LEDs, blob centroids, and the blob label
    (0: none) under each LED."""
    tr = frame.truth
    sel = np.nonzero(tr.on & tr.visible)[0]
    uv = tr.uv[sel]
    cent, labels, _ = blob_centroids(frame.image, threshold)
    pix = np.round(uv).astype(int)
    return sel, uv, cent, labels[pix[:, 1], pix[:, 0]]


def led_errors(frame: Frame, threshold: int = 40, same_spot_px: float = 0.5,
               crowd_px: float = 4.0):
    """Distances (px) between each lit, visible LED's truth pixel and the centroid of the
    blob it falls in.

    LEDs at one spot (the two LEDs of an arm end) share a blob and are compared with its
    centroid together. Skipped as crowded: LEDs whose blob also holds LEDs at another
    spot (merged images), and LEDs without a blob of their own that have a lit LED at
    another spot within ``crowd_px`` (lost in its glare). Returns (errors, n_lit_visible,
    n_crowded, fluxes of the uncrowded LEDs that fall in no blob).
    """
    tr = frame.truth
    sel, uv, cent, lab = lit_led_blobs(frame, threshold)
    gap = np.linalg.norm(uv[:, None, :] - uv[None, :, :], axis=2)
    other_spot = gap > same_spot_px
    merged = np.any(other_spot & (lab[:, None] == lab[None, :]) & (lab[:, None] > 0), axis=1)
    glare = (lab == 0) & np.any(other_spot & (gap < crowd_px), axis=1)
    crowded = merged | glare
    missing = tr.flux[sel][(lab == 0) & ~crowded]
    ok = (lab > 0) & ~crowded
    errors = np.linalg.norm(uv[ok] - cent[lab[ok] - 1], axis=1)
    return errors, len(sel), int(crowded.sum()), missing


def merged_offsets(frame: Frame, threshold: int = 40) -> np.ndarray:
    """For each blob holding lit LEDs at several spots: the distance (px) from its centroid
    to the convex hull of those spots (0 inside). A merged blob's centroid lies in the
    hull of its LEDs' truth pixels when each LED is drawn where its truth says."""
    _, uv, cent, lab = lit_led_blobs(frame, threshold)
    out = []
    for comp in np.unique(lab[lab > 0]):
        spots = uv[lab == comp]
        if np.ptp(spots, axis=0).max() <= 0.5:
            continue
        out.append(_distance_to_hull(spots, cent[comp - 1]))
    return np.asarray(out)


def _distance_to_hull(points: np.ndarray, q: np.ndarray) -> float:
    from scipy.spatial import Delaunay

    try:
        if Delaunay(points).find_simplex(q) >= 0:
            return 0.0
    except Exception:  # noqa: BLE001 - collinear or too few points: segments only
        pass
    best = np.inf
    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            a, b = points[i], points[j]
            ab = b - a
            s = np.clip(np.dot(q - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
            best = min(best, float(np.linalg.norm(a + s * ab - q)))
    return best
