"""The look-at camera both renderers share, and its pinhole projection to pixels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    """A look-at pinhole camera in MuJoCo's free-camera terms (degrees, metres)."""

    lookat: tuple[float, float, float] = (0.0, 0.0, 0.25)
    distance: float = 0.62
    azimuth: float = 135.0
    elevation: float = -22.0
    fovy: float = 45.0

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye position, forward and up unit vectors."""
        az, el = np.radians(self.azimuth), np.radians(self.elevation)
        forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
        return np.asarray(self.lookat) - self.distance * forward, forward, up

    def project(self, points, width: int, height: int) -> np.ndarray:
        """Pixel (column, row) of world points (..., 3)."""
        eye, forward, up = self.frame()
        return project(points, eye, forward, up, self.fovy, width, height)


def project(points, eye, forward, up, fovy: float, width: int, height: int) -> np.ndarray:
    """Pinhole projection of world points (..., 3) to pixel (column, row); fovy is vertical."""
    v = np.asarray(points, dtype=np.float64) - eye
    right = np.cross(forward, up)
    z = v @ forward
    t = np.tan(np.radians(fovy) / 2.0) * z
    col = (1.0 + (v @ right) / (t * width / height)) * width / 2.0
    row = (1.0 - (v @ up) / t) * height / 2.0
    return np.stack([col, row], axis=-1)
