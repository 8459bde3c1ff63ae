"""The same UV scene rendered in 3D with pyrender (headless EGL), for occlusion-exact frames.

MAVs (hub, arms, one small emissive sphere per LED spot), obstacles and the
ground are meshes. Each frame renders a cube map of five 90-degree faces around
the camera (the UVDAR fisheye sees over 180 degrees, which no single
perspective view covers) with flat colours: the red channel holds the UV
albedo of sky, ground, obstacles and MAV bodies; the green channel holds the
coverage of the LED spheres (anti-aliased, depth-tested, so partly hidden LEDs
keep only their visible part). Every covered cube-map pixel becomes a point
source at the exact fisheye pixel of its viewing direction, carrying its share
of the LED's flux; the background is the albedo image remapped into the
fisheye. The sensor (PSF, blooming halo, noise, saturation) is the analytic
renderer's, so the two differ only in visibility and geometry.

It is for datasets, not for the closed loop: about a quarter of a second per frame.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from synth_data.analytic import AnalyticRenderer, SensorParams, Sources, camera_pose
from synth_data.core import Frame
from synth_data.scene import Scene
from uvdar.camera import MountedCamera

Vec = NDArray[np.float64]

# Cube faces in the OpenCV camera frame: (look, right, up) directions.
_FACES = {
    "front": ((0, 0, 1), (1, 0, 0), (0, -1, 0)),
    "right": ((1, 0, 0), (0, 0, -1), (0, -1, 0)),
    "left": ((-1, 0, 0), (0, 0, 1), (0, -1, 0)),
    "down": ((0, 1, 0), (1, 0, 0), (0, 0, 1)),
    "up": ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
}
_ALBEDO_MAX = 64.0  # DN per ms that a red value of 255 stands for


_OFFSCREEN: dict[tuple[int, int], object] = {}


def _offscreen(pyrender, width: int, height: int | None = None):
    """One EGL offscreen renderer per image size for the whole process: pyrender's EGL
    platform terminates the shared display when any renderer is deleted, which breaks
    every other one."""
    key = (width, width if height is None else height)
    if key not in _OFFSCREEN:
        _OFFSCREEN[key] = pyrender.OffscreenRenderer(*key)
    return _OFFSCREEN[key]


def _import_pyrender():
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    try:
        import pyrender
        import trimesh
    except ImportError as exc:  # pragma: no cover - a dependency of the project
        raise ImportError("the pyrender renderer needs 'pyrender' and 'trimesh' "
                          "(pip install pyrender==0.1.45 trimesh) and EGL (libegl1, "
                          "libegl-mesa0, libgl1-mesa-dri)") from exc
    return pyrender, trimesh


class PyrenderRenderer(AnalyticRenderer):
    """Renders the frames of one rig camera through a pyrender cube map."""

    name = "pyrender"

    def __init__(self, scene: Scene, camera: MountedCamera, sensor: SensorParams | None = None,
                 seed: int | np.random.Generator = 0, face_size: int = 768,
                 led_footprint_px: float = 0.8) -> None:
        super().__init__(scene, camera, sensor, seed)
        self.face_size = face_size
        self.led_footprint_px = led_footprint_px
        pyrender, trimesh = _import_pyrender()
        self._pyrender = pyrender
        s = self.sensor
        sky = min(s.sky_level / _ALBEDO_MAX, 1.0)
        self._scene3d = pyrender.Scene(bg_color=[sky, 0.0, 0.0, 1.0], ambient_light=[0, 0, 0])
        self._build_static(trimesh)
        self._build_mavs(trimesh)
        self._cam_node = self._scene3d.add(pyrender.PerspectiveCamera(yfov=np.pi / 2, aspectRatio=1.0,
                                                                       znear=0.02, zfar=500.0))
        self._renderer = _offscreen(pyrender, face_size)
        self._face_rays = self._face_directions()
        self._remap = self._atlas_maps()

    # --- the 3D scene ------------------------------------------------------------------

    def _material(self, level: float):
        value = min(max(level / _ALBEDO_MAX, 0.0), 1.0)
        return self._pyrender.MetallicRoughnessMaterial(baseColorFactor=[value, 0.0, 0.0, 1.0])

    def _build_static(self, trimesh) -> None:
        s = self.sensor
        pr = self._pyrender
        ground = trimesh.creation.box(extents=[2000.0, 2000.0, 0.02])
        ground.apply_translation([0.0, 0.0, self.scene.ground_z - 0.01])
        self._scene3d.add(pr.Mesh.from_trimesh(ground, material=self._material(s.ground_level)))
        dark = self._material(0.6 * s.ground_level)
        for x, y, r, z0, z1 in self.scene.obstacles.cylinders:
            cyl = trimesh.creation.cylinder(radius=r, height=z1 - z0, sections=48)
            cyl.apply_translation([x, y, 0.5 * (z0 + z1)])
            self._scene3d.add(pr.Mesh.from_trimesh(cyl, material=dark))
        for box in self.scene.obstacles.boxes:
            mesh = trimesh.creation.box(extents=box[3:] - box[:3])
            mesh.apply_translation(0.5 * (box[3:] + box[:3]))
            self._scene3d.add(pr.Mesh.from_trimesh(mesh, material=dark))

    def _build_mavs(self, trimesh) -> None:
        """One body (hub and arms) and one LED sphere per distinct LED position, per target."""
        pr = self._pyrender
        body = self._material(0.5 * self.sensor.ground_level)
        led_material = pr.MetallicRoughnessMaterial(baseColorFactor=[0.0, 1.0, 0.0, 1.0])
        led_mesh = pr.Mesh.from_trimesh(trimesh.creation.icosphere(subdivisions=2, radius=1.0),
                                        material=led_material)
        self._body_nodes, self._spot_nodes, self._spot_leds = [], [], []
        first = 0
        for tg in self.scene.targets:
            parts = [trimesh.creation.icosphere(subdivisions=2, radius=self.scene.hub_radius)]
            spots, members = np.unique(np.round(tg.layout.position, 6), axis=0, return_inverse=True)
            for end in spots:
                length = float(np.linalg.norm(end[:2]))
                if length > self.scene.hub_radius:
                    arm = trimesh.creation.box(extents=[length - 0.02, 0.015, 0.015])
                    arm.apply_translation([0.5 * (length - 0.02), 0.0, 0.0])
                    arm.apply_transform(trimesh.transformations.rotation_matrix(
                        np.arctan2(end[1], end[0]), [0, 0, 1]))
                    parts.append(arm)
            mesh = pr.Mesh.from_trimesh(trimesh.util.concatenate(parts), material=body)
            self._body_nodes.append(self._scene3d.add(mesh))
            for k, spot in enumerate(spots):
                self._spot_nodes.append((self._scene3d.add(led_mesh), spot))
                self._spot_leds.append(first + np.nonzero(members.ravel() == k)[0])
            first += len(tg.layout)

    # --- cube map geometry -------------------------------------------------------------

    def _face_directions(self) -> dict[str, Vec]:
        """Unit direction ``(N,N,3)`` in the camera frame of each pixel centre of each face."""
        n = self.face_size
        c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
        x, y = np.meshgrid(c, -c)  # row 0 is the top of the face
        out = {}
        for name, (look, right, up) in _FACES.items():
            d = (x[..., None] * np.asarray(right, float) + y[..., None] * np.asarray(up, float)
                 + np.asarray(look, float))
            out[name] = d / np.linalg.norm(d, axis=2, keepdims=True)
        return out

    def _atlas_maps(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """cv2.remap maps from fisheye pixels into the faces laid side by side."""
        rays = self.camera.model.unproject(self.camera.model.pixel_grid()).reshape(
            self.height, self.width, 3)
        rays = np.nan_to_num(rays)
        map_x = np.zeros(rays.shape[:2], np.float32)
        map_y = np.zeros(rays.shape[:2], np.float32)
        best = np.full(rays.shape[:2], -np.inf)
        n = self.face_size
        for i, (look, right, up) in enumerate(_FACES.values()):
            depth = rays @ np.asarray(look, float)
            take = depth > best
            with np.errstate(divide="ignore", invalid="ignore"):
                fx = (rays @ np.asarray(right, float)) / depth
                fy = (rays @ np.asarray(up, float)) / depth
            map_x[take] = ((fx[take] + 1.0) * 0.5 * n - 0.5 + i * n).astype(np.float32)
            map_y[take] = ((1.0 - fy[take]) * 0.5 * n - 0.5).astype(np.float32)
            best = np.where(take, depth, best)
        return map_x, map_y

    def _face_pose(self, R_wc: Vec, c_w: Vec, face: str) -> Vec:
        look, right, up = (np.asarray(v, float) for v in _FACES[face])
        R_cam_gl = np.column_stack([right, up, -look])  # OpenGL camera axes in the camera frame
        T = np.eye(4)
        T[:3, :3] = R_wc @ R_cam_gl
        T[:3, 3] = c_w
        return T

    # --- rendering ---------------------------------------------------------------------

    def _place(self, t: float) -> None:
        """Move MAV bodies and LED spheres to time ``t``; size LED spheres for a visible footprint."""
        _, c_w = camera_pose(self.scene, self.camera, np.array([t]))
        pix_angle = (np.pi / 2) / self.face_size
        spot_index = 0
        for node, tg in zip(self._body_nodes, self.scene.targets):
            p, R = tg.trajectory.pose(np.array([t]))
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R[0], p[0]
            node.matrix = T
            n_spots = len(np.unique(np.round(tg.layout.position, 6), axis=0))
            for spot_node, spot in self._spot_nodes[spot_index:spot_index + n_spots]:
                world = p[0] + R[0] @ spot
                radius = max(0.004, self.led_footprint_px * pix_angle * np.linalg.norm(world - c_w[0]))
                S = np.eye(4)
                S[:3, :3] = np.eye(3) * radius
                S[:3, 3] = world
                spot_node.matrix = S
            spot_index += n_spots

    def _render_faces(self, R_wc: Vec, c_w: Vec) -> dict[str, NDArray[np.uint8]]:
        flags = self._pyrender.RenderFlags.FLAT
        faces = {}
        for face in _FACES:
            self._scene3d.set_pose(self._cam_node, self._face_pose(R_wc, c_w, face))
            colour, _ = self._renderer.render(self._scene3d, flags=flags)
            faces[face] = colour
        return faces

    def render_batch(self, t: ArrayLike) -> list[Frame]:
        """Frames whose exposures are centred at the times ``t`` ``(f,)`` (s); no motion blur."""
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return [self.render(float(x)) for x in tt]

    def render(self, t: float) -> Frame:
        """The frame whose exposure is centred at ``t`` (s)."""
        times = self.exposure_times([t])
        R_all, c_all = camera_pose(self.scene, self.camera, times.ravel())
        R_wc, c_w = R_all.reshape(1, -1, 3, 3), c_all.reshape(1, -1, 3)
        geo = self.led_geometry(times, R_wc, c_w)
        self._place(t)
        faces = self._render_faces(R_wc[0, 0], c_w[0, 0])
        atlas = np.concatenate([faces[f][..., 0] for f in _FACES], axis=1).astype(np.float32)
        level = cv2.remap(atlas, *self._remap, interpolation=cv2.INTER_LINEAR)
        self.set_background(level * (_ALBEDO_MAX / 255.0) * self.sensor.exposure_ms)
        image = np.empty((self.height, self.width), np.uint8)
        self._noisy_background(image, np.empty((self.height, self.width), np.int16))

        # Covered cube-map pixels -> fisheye pixels, with their coverage as weight.
        dirs, weight = [], []
        for face, colour in faces.items():
            cover = colour[..., 1]
            hit = cover > 0
            dirs.append(self._face_rays[face][hit])
            weight.append(cover[hit] / 255.0)
        dirs, weight = np.concatenate(dirs), np.concatenate(weight)
        spot_flux = np.array([geo.flux[0, 1:, idx].sum() for idx in self._spot_leds])
        led_uv = geo.uv[0, 0]
        spot_uv = np.array([led_uv[idx[np.isfinite(led_uv[idx, 0])]].mean(axis=0)
                            if np.isfinite(led_uv[idx, 0]).any() else (np.nan, np.nan)
                            for idx in self._spot_leds])
        visible = np.zeros(geo.flux.shape[2], dtype=bool)
        uv = self.camera.model.project(dirs * 10.0) if len(dirs) else np.zeros((0, 2))
        ok = np.isfinite(uv[:, 0])
        uv, weight = uv[ok], weight[ok]
        if len(uv) and np.isfinite(spot_uv[:, 0]).any():
            # Each covered pixel belongs to the LED spot imaged nearest to it; the spot shines
            # from the centroid of its visible part (the sphere only stands in for the LED's
            # visibility: real emitters are millimetres across).
            gap = np.linalg.norm(uv[:, None, :] - np.nan_to_num(spot_uv, nan=1e9)[None], axis=2)
            owner = np.argmin(gap, axis=1)
            total = np.bincount(owner, weights=weight, minlength=len(spot_flux))
            cu = np.bincount(owner, weights=weight * uv[:, 0], minlength=len(spot_flux))
            cv = np.bincount(owner, weights=weight * uv[:, 1], minlength=len(spot_flux))
            seen = np.nonzero(total > 0)[0]
            for k in seen:
                visible[self._spot_leds[k]] = True
            centre = np.column_stack([cu[seen], cv[seen]]) / total[seen, None]
            self._splat(image[None], Sources(centre[None, :, None, :], spot_flux[seen][None, :, None]),
                        self.sensor.psf_sigma, halo=True)
        visible &= geo.facing[0, 0] & np.isfinite(geo.uv[0, 0, :, 0])
        truth = self.led_truths(times, geo, visible[None])[0]
        if len(self.scene.distractors.glints):
            self._splat(image[None], self.glint_sources(R_wc[:, 0], c_w[:, 0]),
                        self.sensor.psf_sigma * 1.5, halo=False)
        if self.scene.distractors.sun_direction is not None:
            self._draw_sun(image, self.sun_pixels(R_wc[:, 0])[0])
        return Frame(image=image, truth=truth, t=float(t), camera=self.camera.name)
