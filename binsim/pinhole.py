"""Pinhole camera geometry in numpy: intrinsics and pose, look-at poses, pixel rays, back-projection of depth."""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics and pose.

    Attributes
    ----------
    K : (3, 3) float
        Intrinsics, OpenCV convention (pixel centres at integer coordinates).
    width, height : int
        Image size, pixels.
    T_world_camera : (4, 4) float
        Camera pose; camera frame is OpenCV (x right, y down, z forward).
    """

    K: np.ndarray
    width: int
    height: int
    T_world_camera: np.ndarray


def look_at(position, target, up):
    """OpenCV-frame camera pose at ``position`` looking at ``target``.

    Parameters
    ----------
    position, target : (3,) float
        World points, metres.
    up : (3,) float
        World direction shown as "up" in the image (towards -y of the camera).

    Returns
    -------
    (4, 4) float
        ``T_world_camera``.

    Raises
    ------
    ValueError
        If ``target`` equals ``position`` or ``up`` is parallel to the viewing direction.
    """
    position = np.asarray(position, dtype=float)
    z = np.asarray(target, dtype=float) - position
    if not np.linalg.norm(z) > 1e-9:
        raise ValueError("the camera looks at its own position: look_at must differ from position")
    z /= np.linalg.norm(z)
    x = np.cross(-np.asarray(up, dtype=float), z)
    if not np.linalg.norm(x) > 1e-9:
        raise ValueError("up must not be zero or parallel to the viewing direction look_at - position")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = position
    return T


@lru_cache(maxsize=4)
def _rays(K_bytes, width, height):
    K = np.frombuffer(K_bytes).reshape(3, 3)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = np.zeros((height, width, 6), dtype=np.float32)
    d[..., 3] = (u - K[0, 2]) / K[0, 0]
    d[..., 4] = (v - K[1, 2]) / K[1, 1]
    d[..., 5] = 1.0
    d.setflags(write=False)
    return d


@lru_cache(maxsize=4)
def _norms(K_bytes, width, height):
    norms = np.linalg.norm(_rays(K_bytes, width, height)[..., 3:], axis=-1)
    norms.setflags(write=False)
    return norms


@lru_cache(maxsize=4)
def _directions(K_bytes, width, height):
    """The ray directions of :func:`_rays` as contiguous (H*W, 3) rows, for back-projection."""
    d = np.ascontiguousarray(_rays(K_bytes, width, height)[..., 3:].reshape(-1, 3))
    d.setflags(write=False)
    return d


def ray_norms(camera):
    """Length of each pixel's ray direction (z = 1): range = Z-depth * norm.

    Returns
    -------
    (H, W) float32
        Read-only, computed once per camera.
    """
    return _norms(camera.K.tobytes(), camera.width, camera.height)


def pixel_rays(camera, window=None):
    """Rays from the camera centre through pixel centres, camera frame.

    Directions have z = 1, so a hit's ray parameter is its Z-depth.

    Parameters
    ----------
    camera : Camera
    window : (u0, v0, w, h) or None
        A sub-window of the image; None for all of it.

    Returns
    -------
    (h, w, 6) float32
        Origin (zeros) and direction per pixel, C-contiguous.
    """
    rays = _rays(camera.K.tobytes(), camera.width, camera.height)
    if window is None:
        return rays
    u0, v0, w, h = window
    return np.ascontiguousarray(rays[v0:v0 + h, u0:u0 + w])


def backproject(depth, camera):
    """Points of the valid pixels, camera frame, row-major order.

    This defines ``Scene.points`` of format-2 datasets (docs/format.md): its arithmetic
    (float32 directions of :func:`pixel_rays` times float32 depth) must stay bit-identical.

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, 0 where no return.
    camera : Camera

    Returns
    -------
    points : (N, 3) float32
    pixel : (N,) int32
        Flat index ``v * W + u`` of each point's pixel.
    """
    flat = depth.ravel()
    pixel = np.flatnonzero(flat > 0).astype(np.int32)
    # np.take of contiguous rows is 2-3x faster than fancy indexing; the gathered copy becomes the points
    points = np.take(_directions(camera.K.tobytes(), camera.width, camera.height), pixel, axis=0)
    points *= np.take(flat, pixel)[:, None]
    return points, pixel
