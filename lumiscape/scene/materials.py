"""Scene materials: what a surface reflects (paper §6's shading; lumiscape's Phong lobe)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Material:
    """Diffuse reflectance (r, g, b in [0, 1], linear), specular reflectance ks in [0, 1] and
    Phong exponent; texture: index into `Scene.textures` of a colour texture that the diffuse
    reflectance multiplies (-1: none)."""

    name: str
    diffuse: np.ndarray
    specular: float = 0.0
    shininess: float = 50.0
    texture: int = -1
