"""Fast analytic renderer of UV camera frames: blinking LEDs as physically motivated blobs.

Per LED and frame: project it through the camera model at several instants of
the exposure (motion blur), weight by its emission cone ``max(0, cos a)^m`` and
the inverse square of its distance, by the exposure time and by its blink state
at each instant (with the LED clock's offset), spread it with a point-spread
function (pixel-integrated Gaussian core plus a wide blooming halo), add
Poisson-like shot noise, on top of a UV background (sky brighter than the
ground, from each pixel's elevation) with read and shot noise, and saturate to
8 bits. Lines of sight are tested against MAV hubs, obstacles and the ground.

Frames are ``(height, width)`` uint8. Units: metres, seconds; intensities in
digital numbers (DN). Deterministic for a given seed. The geometry of a batch of
frames is computed in one vectorised pass (``render_batch``), which is what makes
the renderer fast enough for closed loops; ``render`` is a batch of one.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from synth_data import occlusion, psf
from synth_data.core import Frame, LedTruth
from synth_data.scene import Scene
from uvdar.camera import MountedCamera
from uvdar.sparse import SparseFrame

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class SensorParams:
    """Photometry of the UV camera and its LEDs (defaults: mvBlueFOX behind a UV filter)."""

    exposure: float = 1e-3  # s
    led_flux: float = 7.0e4  # DN collected from an on-axis LED at 1 m per ms of exposure
    emission_exponent: float = 1.0  # m of the cone max(0, cos a)^m (uvdar_core simulation: 1)
    psf_sigma: float = 0.7  # px, core of the point-spread function
    halo_sigma: float = 3.0  # px, blooming halo
    halo_fraction: float = 0.02  # of the flux in the halo
    sky_level: float = 14.0  # DN per ms, sky above the horizon
    ground_level: float = 5.0  # DN per ms, below it
    horizon_softness: float = 0.08  # sine of elevation over which sky turns to ground
    read_noise: float = 1.5  # DN
    gain: float = 0.5  # DN per electron: shot-noise variance = gain x signal
    subsamples: int = 4  # instants per exposure for motion blur and blink edges

    def __post_init__(self) -> None:
        for name in ("exposure", "led_flux", "psf_sigma", "halo_sigma", "horizon_softness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SensorParams.{name} must be positive, got {getattr(self, name)}")
        for name in ("emission_exponent", "sky_level", "ground_level", "read_noise", "gain"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SensorParams.{name} must be non-negative")
        if not 0 <= self.halo_fraction < 1:
            raise ValueError("SensorParams.halo_fraction must be in [0, 1)")
        if self.subsamples < 1:
            raise ValueError("SensorParams.subsamples must be at least 1")

    @property
    def exposure_ms(self) -> float:
        return self.exposure * 1e3


@dataclass(frozen=True, eq=False)
class Sources:
    """Point light sources in ``f`` frames, sampled at ``s`` instants of each exposure."""

    uv: Vec  # (f, n, s, 2) px, NaN where not imaged
    flux: Vec  # (f, n, s) DN collected per instant (already divided by s)


@dataclass(frozen=True, eq=False)
class LedGeometry:
    """The scene's ``n`` LEDs in ``f`` frames at ``t = 1+s`` instants (mid-exposure first)."""

    pos: Vec  # (f,t,n,3) m, world
    xyz: Vec  # (f,t,n,3) m, camera frame
    uv: Vec  # (f,t,n,2) px, NaN where not imaged
    on: NDArray[np.bool_]  # (f,t,n)
    facing: NDArray[np.bool_]  # (f,t,n) the emission cone faces the camera
    cos_a: Vec  # (f,t,n) cosine between each LED's axis and its line of sight to the camera
    dist: Vec  # (f,t,n) m, camera to LED
    flux: Vec  # (f,t,n) DN per sub-sample instant if nothing occludes (slot 0 is mid-exposure)
    centres: Vec  # (f,t,m,3) m, the targets' hubs


BLOCK = 16  # px, side of the blocks of a sparse frame


@njit(cache=True)
def _wrap16(x: int) -> int:
    return ((x + 32768) & 0xFFFF) - 32768


@njit(cache=True)
def _noisy_pixel(noise: int, sigma4: int, bg64: int) -> int:
    """One pixel of ``_noisy_background``: (16 N)(4 sigma) + 64 bg + 32 in int16 (wrapping as
    numpy's int16 does), >> 6, clipped to 0-255."""
    x = _wrap16(_wrap16(np.int64(noise) * np.int64(sigma4)) + np.int64(bg64)) >> 6
    return min(max(x, 0), 255)


@njit(cache=True)
def _noisy_values(noise: NDArray[np.int16], offset: int, vs: NDArray[np.int64], us: NDArray[np.int64],
                  sigma4: NDArray[np.int16], bg64: NDArray[np.int16], out: NDArray[np.uint8]) -> None:
    """``out[i]`` = ``_noisy_background``'s pixel at row ``vs[i]``, column ``us[i]``."""
    w = sigma4.shape[1]
    for i in range(len(vs)):
        v, u = vs[i], us[i]
        out[i] = _noisy_pixel(noise[offset + v * w + u], sigma4[v, u], bg64[v, u])


@njit(cache=True)
def _noisy_grid(noise: NDArray[np.int16], offset: int, v0: int, u0: int, step: int, sigma4: NDArray[np.int16],
                bg64: NDArray[np.int16], out: NDArray[np.uint8]) -> None:
    """``_noisy_values`` on the grid ``out`` ``(m0, m1)`` of rows ``v0 + step i``, columns
    ``u0 + step j``, row by row."""
    m0, m1 = out.shape
    w = sigma4.shape[1]
    for i in range(m0):
        v = v0 + step * i
        row = offset + v * w
        for j in range(m1):
            u = u0 + step * j
            out[i, j] = _noisy_pixel(noise[row + u], sigma4[v, u], bg64[v, u])


@njit(cache=True)
def _noisy_blocks(noise: NDArray[np.int16], offsets: NDArray[np.int64], rows: NDArray[np.int64],
                  cols: NDArray[np.int64], sigma4: NDArray[np.int16], bg64: NDArray[np.int16],
                  out: NDArray[np.uint8]) -> None:
    """``out[k]`` ``(b, b)`` = ``_noisy_background``'s pixels of block ``k`` (block row
    ``rows[k]``, column ``cols[k]``) of the frame whose noise starts at ``offsets[k]``; a
    block's part beyond the frame's edge repeats the edge pixel (it is ignored)."""
    h, w = sigma4.shape
    b = out.shape[1]
    for k in range(out.shape[0]):
        for i in range(b):
            v = min(rows[k] * b + i, h - 1)
            row = offsets[k] + v * w
            for j in range(b):
                u = min(cols[k] * b + j, w - 1)
                out[k, i, j] = _noisy_pixel(noise[row + u], sigma4[v, u], bg64[v, u])


@dataclass(frozen=True, eq=False)
class NoisyBase:
    """The analytic background of one frame with its read and shot noise, at any pixels: the
    values ``_noisy_background`` writes there (the same fixed-point arithmetic, int16)."""

    noise: NDArray[np.int16]  # the renderer's unit noise x 16 (2 h w,)
    offset: int  # where the frame's window of it starts
    bg64: NDArray[np.int16]  # (h,w) background in 1/64 DN, + 32
    sigma4: NDArray[np.int16]  # (h,w) noise sigma in 1/4 DN
    peak: int  # DN, the highest value it takes at any pixel

    def __call__(self, vs: NDArray[np.int64], us: NDArray[np.int64]) -> NDArray[np.uint8]:
        vs, us = np.broadcast_arrays(np.asarray(vs, np.int64), np.asarray(us, np.int64))
        out = np.empty(vs.shape, np.uint8)
        _noisy_values(self.noise, self.offset, np.ascontiguousarray(vs).reshape(-1),
                      np.ascontiguousarray(us).reshape(-1), self.sigma4, self.bg64, out.reshape(-1))
        return out

    def grid(self, v0: int, u0: int, step: int, count: tuple[int, int]) -> NDArray[np.uint8]:
        """Its values on a regular grid (``SparseFrame.at_grid``)."""
        out = np.empty(count, np.uint8)
        _noisy_grid(self.noise, self.offset, v0, u0, step, self.sigma4, self.bg64, out)
        return out

    @staticmethod
    def peak_of(bg64: NDArray[np.int16], sigma4: NDArray[np.int16]) -> int:
        """The highest value over all pixels and noise draws (|noise| <= 128); 255 where the
        int16 sum could wrap."""
        top = 128 * sigma4.astype(np.int32) + bg64
        if top.size == 0:
            return 0
        if int(top.max()) > np.iinfo(np.int16).max:
            return 255
        return int(np.clip(int(top.max()) >> 6, 0, 255))


def camera_pose(scene: Scene, cam: MountedCamera, t: Vec) -> tuple[Vec, Vec]:
    """World rotation ``(T,3,3)`` (camera axes as columns) and centre ``(T,3)`` of a rig camera."""
    p, R = scene.observer.pose(t)
    return R @ cam.R_body_cam, p + R @ cam.t_body_cam


def line_of_sight(scene: Scene, origins: Vec, ends: Vec) -> NDArray[np.bool_]:
    """Per segment ``(n,)``: is the line from ``origins`` to ``ends`` clear of obstacles and ground?"""
    blocked = occlusion.blocked_by_ground(origins, ends, scene.ground_z)
    blocked |= occlusion.blocked_by_cylinders(origins, ends, scene.obstacles.cylinders)
    blocked |= occlusion.blocked_by_boxes(origins, ends, scene.obstacles.boxes)
    return ~blocked


def clear_sight(scene: Scene, cameras: Vec, leds: Vec, hubs: Vec, need: NDArray[np.bool_] | None = None
                ) -> NDArray[np.bool_]:
    """Per frame and LED ``(f, n)``: is the line from the frame's camera ``cameras`` ``(f,3)``
    to the LED ``leds`` ``(f,n,3)`` clear of obstacles, the ground and the targets' hubs
    (``hubs`` ``(f,m,3)``, the scene's LED owners)? ``need``: the LEDs whose answer is wanted
    (the others' hub test is skipped)."""
    n_f, n = leds.shape[:2]
    clear = line_of_sight(scene, np.repeat(cameras, n, axis=0), leds.reshape(-1, 3)).reshape(n_f, n)
    owner = scene.led_table()[0]
    return clear & ~occlusion.blocked_by_hubs(cameras, leds, hubs, owner, scene.hub_radius, need)


class AnalyticRenderer:
    """Renders a scene into the frames of one rig camera, fast enough for closed loops."""

    name = "analytic"

    def __init__(self, scene: Scene, camera: MountedCamera, sensor: SensorParams | None = None,
                 seed: int | np.random.Generator = 0, bg_grid: int = 8) -> None:
        self.scene = scene
        self.camera = camera
        self.sensor = sensor or SensorParams()
        self.rng = np.random.default_rng(seed)
        model = camera.model
        self.height, self.width = model.height, model.width
        hw = self.height * self.width
        # Unit normal noise x 16 in int16; each frame reads a random contiguous window of it.
        self._noise = np.round(np.clip(self.rng.standard_normal(2 * hw), -8, 8) * 16.0).astype(np.int16)
        gu = np.linspace(0, self.width - 1, int(np.ceil(self.width / bg_grid)) + 1)
        gv = np.linspace(0, self.height - 1, int(np.ceil(self.height / bg_grid)) + 1)
        uu, vv = np.meshgrid(gu, gv)
        rays = model.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
        self._bg_rays = np.nan_to_num(rays).reshape(len(gv), len(gu), 3)
        self._bg_key: tuple | None = None
        self._bg64 = np.zeros((self.height, self.width), np.int16)
        self._sigma4 = np.zeros((self.height, self.width), np.int16)
        self._bg_peak = 0
        self._sun: NDArray[np.uint8] | None = None
        owner, led = scene.led_table()
        self._led = led
        self._target_id = np.array([t.target for t in scene.targets], dtype=np.int64)[owner]

    # --- background ------------------------------------------------------------------

    def _background(self, up_cam: Vec, key: tuple[float, ...] | None = None) -> None:
        """Cache the background and noise sigma for the world's up direction in the camera
        (``key``: that direction rounded to 3 decimals, where the caller has it)."""
        key = tuple(np.round(up_cam, 3).tolist()) if key is None else key
        if key == self._bg_key:
            return
        s = self.sensor
        sin_el = self._bg_rays @ up_cam
        sky = 0.5 * (1.0 + np.tanh(sin_el / s.horizon_softness))
        level = (s.ground_level + (s.sky_level - s.ground_level) * sky) * s.exposure_ms
        self.set_background(cv2.resize(level.astype(np.float32), (self.width, self.height),
                                       interpolation=cv2.INTER_LINEAR))
        self._bg_key = key

    def set_background(self, level: NDArray[np.float32]) -> None:
        """Use ``level`` ``(h,w)`` (DN over the exposure) as the background of the next frames."""
        s = self.sensor
        # Fixed point in int16, 1/64 DN: (16 N)(4 sigma) + 64 bg + 32 (to round), >> 6.
        # Levels above 400 DN saturate anyway and are clamped there to stay in int16.
        level = np.minimum(level, 400.0)
        sigma = np.minimum(np.sqrt(s.read_noise**2 + s.gain * level), 24.0)
        self._bg64 = np.round(level * 64.0 + 32.0).astype(np.int16)
        self._sigma4 = np.round(sigma * 4.0).astype(np.int16)
        self._bg_peak = NoisyBase.peak_of(self._bg64, self._sigma4)
        self._bg_key = None

    def _noisy_background(self, out: NDArray[np.uint8], work: NDArray[np.int16]) -> None:
        """Write background plus read and shot noise into ``out`` ``(h,w)``."""
        hw = self.height * self.width
        off = int(self.rng.integers(0, hw))
        noise = self._noise[off:off + hw].reshape(self.height, self.width)
        np.multiply(noise, self._sigma4, out=work)
        np.add(work, self._bg64, out=work)
        np.right_shift(work, 6, out=work)
        np.clip(work, 0, 255, out=work)
        out[...] = work

    # --- sources ---------------------------------------------------------------------

    def exposure_times(self, t: ArrayLike) -> Vec:
        """Per frame ``(f, 1+s)``: mid-exposure ``t`` then the sensor's ``s`` sub-sample instants."""
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        n_sub = self.sensor.subsamples
        offsets = np.concatenate([[0.0], ((np.arange(n_sub) + 0.5) / n_sub - 0.5) * self.sensor.exposure])
        return tt[:, None] + offsets[None, :]

    def led_geometry(self, times: Vec, R_wc: Vec, c_w: Vec, lit_only: bool = False) -> LedGeometry:
        """Where the scene's LEDs are and what they would deposit, ignoring occlusion.

        ``times`` ``(f, 1+s)`` from ``exposure_times``; ``R_wc`` ``(f, 1+s, 3, 3)`` and ``c_w``
        ``(f, 1+s, 3)`` the camera poses then. With ``lit_only``, pixels only at the sub-sample
        instants of the frames in which an LED shines towards the camera at some instant (NaN
        elsewhere, and at mid-exposure): all that its light needs, not its truth.
        """
        return _camera(_led_geometry([self], times, R_wc[None], c_w[None], lit_only), 0)

    def led_truths(self, times: Vec, geo: LedGeometry, visible: NDArray[np.bool_]) -> list[LedTruth]:
        """Per frame truth from the geometry and a ``(f, n)`` visibility."""
        return [
            LedTruth(target=self._target_id, led=self._led, xyz=geo.xyz[k, 0], uv=geo.uv[k, 0],
                     on=geo.on[k, 0], visible=visible[k], code=self.scene.code_of(times[k, 0]),
                     flux=geo.flux[k, 1:].sum(axis=0) * visible[k])
            for k in range(len(times))
        ]

    def led_sources(self, times: Vec, R_wc: Vec, c_w: Vec, truth: bool = True
                    ) -> tuple[Sources, list[LedTruth] | list[None]]:
        """The scene's LEDs as light sources in ``f`` frames, and each frame's truth (None
        without ``truth``)."""
        sources, truths = _led_sources([self], times, R_wc[None], c_w[None], truth)
        return Sources(uv=sources.uv[0], flux=sources.flux[0]), truths[0]

    def glint_sources(self, R_wc: Vec, c_w: Vec) -> Sources:
        """Static glints (reflections) as sources ``(f,k,1)`` for camera poses ``(f,3,3)``, ``(f,3)``."""
        d = self.scene.distractors
        n_f, k = len(R_wc), len(d.glints)
        rel = d.glints[None, :, :3] - c_w[:, None, :]  # (f,k,3)
        xyz = np.einsum("fji,fkj->fki", R_wc, rel)
        uv = self.camera.model.project(xyz.reshape(-1, 3)).reshape(n_f, k, 2)
        clear = line_of_sight(self.scene, np.repeat(c_w, k, axis=0),
                              np.tile(d.glints[:, :3], (n_f, 1))).reshape(n_f, k)
        flux = d.glints[None, :, 3] * self.sensor.exposure_ms / np.maximum(np.sum(rel**2, axis=2), 1e-6)
        flux = np.where(clear & np.isfinite(uv[..., 0]), flux, 0.0)
        return Sources(uv[:, :, None, :], flux[:, :, None])

    def sun_pixels(self, R_wc: Vec) -> Vec:
        """Pixel ``(f,2)`` of the sun's centre for camera rotations ``(f,3,3)``; NaN out of view."""
        sun = np.einsum("fji,j->fi", R_wc, np.asarray(self.scene.distractors.sun_direction, float))
        return self.camera.model.project(sun * 1e4)

    def _sun_sprite(self) -> NDArray[np.uint8]:
        """The sun's disc through the PSF, in DN (saturated inside), drawn once and reused."""
        if self._sun is None:
            d = self.scene.distractors
            sigma = d.sun_radius_px / 2.0
            r = int(np.ceil(4 * sigma)) + 2
            g = psf.pixel_gaussian(np.zeros(1), np.array([-r]), 2 * r + 1, sigma)[0]
            sprite = np.outer(g, g) * d.sun_flux * self.sensor.exposure_ms
            self._sun = np.clip(np.round(sprite), 0, 255).astype(np.uint8)
        return self._sun

    def _draw_sun(self, image: NDArray[np.uint8], uv: Vec) -> None:
        """Saturating add of the sun sprite centred at ``uv`` (its shot noise is not modelled:
        the disc saturates)."""
        if not np.isfinite(uv).all():
            return
        sprite = self._sun_sprite()
        r = sprite.shape[0] // 2
        c, v = int(round(uv[0])), int(round(uv[1]))
        r0, r1 = max(v - r, 0), min(v + r + 1, self.height)
        c0, c1 = max(c - r, 0), min(c + r + 1, self.width)
        if r0 >= r1 or c0 >= c1:
            return
        roi = image[r0:r1, c0:c1]
        cv2.add(roi, sprite[r0 - v + r:r1 - v + r, c0 - c + r:c1 - c + r], dst=roi)

    # --- drawing ---------------------------------------------------------------------

    def _deposits(self, src: Sources, sigma: float, halo: bool) -> tuple[NDArray[np.int64], Vec] | None:
        """What the sources' PSFs (with shot noise) add to the frames: flat pixel indices
        ``f * h * w + row * w + column`` (sorted, unique) and the DN each receives; None if nothing."""
        return psf.deposits(self.sensor, src.uv[None], src.flux[None], sigma, halo, (self.height, self.width),
                            [self.rng])[0]

    def _splat(self, images: NDArray[np.uint8], src: Sources, sigma: float, halo: bool) -> None:
        """Add the sources' PSFs (and shot noise) into the ``(f,h,w)`` images in place."""
        drawn = self._deposits(src, sigma, halo)
        if drawn is not None:
            flat = images.reshape(-1)
            flat[drawn[0]] = np.clip(flat[drawn[0]] + np.round(drawn[1]), 0, 255).astype(np.uint8)

    def render_batch(self, t: ArrayLike, sparse: bool = False, truth: bool = True) -> list[Frame]:
        """Frames whose exposures are centred at the times ``t`` ``(f,)`` (s). With ``sparse``,
        each image is a ``SparseFrame``: only the blocks light was drawn into, over the noisy
        background that fills the rest of the dense frame; its pixels are those of the dense
        render (same seed), and no full-frame pass is made (a scene with the sun is drawn dense).
        Without ``truth`` the frames carry none (a closed loop reads only the pixels)."""
        if sparse and self.scene.distractors.sun_direction is not None:
            return [replace(f, image=SparseFrame.whole(f.image)) for f in self.render_batch(t, truth=truth)]
        times = self.exposure_times(t)
        n_f, n_t = times.shape
        R_wc, c_w = camera_pose(self.scene, self.camera, times.ravel())
        R_wc, c_w = R_wc.reshape(n_f, n_t, 3, 3), c_w.reshape(n_f, n_t, 3)
        if not sparse:
            images = np.empty((n_f, self.height, self.width), np.uint8)
            work = np.empty((self.height, self.width), np.int16)
            for k in self._frame_backgrounds(R_wc):
                self._noisy_background(images[k], work)
        else:
            bases = self._bases(R_wc)
        sources, truths = self.led_sources(times, R_wc, c_w, truth)
        glints = self.glint_sources(R_wc[:, 0], c_w[:, 0]) if len(self.scene.distractors.glints) else None
        if sparse:
            drawn = [self._deposits(sources, self.sensor.psf_sigma, halo=True)]
            if glints is not None:
                drawn.append(self._deposits(glints, self.sensor.psf_sigma * 1.5, halo=False))
            frames = self._sparse_frames(bases, [d for d in drawn if d is not None])
        else:
            self._splat(images, sources, self.sensor.psf_sigma, halo=True)
            if glints is not None:
                self._splat(images, glints, self.sensor.psf_sigma * 1.5, halo=False)
            if self.scene.distractors.sun_direction is not None:
                for image, uv in zip(images, self.sun_pixels(R_wc[:, 0])):
                    self._draw_sun(image, uv)
            frames = list(images)
        return [Frame(image=frames[k], truth=truths[k], t=float(times[k, 0]), camera=self.camera.name)
                for k in range(n_f)]

    def _bases(self, R_wc: Vec) -> list[NoisyBase]:
        """The noisy background of each frame ``(f,)`` of camera rotations ``R_wc`` ``(f, 1+s,
        3, 3)``: a window of the noise drawn per frame, as ``_noisy_background`` draws it."""
        return [NoisyBase(self._noise, int(self.rng.integers(0, self.height * self.width)), self._bg64,
                          self._sigma4, self._bg_peak) for _ in self._frame_backgrounds(R_wc)]

    def _frame_backgrounds(self, R_wc: Vec) -> Iterator[int]:
        """Each frame's index in turn, its background set for the world's up direction in the
        camera at mid-exposure (``R_wc`` ``(f, 1+s, 3, 3)``: that is R_wc^T e_z)."""
        ups = R_wc[:, 0, 2, :]
        for k, key in enumerate(map(tuple, np.round(ups, 3).tolist())):
            if key != self._bg_key:
                self._background(ups[k], key)
            yield k

    def _sparse_frames(self, bases: list[NoisyBase], drawn: list[tuple[NDArray[np.int64], Vec]]
                       ) -> list[SparseFrame]:
        """One ``SparseFrame`` per base: the blocks that ``drawn`` (``_deposits``' outputs, added
        in turn with saturation, as ``_splat`` adds them) reaches, over the frame's base."""
        h, w, b = self.height, self.width, BLOCK
        gr, gc = -(-h // b), -(-w // b)
        per_frame = gr * gc
        idx = np.concatenate([d[0] for d in drawn]) if drawn else np.zeros(0, np.int64)
        f, pix = np.divmod(idx, h * w)
        r, c = np.divmod(pix, w)
        keys = np.unique(f * per_frame + (r // b) * gc + c // b)  # sorted: by frame, raster order
        bf, rest = np.divmod(keys, per_frame)
        br, bc = np.divmod(rest, gc)
        pixels = np.empty((len(keys), b, b), np.uint8)
        bounds = np.searchsorted(bf, np.arange(len(bases) + 1))
        offsets = np.array([base.offset for base in bases], np.int64)
        if all(base.bg64 is bases[0].bg64 and base.sigma4 is bases[0].sigma4 for base in bases):
            _noisy_blocks(self._noise, offsets[bf], br, bc, bases[0].sigma4, bases[0].bg64, pixels)
        else:  # the background changed within the batch
            for k, base in enumerate(bases):
                lo, hi = bounds[k], bounds[k + 1]
                _noisy_blocks(self._noise, offsets[bf[lo:hi]], br[lo:hi], bc[lo:hi], base.sigma4, base.bg64,
                              pixels[lo:hi])
        flat = pixels.reshape(-1)
        for uniq, add in drawn:
            f, pix = np.divmod(uniq, h * w)
            r, c = np.divmod(pix, w)
            slot = np.searchsorted(keys, f * per_frame + (r // b) * gc + c // b)
            at = slot * (b * b) + (r % b) * b + c % b
            flat[at] = np.clip(flat[at] + np.round(add), 0, 255).astype(np.uint8)
        return [SparseFrame((h, w), b, br[bounds[k]:bounds[k + 1]], bc[bounds[k]:bounds[k + 1]],
                            pixels[bounds[k]:bounds[k + 1]], base, base.peak)
                for k, base in enumerate(bases)]

    def render(self, t: float) -> Frame:
        """The frame whose exposure is centred at ``t`` (s)."""
        return self.render_batch([t])[0]


# --- many cameras at once ---------------------------------------------------------------
# A swarm's closed loop renders every camera of every MAV at each step: the renderers below
# compute the geometry and the PSFs of many cameras in one pass (leading axis: the camera),
# each camera's random draws from its own stream in the order ``render_batch`` makes them, so
# that each camera's frames are those it renders alone, bit for bit. ``render_batch`` itself
# is the pass over one camera.

_CHUNK_POINTS = 1 << 16  # LED instants per pass over many cameras (about 1.5 MB per array: in cache)


def _camera(geo: LedGeometry, c: int) -> LedGeometry:
    """Camera ``c``'s geometry of a pass over many cameras."""
    return LedGeometry(**{k: getattr(geo, k)[c] for k in LedGeometry.__dataclass_fields__})


def _led_geometry(renderers: list[AnalyticRenderer], times: Vec, R_wc: Vec, c_w: Vec,
                  lit_only: bool) -> LedGeometry:
    """``AnalyticRenderer.led_geometry`` of ``c`` cameras that share a sensor, a camera model
    and the LED count of their scenes: every field with a leading camera axis; ``R_wc``
    ``(c, f, 1+s, 3, 3)``, ``c_w`` ``(c, f, 1+s, 3)``."""
    s = renderers[0].sensor
    n_f, n_t = times.shape
    worlds = [r.scene.leds_world(times.ravel()) for r in renderers]
    n = worlds[0][0].shape[1]
    pos = np.stack([w[0] for w in worlds]).reshape(-1, n_f, n_t, n, 3)
    axes = np.stack([w[1] for w in worlds]).reshape(-1, n_f, n_t, n, 3)
    on = np.stack([w[2] for w in worlds]).reshape(-1, n_f, n_t, n)
    centres = np.stack([w[3] for w in worlds]).reshape(len(worlds), n_f, n_t, -1, 3)
    rel = pos - c_w[..., None, :]
    xyz = rel @ R_wc  # R_wc^T rel, per LED
    # Sums over the 3 components written out: the same additions as np.sum's, in order,
    # without a reduction over a short axis.
    sq = rel * rel
    dist = np.sqrt(sq[..., 0] + sq[..., 1] + sq[..., 2])
    dot = axes * rel
    cos_a = -(dot[..., 0] + dot[..., 1] + dot[..., 2]) / np.maximum(dist, 1e-9)
    facing = cos_a > 0
    model = renderers[0].camera.model
    if lit_only:
        c_i, f_i, l_i = np.nonzero((on[:, :, 1:] & facing[:, :, 1:]).any(axis=2))
        uv = np.full(xyz.shape[:-1] + (2,), np.nan)
        lit = model.project(xyz[c_i, f_i, 1:, l_i].reshape(-1, 3))
        uv[c_i, f_i, 1:, l_i] = lit.reshape(len(f_i), n_t - 1, 2)
    else:
        uv = model.project(xyz.reshape(-1, 3)).reshape(xyz.shape[:-1] + (2,))
    cone = np.where(facing, np.maximum(cos_a, 0.0) ** s.emission_exponent, 0.0)
    flux = (s.led_flux * s.exposure_ms / s.subsamples) * cone / np.maximum(dist, 1e-3) ** 2
    flux = np.where(on & facing & np.isfinite(uv[..., 0]), flux, 0.0)
    return LedGeometry(pos=pos, xyz=xyz, uv=uv, on=on, facing=facing, cos_a=cos_a, dist=dist, flux=flux,
                       centres=centres)


def _led_sources(renderers: list[AnalyticRenderer], times: Vec, R_wc: Vec, c_w: Vec, truth: bool
                 ) -> tuple[Sources, list[list[LedTruth] | list[None]]]:
    """``AnalyticRenderer.led_sources`` of cameras as for ``_led_geometry`` whose scenes also
    share their occluders: sources with a leading camera axis, truths per camera."""
    geo = _led_geometry(renderers, times, R_wc, c_w, lit_only=not truth)
    n_c, n_f, _, n = geo.flux.shape
    # Occluders do not move noticeably within one exposure: test at mid-exposure only.
    need = None if truth else (geo.flux[:, :, 1:] > 0).any(axis=2).reshape(n_c * n_f, n)  # only the lit LEDs'
    clear = clear_sight(renderers[0].scene, c_w[:, :, 0].reshape(-1, 3), geo.pos[:, :, 0].reshape(-1, n, 3),
                        geo.centres[:, :, 0].reshape(n_c * n_f, -1, 3), need).reshape(n_c, n_f, n)
    flux = geo.flux * clear[:, :, None, :]
    sources = Sources(uv=np.swapaxes(geo.uv[:, :, 1:], 2, 3), flux=np.swapaxes(flux[:, :, 1:], 2, 3))
    if not truth:
        return sources, [[None] * n_f for _ in renderers]
    visible = clear & geo.facing[:, :, 0] & np.isfinite(geo.uv[:, :, 0, :, 0])
    truths = [r.led_truths(times, _camera(geo, c), visible[c]) for c, r in enumerate(renderers)]
    return sources, truths


def _pass_key(r: AnalyticRenderer) -> tuple | None:
    """What cameras rendered in one pass share (one sensor, camera model and frame size;
    scenes of as many LEDs on the same vehicles' layout, the same occluders); None for a camera
    drawn alone (its scene has the sun or glints)."""
    sc_ = r.scene
    if sc_.distractors.sun_direction is not None or len(sc_.distractors.glints):
        return None
    return (r.sensor, id(r.camera.model), sc_.led_table()[0].tobytes(), sc_.obstacles.cylinders.tobytes(),
            sc_.obstacles.boxes.tobytes(), sc_.ground_z, sc_.hub_radius)


def render_many(renderers: list[AnalyticRenderer], t: ArrayLike, truth: bool = False) -> list[list[Frame]]:
    """``[r.render_batch(t, sparse=True, truth=truth) for r in renderers]``, the same frames bit
    for bit, with the geometry, the occlusion and the PSFs of many cameras computed together
    (in passes whose arrays stay in cache): every camera of every MAV of a swarm at a step. Cameras
    pass together where they share a sensor, a camera model and occluders; a camera whose
    scene has the sun or glints is rendered alone."""
    out: list[list[Frame] | None] = [None] * len(renderers)
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(renderers):
        key = _pass_key(r)
        if key is None:
            out[i] = r.render_batch(t, sparse=True, truth=truth)
        else:
            groups.setdefault(key, []).append(i)
    for members in groups.values():
        first = renderers[members[0]]
        times = first.exposure_times(t)
        n_f, n_t = times.shape
        per = max(1, _CHUNK_POINTS // max(1, n_f * n_t * first.scene.n_leds))
        for lo in range(0, len(members), per):
            rows = members[lo:lo + per]
            chunk = [renderers[i] for i in rows]
            poses = [camera_pose(r.scene, r.camera, times.ravel()) for r in chunk]
            R_wc = np.stack([p[0] for p in poses]).reshape(len(chunk), n_f, n_t, 3, 3)
            c_w = np.stack([p[1] for p in poses]).reshape(len(chunk), n_f, n_t, 3)
            bases = [r._bases(R_wc[c]) for c, r in enumerate(chunk)]
            sources, truths = _led_sources(chunk, times, R_wc, c_w, truth)
            drawn = psf.deposits(first.sensor, sources.uv, sources.flux, first.sensor.psf_sigma, True,
                                 (first.height, first.width), [r.rng for r in chunk])
            for c, (i, r) in enumerate(zip(rows, chunk)):
                frames = r._sparse_frames(bases[c], [] if drawn[c] is None else [drawn[c]])
                out[i] = [Frame(image=frames[k], truth=truths[c][k], t=float(times[k, 0]),
                                camera=r.camera.name) for k in range(n_f)]
    return out
