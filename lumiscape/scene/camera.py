"""Pinhole camera (the scene's ``[camera]``): position, look_at, up, vertical fov, image size.

Matrices in the column-vector convention (pyrr for the look-at). Frame: world (metres, z up); image rows run top to bottom.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyrr

from lumiscape.errors import InputError, require_range


@dataclass
class Camera:
    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray
    fov_deg: float
    width: int
    height: int

    @classmethod
    def from_config(cls, cfg: dict, width=None, height=None) -> "Camera":
        from lumiscape.scene.loader import vector

        for key in ("position", "look_at"):
            if key not in cfg:
                raise InputError(f"camera.{key}: missing (the render command needs a [camera])")
        pos = vector(cfg["position"], "camera.position")
        look = vector(cfg["look_at"], "camera.look_at")
        up = vector(cfg.get("up", [0, 0, 1]), "camera.up")
        fov = require_range("camera.fov_deg", cfg.get("fov_deg", 50.0), 1.0, 170.0)
        w = require_range("width", width if width is not None else cfg.get("width", 640), 1, 16384, integer=True)
        h = require_range("height", height if height is not None else cfg.get("height", 480), 1, 16384, integer=True)
        forward = look - pos
        if np.linalg.norm(forward) == 0:
            raise InputError("camera.look_at: must differ from camera.position")
        if np.linalg.norm(np.cross(forward, up)) < 1e-9 * np.linalg.norm(forward) * max(np.linalg.norm(up), 1e-300):
            raise InputError("camera.up: must not be parallel to the viewing direction")
        return cls(pos, look, up, fov, w, h)

    def basis(self):
        """(right, true_up, forward) world unit vectors."""
        f = self.look_at - self.position
        f = f / np.linalg.norm(f)
        r = np.cross(f, self.up)
        r /= np.linalg.norm(r)
        return r, np.cross(r, f), f

    def world_to_camera(self) -> np.ndarray:
        """4x4 (column-vector convention) from world to the camera frame of OpenEXR's standard
        ``worldToCamera`` attribute: origin at the camera, +x right, +y up, +z the viewing
        direction (left-handed; points in front have z > 0), metres."""
        # pyrr's look-at is OpenGL's right-handed eye frame (looking down -z) in the row-vector
        # convention: transpose it and turn z around.
        view = pyrr.matrix44.create_look_at(self.position, self.look_at, self.up, dtype=np.float64).T
        return np.diag([1.0, 1.0, -1.0, 1.0]) @ view

    def camera_to_ndc(self) -> np.ndarray:
        """4x4 (column-vector) from the `world_to_camera` frame to OpenEXR's screen NDC: (0, 0)
        the top-left and (1, 1) the bottom-right corner of the image, after the divide by w."""
        t = np.tan(np.radians(self.fov_deg) / 2)
        a = self.width / self.height
        m = np.zeros((4, 4))
        m[0, 0], m[0, 2] = 0.5 / (t * a), 0.5
        m[1, 1], m[1, 2] = -0.5 / t, 0.5
        m[2, 2] = 1.0                      # z kept (w = z): NDC z is 1, as Imath's projection leaves it
        m[3, 2] = 1.0
        return m

    def reversed_z_projection(self, near) -> np.ndarray:
        """4x4 (column-vector) from camera-relative world positions (m) to clip space for a
        reversed, infinite depth range with glClipControl's GL_ZERO_TO_ONE: clip z = near and
        w = distance along the viewing axis, so that window depth = near / distance, 1 at the
        near plane and 0 at infinity. Float32 depth then resolves about 1e-7 of the distance at
        every distance (no far plane). Pixel centres map exactly onto `pixel_rays`."""
        r, u, f = self.basis()
        t = np.tan(np.radians(self.fov_deg) / 2)
        m = np.zeros((4, 4))
        m[0, :3] = r / (t * self.width / self.height)
        m[1, :3] = u / t
        m[2, 3] = near
        m[3, :3] = f
        return m

    def pixel_rays(self) -> np.ndarray:
        """(height, width, 3) unit world directions through pixel centres, rows top to bottom."""
        r, u, f = self.basis()
        t = np.tan(np.radians(self.fov_deg) / 2)
        xs = ((np.arange(self.width) + 0.5) / self.width * 2 - 1) * t * self.width / self.height
        ys = (1 - (np.arange(self.height) + 0.5) / self.height * 2) * t
        d = f + xs[None, :, None] * r + ys[:, None, None] * u
        return d / np.linalg.norm(d, axis=-1, keepdims=True)
