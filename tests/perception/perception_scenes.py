"""Synthetic RGB-D scenes for the perception tests: primitives on a plane, ray cast per pixel.

Shapes are placed in the plane's frame (a, b along the plane, up along its normal, towards the
camera); the camera looks down the plane normal, optionally tilted about its x axis.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from tli_perception.features import Intrinsics

GREY = (0.55, 0.55, 0.55)


@dataclass(frozen=True)
class Box:
    """A box resting at `base` [m] above the plane; length along `yaw` [rad]."""

    a: float
    b: float
    length: float
    width: float
    height: float
    colour: tuple[float, float, float]
    yaw: float = 0.0
    base: float = 0.0
    stripe_period: float = 0.0  # [m] dark/light stripes across the length; 0: plain


@dataclass(frozen=True)
class Cylinder:
    """An upright cylinder (a disc when flat) standing on the plane."""

    a: float
    b: float
    radius: float
    height: float
    colour: tuple[float, float, float]


@dataclass(frozen=True)
class Sphere:
    """A ball lying on the plane."""

    a: float
    b: float
    radius: float
    colour: tuple[float, float, float]


@dataclass(frozen=True)
class Scene:
    rgb: np.ndarray        # (H, W, 3) uint8
    depth: np.ndarray      # (H, W) float32 [m]
    intrinsics: Intrinsics


def intrinsics_for(width: int, height: int, focal: float = 0.0) -> Intrinsics:
    """Focal length `focal` [px] (default: about 58 degrees of horizontal field of view)."""
    f = focal if focal > 0.0 else 0.9 * width
    return Intrinsics(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0)


def render(shapes: list, width: int = 160, height: int = 120, distance: float = 0.6,
           tilt_deg: float = 0.0, plane_colour: tuple[float, float, float] = GREY,
           brightness: float = 1.0, focal: float = 0.0, depth_noise: float = 0.0,
           colour_noise: float = 0.0, seed: int = 0) -> Scene:
    """Ray cast the plane (at `distance` [m] along the optical axis) and the shapes on it.

    depth_noise [m] and colour_noise [0..255 levels] are standard deviations of Gaussian noise.
    """
    intr = intrinsics_for(width, height, focal)
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)
    rays = rays.reshape(-1, 3)
    t = math.radians(tilt_deg)
    # Plane frame in camera coordinates: origin on the optical axis, normal towards the camera.
    e1, e2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, math.cos(t), math.sin(t)])
    normal = np.array([0.0, math.sin(t), -math.cos(t)])
    origin = np.array([0.0, 0.0, distance])
    frame = np.stack([e1, e2, normal])          # rows: camera -> plane coordinates
    o_loc = frame @ (-origin)                   # camera centre in plane coordinates
    d_loc = rays @ frame.T                      # ray directions in plane coordinates
    depth = -o_loc[2] / d_loc[:, 2]             # the plane; z of a ray point equals its t
    colour = np.tile(np.asarray(plane_colour, dtype=float), (len(rays), 1))
    for shape in shapes:
        hit_t, hit_colour = _intersect(shape, o_loc, d_loc)
        closer = hit_t < depth
        depth[closer] = hit_t[closer]
        colour[closer] = hit_colour[closer]
    rng = np.random.default_rng(seed)
    levels = colour * brightness * 255.0 + rng.normal(0.0, 1.0, colour.shape) * colour_noise
    depth = depth + rng.normal(0.0, 1.0, depth.shape) * depth_noise
    rgb = np.round(np.clip(levels, 0.0, 255.0)).astype(np.uint8)
    return Scene(rgb=rgb.reshape(height, width, 3),
                 depth=depth.reshape(height, width).astype(np.float32), intrinsics=intr)


def _intersect(shape, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(shape, Box):
        return _box(shape, o, d)
    if isinstance(shape, Cylinder):
        return _cylinder(shape, o, d)
    return _sphere(shape, o, d)


def _box(box: Box, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # plane -> box axes
    centre = np.array([box.a, box.b, box.base + box.height / 2.0])
    ob = rot @ (o - centre)
    db = d @ rot.T
    half = np.array([box.length, box.width, box.height]) / 2.0
    with np.errstate(divide='ignore', invalid='ignore'):
        t1 = (-half - ob) / db
        t2 = (half - ob) / db
    t_near = np.nanmax(np.minimum(t1, t2), axis=1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (t_far >= t_near) & (t_near > 0.0)
    t = np.where(hit, t_near, np.inf)
    colour = np.tile(np.asarray(box.colour, dtype=float), (len(d), 1))
    if box.stripe_period > 0.0:
        along = ob[0] + np.where(hit, t_near, 0.0) * db[:, 0]
        dark = np.floor(along / (box.stripe_period / 2.0)).astype(int) % 2 == 1
        colour[dark] *= 0.4
    return t, colour


def _cylinder(cyl: Cylinder, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    oc = o - np.array([cyl.a, cyl.b, 0.0])
    with np.errstate(divide='ignore', invalid='ignore'):
        t_top = (cyl.height - oc[2]) / d[:, 2]
        xy = oc[:2] + t_top[:, None] * d[:, :2]
        top = np.where((np.hypot(xy[:, 0], xy[:, 1]) <= cyl.radius) & (t_top > 0), t_top, np.inf)
        qa = d[:, 0] ** 2 + d[:, 1] ** 2
        qb = 2.0 * (oc[0] * d[:, 0] + oc[1] * d[:, 1])
        qc = oc[0] ** 2 + oc[1] ** 2 - cyl.radius ** 2
        disc = qb ** 2 - 4.0 * qa * qc
        t_side = (-qb - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * qa)
        up = oc[2] + t_side * d[:, 2]
    side = np.where((disc >= 0) & (up >= 0.0) & (up <= cyl.height) & (t_side > 0), t_side, np.inf)
    return np.minimum(top, side), np.tile(np.asarray(cyl.colour, dtype=float), (len(d), 1))


def _sphere(sph: Sphere, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    oc = o - np.array([sph.a, sph.b, sph.radius])
    qa = np.sum(d * d, axis=1)
    qb = 2.0 * (d @ oc)
    qc = oc @ oc - sph.radius ** 2
    disc = qb ** 2 - 4.0 * qa * qc
    t = (-qb - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * qa)
    return (np.where((disc >= 0) & (t > 0), t, np.inf),
            np.tile(np.asarray(sph.colour, dtype=float), (len(d), 1)))


# Four scenes of one object each (a scale under the last): the feature benchmark times them,
# the feature record holds perception's reading of them at full size.
SHAPES = {
    'box': [Box(0.02, 0.01, 0.12, 0.05, 0.04, (0.8, 0.1, 0.1), yaw=0.5, stripe_period=0.02)],
    'cylinder': [Cylinder(0.0, 0.0, 0.04, 0.03, (0.1, 0.7, 0.2))],
    'sphere': [Sphere(0.03, -0.02, 0.035, (0.85, 0.8, 0.1))],
    'box on scale': [Box(0.0, 0.0, 0.22, 0.18, 0.03, (0.3, 0.3, 0.3)),
                     Box(0.01, 0.0, 0.10, 0.05, 0.04, (0.1, 0.7, 0.2), base=0.03)],
}
