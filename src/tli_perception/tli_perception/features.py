"""Core (ROS-free) feature extraction: finds the object on its support plane and describes it."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
import functools
import math

from matplotlib.colors import rgb_to_hsv
import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

STANDARD_GRAVITY = 9.80665  # [m/s^2]

# Every feature this module can compute, in the order they are returned.
FEATURE_NAMES = ('shape', 'size', 'colour', 'texture', 'position', 'weight')
# Features that need the images (the others come from other sensors).
IMAGE_FEATURES = frozenset(FEATURE_NAMES) - {'weight'}

COMPONENTS: dict[str, tuple[str, ...]] = {
    'shape': ('elongation', 'solidity', 'rectangularity', 'height_ratio'),
    'size': ('length', 'width', 'height'),
    'colour': ('s_cos_h', 's_sin_h', 'saturation', 'value'),
    'texture': ('grey_cv', 'gradient', 'high_freq_ratio'),
    'position': ('x', 'y', 'z'),
    'weight': ('mass',),
}
UNITS: dict[str, str] = {
    'shape': '1', 'size': 'm', 'colour': '1', 'texture': '1', 'position': 'm', 'weight': 'kg',
}

MIN_PLANE_POINTS = 50         # valid depth pixels needed to fit a support plane
PLANE_SAMPLES = 3000          # points given to RANSAC (a deterministic, evenly spread subset)
RANSAC_TRIALS = 100
RANSAC_SEED = 0
MAX_STACKED_SUPPORTS = 2      # e.g. a scale on a table: descend at most this many supports
PARALLEL_TOLERANCE_DEG = 10.0  # a stacked support must be this parallel to the one below it
EIGHT_NEIGHBOURS = np.ones((3, 3), dtype=bool)
DEPTH_STEP = 0.03             # [m] neighbouring pixels further apart in depth: other surfaces
EDGE_MARGIN_PX = 2            # erosion before colour and texture, away from mixed edge pixels
TEXTURE_MARGIN_PX = EDGE_MARGIN_PX + 2   # texture's filters see this far around the object
MIN_INNER_PIXELS = 10         # below this the eroded mask is too small; use the whole mask
MIN_MEAN_GREY = 0.02          # floor of the brightness used to normalise texture (dark objects)
MIN_SUPPORT_PIXELS = 200      # support pixels needed to measure the support's colour
MAX_SUPPORT_SAMPLES = 20_000  # support pixels the median is taken over, at most
MIN_SUPPORT_LEVEL = 0.02      # a channel of the support darker than this gives no gain
GAIN_TOLERANCE = 0.02         # gains within this of 1 are sensor noise: the frame is left as it is
MAX_GAIN = 4.0                # larger changes are no cast of the same scene: left as they are
SATURATED = 254.5 / 255.0     # a channel at least this bright is at full scale (8-bit sensor)


class PerceptionError(ValueError):
    """The sensor data cannot be turned into features; the message says why."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics [px] shared by the colour image and the depth registered to it."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(float(v)) for v in values):
            raise PerceptionError(f'camera intrinsics must be finite, got fx={self.fx}, '
                                  f'fy={self.fy}, cx={self.cx}, cy={self.cy}')
        if self.fx <= 0.0 or self.fy <= 0.0:
            raise PerceptionError(f'focal lengths must be positive, got fx={self.fx}, '
                                  f'fy={self.fy} (is the camera info K matrix filled in?)')

    @classmethod
    def from_k(cls, k: Sequence[float]) -> Intrinsics:
        """Build from a row-major 3x3 camera matrix K (skew is ignored)."""
        k = [float(v) for v in k]
        if len(k) != 9:
            raise PerceptionError(f'camera matrix K must have 9 entries, got {len(k)}')
        return cls(fx=k[0], fy=k[4], cx=k[2], cy=k[5])


@dataclass(frozen=True)
class ExtractedFeature:
    """One named feature: a 1-D float vector with a label per component and a unit."""

    values: np.ndarray
    components: tuple[str, ...]
    unit: str


@dataclass(frozen=True)
class Plane:
    """A support plane; height(p) = normal . p + offset, positive on the camera's side [m]."""

    normal: np.ndarray
    offset: float

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal + self.offset


@dataclass(frozen=True)
class Segmentation:
    """The object found in one RGB-D frame."""

    mask: np.ndarray      # (H, W) bool, the object's pixels
    points: np.ndarray    # (N, 3) the object's points in the camera frame [m]
    heights: np.ndarray   # (N,) their heights above the support plane [m]
    plane: Plane          # the plane the object rests on
    # (H, W) bool, the support's own pixels: within the threshold of its plane, away from the
    # object's outline (None unless segment_object was asked for them: with_support)
    support: np.ndarray | None = None
    # (row start, row stop, column start, column stop) of the mask's bounding box: the work
    # after segmentation stays inside it (and a margin), whatever the image size
    box: tuple[int, int, int, int] | None = None


class ColourReference:
    """Colour constancy against the support the objects rest on (stateful, one per camera).

    A camera's white balance or the light can change from one frame to the next; the support
    surface does not. The reference is the per-channel median colour of the support's pixels,
    itself the median over the last `window` frames that showed enough of it; a frame whose
    support differs from it is multiplied by reference / measured per channel (von Kries
    adaptation, the support as the reference white), so that a cast of the whole frame does not
    change the object's colour. A lasting change (another surface, other light) becomes the
    reference within half a window. Frames that show too little of the support are left as they
    are and do not enter the reference; frames whose gains are within GAIN_TOLERANCE of 1
    (noise) or beyond MAX_GAIN (no cast of the same scene) are left as they are and enter it.
    """

    def __init__(self, window: int = 25, min_pixels: int = MIN_SUPPORT_PIXELS) -> None:
        if window < 1:
            raise ValueError(f'window must be at least 1 frame, got {window}')
        self._seen: deque[np.ndarray] = deque(maxlen=int(window))
        self._min_pixels = max(int(min_pixels), 1)
        self.corrected = 0     # frames whose colours were changed
        self.unmeasured = 0    # frames that showed too little of the support

    def gains(self, rgb: np.ndarray, support: np.ndarray | None) -> np.ndarray:
        """The per-channel gains that bring this frame (float RGB in [0, 1]) back to the
        reference (ones when it is left as it is); the frame's support enters the reference."""
        return self.gains_of(support, lambda pixels: rgb.reshape(-1, 3)[pixels])

    def gains_of(self, support: np.ndarray | None,
                 pick: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """`gains` for a frame whose float RGB values of given flat pixel indices `pick`
        returns ((n, 3) in [0, 1]): only the support's sampled pixels are converted."""
        ones = np.ones(3)
        if support is None or int(support.sum()) < self._min_pixels:
            self.unmeasured += 1
            return ones
        pixels = np.flatnonzero(support)
        if pixels.size > MAX_SUPPORT_SAMPLES:    # evenly spread, deterministic: a large image
            pixels = pixels[np.linspace(0, pixels.size - 1, MAX_SUPPORT_SAMPLES).astype(int)]
        measured = np.median(pick(pixels), axis=0)
        history = list(self._seen)
        self._seen.append(measured)
        if not history:
            return ones
        reference = np.median(np.asarray(history), axis=0)
        usable = (measured >= MIN_SUPPORT_LEVEL) & (reference >= MIN_SUPPORT_LEVEL)
        gains = np.where(usable, reference / np.where(usable, measured, 1.0), 1.0)
        if np.all(np.abs(gains - 1.0) <= GAIN_TOLERANCE) or np.any(
                (gains > MAX_GAIN) | (gains < 1.0 / MAX_GAIN)):
            return ones
        self.corrected += 1
        return gains

    def correct(self, rgb: np.ndarray, support: np.ndarray | None) -> np.ndarray:
        """The frame (float RGB in [0, 1]) as under the reference's light.

        A channel the frame's light brightened to full scale (gain < 1 back) held anything from
        its gain to 1 under the reference light; it gets the middle of that range.
        """
        return self.apply(rgb, self.gains(rgb, support))

    @staticmethod
    def apply(rgb: np.ndarray, gains: np.ndarray) -> np.ndarray:
        """Pixels (float RGB in [0, 1], any part of a frame) under the reference's light, given
        the frame's gains (per pixel: the same values whatever part is passed)."""
        if np.all(gains == 1.0):
            return rgb
        saturated = (rgb >= SATURATED) & (gains < 1.0)
        return np.clip(np.where(saturated, (1.0 + gains) / 2.0, rgb * gains), 0.0, 1.0)


def canonical_features(names: Iterable[str] | None) -> tuple[str, ...]:
    """Return the requested feature names in canonical order; None means all of them.

    Raises ValueError listing the known names when a name is unknown.
    """
    if names is None:
        return FEATURE_NAMES
    wanted = set(names)
    unknown = sorted(wanted - set(FEATURE_NAMES))
    if unknown:
        raise ValueError(f'unknown feature(s) {unknown}; known features are {list(FEATURE_NAMES)}')
    return tuple(n for n in FEATURE_NAMES if n in wanted)


def _position(seg: Segmentation) -> np.ndarray:
    """Where the object stands: the centroid of its footprint on the support plane [m].

    The object's points are projected onto the plane first, so that the position does not also
    carry the object's height (that is what `size` describes).
    """
    foot = seg.points - seg.heights[:, None] * seg.plane.normal[None, :]
    return foot.mean(axis=0)


def back_project(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points (H, W, 3) [m] of a depth image (z along the optical axis) [m]."""
    h, w = depth.shape
    u = (np.arange(w, dtype=float) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(h, dtype=float) - intrinsics.cy) / intrinsics.fy
    cloud = np.empty((h, w, 3))
    np.multiply(u[None, :], depth, out=cloud[:, :, 0])
    np.multiply(v[:, None], depth, out=cloud[:, :, 1])
    cloud[:, :, 2] = depth
    return cloud


def extract_features(rgb: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                     force_n: float | None = None, offered: Iterable[str] | None = None, *,
                     plane_threshold: float = 0.01, min_object_pixels: int = 50,
                     segmented: Callable[[Segmentation], None] | None = None,
                     reference: ColourReference | None = None,
                     ) -> dict[str, ExtractedFeature]:
    """Compute the offered features of the one object lying on the support plane.

    rgb is (H, W, 3), uint8 or float in [0, 1]; depth is (H, W) [m] registered to it, with NaN,
    inf or values <= 0 for missing pixels; force_n is the scale's load [N] ('weight' is only
    returned when it is given). `segmented` is given the object's segmentation (when an image
    feature is offered). `reference` (one per camera, kept across frames) corrects the frame's
    colours against the support's usual colour before colour and texture are measured; without
    it they are measured as they are. Raises PerceptionError when the data hold no usable
    object and ValueError for an unknown feature name.
    """
    names = canonical_features(offered)
    out: dict[str, ExtractedFeature] = {}
    if IMAGE_FEATURES.intersection(names):
        rgb = _check_rgb_layout(rgb)
        seg = segment_object(rgb, depth, intrinsics, plane_threshold=plane_threshold,
                             min_object_pixels=min_object_pixels,
                             with_support=reference is not None)
        if segmented is not None:
            segmented(seg)
        # Colour and texture look at the object and a margin around it only: convert (and
        # correct) that window, not the frame; every step is per pixel, so the values are the
        # ones the whole frame would give.
        window = _padded(seg.box, TEXTURE_MARGIN_PX, seg.mask.shape)
        colour = _unit_rgb(rgb[window])
        if reference is not None:
            gains = reference.gains_of(seg.support,
                                       lambda pixels: _unit_rgb(_flat_pixels(rgb, pixels)))
            colour = reference.apply(colour, gains)
        mask = seg.mask[window]
        size = _size(seg, intrinsics)
        computed = {
            'shape': lambda: _shape(seg.mask, size, seg.box),
            'size': lambda: size,
            'colour': lambda: _colour(colour, mask),
            'texture': lambda: _texture(colour, mask),
            'position': lambda: _position(seg),
        }
        for name in names:
            if name in computed:
                out[name] = _feature(name, computed[name]())
    if 'weight' in names and force_n is not None:
        if not math.isfinite(float(force_n)):
            raise PerceptionError(f'scale force must be finite, got {force_n}')
        out['weight'] = _feature('weight', [float(force_n) / STANDARD_GRAVITY])
    return {n: out[n] for n in names if n in out}


def segment_object(rgb: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics, *,
                   plane_threshold: float = 0.01, min_object_pixels: int = 50,
                   with_support: bool = False) -> Segmentation:
    """Find the support plane and the largest connected region higher than plane_threshold [m].

    `with_support` also marks the support's own pixels (for a ColourReference). Raises
    PerceptionError when the images disagree in size, the depth has too few valid pixels,
    no plane is found, or no region of at least min_object_pixels lies above the plane.
    """
    if plane_threshold <= 0.0:
        raise ValueError(f'plane_threshold must be positive, got {plane_threshold}')
    depth = _check_depth(depth, np.shape(rgb))
    valid = np.isfinite(depth)
    n_valid = int(valid.sum())
    if n_valid == 0:
        raise PerceptionError('depth image has no valid pixels (all NaN, inf or <= 0)')
    if n_valid < MIN_PLANE_POINTS:
        raise PerceptionError(f'depth image has only {n_valid} valid pixels, '
                              f'{MIN_PLANE_POINTS} are needed to find the support plane')
    cloud = back_project(depth, intrinsics)
    # Plane fit: RANSAC over all valid pixels rather than least squares on the border pixels.
    # The border assumption breaks when the object reaches the image edge or the view shows
    # the table around the scale; RANSAC only needs the support to be the dominant plane, and
    # the stacked-support step below handles a scale that is smaller than the visible table.
    flat = cloud.reshape(-1, 3)
    plane = _fit_plane(_plane_points(flat, valid), plane_threshold / 2.0)
    if plane is None:
        raise PerceptionError('no support plane found in the depth image')
    heights = plane.height(cloud)  # NaN where the depth is missing
    # From here on every step works inside the region's bounding box: what lies outside it
    # is no part of the region (and a margin where a step looks at neighbours).
    mask = _largest_component(heights > plane_threshold)
    for _ in range(MAX_STACKED_SUPPORTS):
        stacked = _stacked_support(cloud, mask, plane, plane_threshold, min_object_pixels)
        if stacked is None:
            break
        plane, heights = stacked
        mask = _within_box(mask, lambda box: _largest_component(
            mask[box] & (heights[box] > plane_threshold)))
    mask = _within_box(mask, lambda box: _resting_part(mask[box], depth[box], heights[box],
                                                       min_object_pixels))
    n_object = int(mask.sum())
    if n_object < max(min_object_pixels, 1):
        raise PerceptionError(f'no object found: the largest region higher than '
                              f'{plane_threshold * 1000:.1f} mm above the support plane has '
                              f'{n_object} pixels, min_object_pixels is {min_object_pixels}')
    box = _bounding_box(mask)
    support = None
    if with_support:
        with np.errstate(invalid='ignore'):
            support = np.abs(heights) <= plane_threshold
        near = _padded(box, EDGE_MARGIN_PX + 1, mask.shape)
        support[near] &= ~ndimage.binary_dilation(mask[near], iterations=EDGE_MARGIN_PX + 1)
    pixels = np.flatnonzero(mask)
    return Segmentation(mask=mask, points=flat[pixels], heights=heights.ravel()[pixels],
                        plane=plane, support=support, box=box)


def _feature(name: str, values: Sequence[float] | np.ndarray) -> ExtractedFeature:
    return ExtractedFeature(values=np.asarray(values, dtype=float).ravel(),
                            components=COMPONENTS[name], unit=UNITS[name])


def _check_rgb_layout(rgb: np.ndarray) -> np.ndarray:
    """The colour image as an array, checked: (H, W, 3), uint8 or float."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise PerceptionError(f'colour image must have shape (H, W, 3), got {rgb.shape}')
    if rgb.dtype != np.uint8 and not np.issubdtype(rgb.dtype, np.floating):
        raise PerceptionError(f'colour image must be uint8 or float in [0, 1], got {rgb.dtype}')
    return rgb


def _unit_rgb(rgb: np.ndarray) -> np.ndarray:
    """Colour values (a checked image or any part of one) as float in [0, 1], per pixel."""
    if rgb.dtype == np.uint8:
        return rgb.astype(float) / 255.0
    return np.clip(np.nan_to_num(rgb.astype(float)), 0.0, 1.0)


def _flat_pixels(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(n, C) values of an (H, W, C) image at flat pixel indices."""
    rows, cols = np.divmod(pixels, image.shape[1])
    return image[rows, cols]


def _bounding_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(row start, row stop, column start, column stop) of a mask's True pixels; all zeros for
    an empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return (0, 0, 0, 0)
    cols = np.flatnonzero(mask.any(axis=0))
    return (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1)


def _padded(box: tuple[int, int, int, int], margin: int,
            shape: tuple[int, ...]) -> tuple[slice, slice]:
    """The slices of a box grown by `margin` pixels on every side, within the image."""
    r0, r1, c0, c1 = box
    return (slice(max(r0 - margin, 0), min(r1 + margin, shape[0])),
            slice(max(c0 - margin, 0), min(c1 + margin, shape[1])))


def _within_box(mask: np.ndarray, step: Callable[[tuple[slice, slice]], np.ndarray]
                ) -> np.ndarray:
    """A full-size mask from `step`, which makes the part inside `mask`'s bounding box (a
    subset of `mask`: nothing outside the box can become True)."""
    r0, r1, c0, c1 = _bounding_box(mask)
    out = np.zeros_like(mask, dtype=bool)
    if r1 > r0:
        box = (slice(r0, r1), slice(c0, c1))
        out[box] = step(box)
    return out


def _plane_points(flat_cloud: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The valid points the plane is fitted to: all of them up to PLANE_SAMPLES, else
    PLANE_SAMPLES evenly spread over them in image order (only those are gathered)."""
    pixels = np.flatnonzero(valid)
    if pixels.size > PLANE_SAMPLES:
        pixels = pixels[np.linspace(0, pixels.size - 1, PLANE_SAMPLES).astype(int)]
    return flat_cloud[pixels]


def _check_depth(depth: np.ndarray, rgb_shape: tuple[int, ...]) -> np.ndarray:
    """Return the depth as float [m] with NaN for every missing pixel."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise PerceptionError(f'depth image must have shape (H, W), got {depth.shape}')
    if depth.shape != tuple(rgb_shape[:2]):
        raise PerceptionError(f'colour image is {rgb_shape[1]}x{rgb_shape[0]} but depth is '
                              f'{depth.shape[1]}x{depth.shape[0]}; depth must be registered '
                              f'to the colour image')
    out = depth.astype(float)
    with np.errstate(invalid='ignore'):
        out[~np.isfinite(out) | (out <= 0.0)] = np.nan
    return out


def _fit_plane(points: np.ndarray, residual: float) -> Plane | None:
    """Fit z = a x + b y + c robustly (z is well conditioned for a roughly downward view).

    RANSAC (Fischler and Bolles, 1981) with all RANSAC_TRIALS minimal samples evaluated at
    once in numpy: the plane through each triple of points, the inliers of each plane
    (|residual| <= residual), the triple with the most inliers wins (the first on ties), then a
    least-squares fit to its inliers. Deterministic (seeded triples). sklearn's RANSACRegressor
    did the same one trial at a time and took ~0.2 s per frame, most of it input validation.
    """
    if len(points) < MIN_PLANE_POINTS:
        return None
    if len(points) > PLANE_SAMPLES:
        points = points[np.linspace(0, len(points) - 1, PLANE_SAMPLES).astype(int)]
    triples = _ransac_triples(len(points))
    design = np.column_stack([points[:, 0], points[:, 1], np.ones(len(points))])
    A = design[triples]                       # trials x 3 x 3
    z = points[triples, 2]                    # trials x 3
    solvable = np.abs(np.linalg.det(A)) > 1e-12
    if not np.any(solvable):
        return None
    coef = np.linalg.solve(A[solvable], z[solvable][:, :, None])[:, :, 0]   # k x 3
    distance = design @ coef.T                                              # n x k
    distance -= points[:, 2:3]
    np.abs(distance, out=distance)
    inliers = distance <= residual
    counts = np.count_nonzero(inliers, axis=0)
    best = int(np.argmax(counts))
    if counts[best] < 3:
        return None
    return _least_squares_plane(points[inliers[:, best]])


@functools.lru_cache(maxsize=256)
def _ransac_triples(n: int) -> np.ndarray:
    """RANSAC's minimal samples for n points: they depend on n alone (seeded), and n is
    PLANE_SAMPLES for every frame with more valid pixels, so they are drawn once (read-only)."""
    rng = np.random.default_rng(RANSAC_SEED)
    triples = np.stack([rng.choice(n, size=3, replace=False) for _ in range(RANSAC_TRIALS)])
    triples.setflags(write=False)
    return triples


def _least_squares_plane(points: np.ndarray) -> Plane | None:
    """Least-squares z = a x + b y + c through points (n >= 3); None if it is behind the camera."""
    design = np.column_stack([points[:, 0], points[:, 1], np.ones(len(points))])
    (a, b, c), *_ = np.linalg.lstsq(design, points[:, 2], rcond=None)
    if c <= 0.0:
        return None
    norm = math.sqrt(a * a + b * b + 1.0)
    return Plane(normal=np.array([a, b, -1.0]) / norm, offset=float(c) / norm)


def _largest_component(mask: np.ndarray) -> np.ndarray:
    labels, count = ndimage.label(mask, structure=EIGHT_NEIGHBOURS)
    if count == 0:
        return np.zeros_like(mask, dtype=bool)
    sizes = np.bincount(labels.ravel())[1:]
    return labels == (int(np.argmax(sizes)) + 1)


def _resting_part(mask: np.ndarray, depth: np.ndarray, heights: np.ndarray,
                  min_pixels: int) -> np.ndarray:
    """The part of the region that rests on the support.

    The region above the support may join surfaces at different depths: a plate between the
    camera and the object, an arm over it, touch the object's outline in the image. Neighbouring
    pixels more than DEPTH_STEP apart in depth lie on different surfaces; when such steps cut
    the region into parts, the object is the part of at least `min_pixels` lowest above the
    support (median height); the region as it is when nothing is cut off or no part is that
    large.
    """
    inside = np.where(mask, depth, np.nan)
    step = np.zeros_like(mask)
    with np.errstate(invalid='ignore'):
        rows = np.abs(np.diff(inside, axis=0)) > DEPTH_STEP
        cols = np.abs(np.diff(inside, axis=1)) > DEPTH_STEP
    step[1:] |= rows
    step[:-1] |= rows
    step[:, 1:] |= cols
    step[:, :-1] |= cols
    if not step.any():
        return mask
    labels, count = ndimage.label(mask & ~step, structure=EIGHT_NEIGHBOURS)
    if count < 2:
        return mask
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    parts = [k for k in range(1, count + 1) if sizes[k] >= max(min_pixels, 1)]
    if len(parts) < 2:
        return mask
    lowest = min(parts, key=lambda k: float(np.nanmedian(heights[labels == k])))
    return labels == lowest


def _stacked_support(cloud: np.ndarray, mask: np.ndarray, plane: Plane, threshold: float,
                     min_pixels: int) -> tuple[Plane, np.ndarray] | None:
    """Return the support resting on the current one (a scale on a table), if there is one.

    The region counts as a support with an object on it when most of it lies in one layer of
    the threshold's thickness parallel to the current support (the histogram mode of its
    heights: cheaper and more specific than another RANSAC), and a region of at least min_pixels,
    but under half of the region, rises above the plane fitted to that layer. A flat-topped
    object fails the second test: nothing rises above its top.
    """
    n_region = int(mask.sum())
    if n_region < 2 * max(min_pixels, 1):
        return None
    region = cloud.reshape(-1, 3)[np.flatnonzero(mask)]
    region_heights = plane.height(region)
    order = np.argsort(region_heights)
    ordered = region_heights[order]
    in_window = np.searchsorted(ordered, ordered + threshold, side='right') - np.arange(n_region)
    start = int(np.argmax(in_window))
    if in_window[start] < 0.5 * n_region:
        return None
    upper = _least_squares_plane(region[order[start:start + in_window[start]]])
    if upper is None or abs(float(upper.normal @ plane.normal)) < math.cos(
            math.radians(PARALLEL_TOLERANCE_DEG)):
        return None
    heights = upper.height(cloud)
    box = _padded(_bounding_box(mask), 0, mask.shape)     # the region and all that follows
    inside, up = mask[box], heights[box]
    rising = _largest_component(inside & (up > threshold))
    above = int(rising.sum())
    if above < max(min_pixels, 1) or above > 0.5 * n_region:
        return None
    # What rests on a support meets it in a step: its outline stands above the support next
    # to it. The top of a round object rises smoothly out of its own upper layer (the dome of
    # an upright capsule seen from above passes the two tests above) and holds nothing.
    ring = ndimage.binary_dilation(rising, structure=EIGHT_NEIGHBOURS) & inside & ~rising
    outline = rising & ndimage.binary_dilation(ring, structure=EIGHT_NEIGHBOURS)
    if ring.any() and not (np.nanmedian(up[outline]) - np.nanmedian(up[ring]) >= threshold):
        return None
    return upper, heights


def _in_plane_basis(normal: np.ndarray) -> np.ndarray:
    """Two orthonormal vectors (as columns) spanning the plane with the given unit normal."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(normal, e1)])


def _size(seg: Segmentation, intrinsics: Intrinsics) -> np.ndarray:
    """[length, width, height] [m]: the footprint's width and its extent across it, top height.

    The footprint is the object's points projected onto the support plane. Width is its
    smallest caliper width, length its extent along the caliper: the same axes as in-plane PCA
    for elongated objects and the right extents for square ones, whose PCA axes are arbitrary
    (a diagonal would read 41 % long). The smallest-area rectangle was used before; for a
    moderately elongated footprint (a capsule lying, 85 x 46 mm) a square box at 45 degrees
    can be as small once the outline is pixelated, and at most yaws the capsule then read as a
    63 x 63 mm disc. The height is the maximum of the 3x3 median-filtered heights: a plain
    maximum would grow with the depth noise (about +3 sigma over a thousand pixels).
    """
    footprint = seg.points - np.outer(seg.heights, seg.plane.normal)
    coords = footprint @ _in_plane_basis(seg.plane.normal)
    vertices = _hull_vertices(coords)
    if vertices is None:
        extents = np.sort(np.ptp(coords, axis=0))[::-1]
    else:
        extents = np.array(_min_width_rectangle(vertices))
    # Point extents run between pixel centres; add one pixel's footprint at the object's depth.
    pitch = float(np.median(seg.points[:, 2])) * 2.0 / (intrinsics.fx + intrinsics.fy)
    length, width = extents + pitch
    r0, r1, c0, c1 = seg.box if seg.box is not None else _bounding_box(seg.mask)
    rows, cols = np.nonzero(seg.mask[r0:r1, c0:c1])
    rows, cols = rows + r0, cols + c0
    heights = np.zeros((rows.max() - rows.min() + 1, cols.max() - cols.min() + 1))
    heights[rows - rows.min(), cols - cols.min()] = seg.heights
    top = float(np.max(ndimage.median_filter(heights, size=3)))
    return np.array([length, width, top if top > 0.0 else float(np.max(seg.heights))])


def _shape(mask: np.ndarray, size: np.ndarray,
           box: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """[elongation, solidity, rectangularity, height_ratio], all scale invariant.

    Elongation is width / length and height_ratio is height / length of the metric size.
    Solidity and rectangularity use the image silhouette, which for a roughly downward view is
    the footprint up to scale; the hull is built from pixel corners so a filled rectangle gives 1.
    """
    length, width, height = size
    elongation = width / length if length > 0.0 else 1.0
    rows, cols = _boundary(mask, box)
    area = float(mask.sum())
    offsets = np.array([[-0.5, -0.5], [-0.5, 0.5], [0.5, -0.5], [0.5, 0.5]])
    corners = (np.column_stack([cols, rows])[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    hull = ConvexHull(corners)  # the corners of even one pixel span an area
    vertices = corners[hull.vertices]
    solidity = min(area / hull.volume, 1.0)  # a 2-D hull's volume is its area
    rectangularity = min(area / _min_area_rectangle(vertices)[0], 1.0)
    return np.array([elongation, solidity, rectangularity, height / length])


def object_outline(mask: np.ndarray) -> np.ndarray:
    """The outline of an object's pixels for display: the convex hull of their corners, (K, 2)
    image coordinates in pixels (x right, y down, origin the top-left corner of the image), in
    order around the hull; (0, 2) for an empty mask."""
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f'a mask is (H, W), got shape {mask.shape}')
    rows, cols = _boundary(mask)
    if rows.size == 0:
        return np.zeros((0, 2))
    corners = np.concatenate([np.column_stack([cols + dx, rows + dy])
                              for dx in (0.0, 1.0) for dy in (0.0, 1.0)]).astype(float)
    hull = _hull_vertices(corners)
    return corners if hull is None else hull


def _boundary(mask: np.ndarray, box: tuple[int, int, int, int] | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a mask's pixels with a 4-neighbour outside it, in image order."""
    r0, r1, c0, c1 = box if box is not None else _bounding_box(mask)
    inside = mask[r0:r1, c0:c1]
    rows, cols = np.nonzero(inside & ~ndimage.binary_erosion(inside))
    return rows + r0, cols + c0


def _hull_vertices(points: np.ndarray) -> np.ndarray | None:
    """Vertices of the 2-D convex hull of points, or None when they are (nearly) collinear."""
    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return None


def _edge_rectangles(vertices: np.ndarray) -> np.ndarray:
    """(A, 2): the sides of the rectangles enclosing a convex polygon with a side on one of its
    edge directions (every direction modulo 90 degrees once)."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2.0))
    cos, sin = np.cos(angles), np.sin(angles)
    rotation = np.stack([np.stack([cos, sin], -1), np.stack([-sin, cos], -1)], -1)  # (A, 2, 2)
    rotated = np.einsum('nd,ade->ane', vertices, rotation)
    return np.stack([np.ptp(rotated[..., 0], axis=1), np.ptp(rotated[..., 1], axis=1)], -1)


def _min_area_rectangle(vertices: np.ndarray) -> tuple[float, float, float]:
    """(area, long side, short side) of the smallest rectangle enclosing a convex polygon.

    One side of that rectangle lies on an edge of the polygon, so only edge directions are tried.
    """
    sides = _edge_rectangles(vertices)
    a, b = sides[int(np.argmin(sides[:, 0] * sides[:, 1]))]
    return float(a * b), float(max(a, b)), float(min(a, b))


def _min_width_rectangle(vertices: np.ndarray) -> tuple[float, float]:
    """(length, width) of a convex polygon: its smallest caliper width and its extent along
    that caliper. The smallest width is across one of its edges (rotating calipers), so only
    edge directions are tried; a tie goes to the squarer rectangle."""
    sides = _edge_rectangles(vertices)
    short, long = sides.min(axis=1), sides.max(axis=1)
    order = np.lexsort((long, short))
    return float(long[order[0]]), float(short[order[0]])


def _inner(mask: np.ndarray) -> np.ndarray:
    inner = ndimage.binary_erosion(mask, iterations=EDGE_MARGIN_PX)
    return inner if inner.sum() >= MIN_INNER_PIXELS else mask


def _colour(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[s*cos(h), s*sin(h), s, v] averaged over the object's inner pixels.

    HSV separates chromaticity (hue, saturation: unchanged when the light gets brighter or
    dimmer) from brightness (value). The hue is averaged as a circle, weighted by saturation,
    by averaging the chroma vectors s*(cos h, sin h): grey pixels, whose hue is noise, weigh
    nothing and red does not split at 0/360 degrees. The value is kept because it is the only
    thing that tells white from grey and black; it is the one lighting-dependent component.
    """
    hsv = rgb_to_hsv(rgb[_inner(mask)])
    angle = 2.0 * np.pi * hsv[:, 0]
    s, v = hsv[:, 1], hsv[:, 2]
    return np.array([np.mean(s * np.cos(angle)), np.mean(s * np.sin(angle)), s.mean(), v.mean()])


def _texture(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[grey_cv, gradient, high_freq_ratio] inside the eroded mask, independent of brightness.

    grey_cv is the grey standard deviation over its mean, gradient the mean Sobel magnitude per
    pixel over the mean grey, high_freq_ratio the share of the grey variance left after removing
    a 3x3 local mean (fine texture near 1, broad patterns near 0, 0 for a plain surface).
    """
    rows, cols = np.nonzero(mask)
    pad = TEXTURE_MARGIN_PX
    r0, r1 = max(rows.min() - pad, 0), rows.max() + pad + 1
    c0, c1 = max(cols.min() - pad, 0), cols.max() + pad + 1
    grey = rgb[r0:r1, c0:c1].mean(axis=2)  # only the object's neighbourhood, for speed
    inner = _inner(mask[r0:r1, c0:c1])
    values = grey[inner]
    scale = max(float(values.mean()), MIN_MEAN_GREY)
    # Sobel's kernel weighs a unit step by 8 (1-2-1 smoothing times a two-pixel difference).
    gradient = np.hypot(ndimage.sobel(grey, axis=0), ndimage.sobel(grey, axis=1)) / 8.0
    high = grey - ndimage.uniform_filter(grey, size=3)
    variance = float(values.var())
    ratio = float(np.mean(high[inner] ** 2)) / variance if variance > 1e-12 else 0.0
    return np.array([values.std() / scale, gradient[inner].mean() / scale, ratio])
