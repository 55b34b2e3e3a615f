"""Pinhole camera (SPEC §9 ``[camera]``): position, look_at, up, vertical fov, image size.

Matrices through pyrr. Frame: world (metres, z up); image rows run top to bottom.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyrr

from .errors import InputError, require_range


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
        from .scene import vector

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

    def view_projection(self, near, far) -> np.ndarray:
        """4x4 (row-vector convention of pyrr) mapping camera-relative positions to clip space."""
        view = pyrr.matrix44.create_look_at(np.zeros(3), self.look_at - self.position, self.up, dtype=np.float64)
        proj = pyrr.matrix44.create_perspective_projection(self.fov_deg, self.width / self.height, near, far,
                                                           dtype=np.float64)
        return view @ proj

    def pixel_rays(self) -> np.ndarray:
        """(height, width, 3) unit world directions through pixel centres, rows top to bottom."""
        r, u, f = self.basis()
        t = np.tan(np.radians(self.fov_deg) / 2)
        xs = ((np.arange(self.width) + 0.5) / self.width * 2 - 1) * t * self.width / self.height
        ys = (1 - (np.arange(self.height) + 0.5) / self.height * 2) * t
        d = f + xs[None, :, None] * r + ys[:, None, None] * u
        return d / np.linalg.norm(d, axis=-1, keepdims=True)
