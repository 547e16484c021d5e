"""Reading a device's lamp display from a colour image (numpy/scipy only, no ROS).

The lamps are the only small dark-grey or vividly coloured blobs on a light panel. read_display
finds them by colour, keeps the blobs that look like lamps (compact, of one size), groups them
into rows by height and orders each row left to right; if the rows match the legend, each lamp
is lit when it is vivid and bright. Anything else (a lamp hidden or cut by the arm, a lamp
merged with something dark or coloured in front of it, a legend that does not fit) makes the
reading invalid. Nothing here knows the simulator, the device or its scenario.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

DARK_VALUE = 0.35       # a pixel whose brightest channel is below this (of 1) is dark
VIVID_SATURATION = 0.45  # ... or whose saturation is above this and is not dark: coloured
LIT_SATURATION = 0.5    # a lamp is lit when its mean saturation and value exceed these
LIT_VALUE = 0.45
MIN_AREA = 4            # [px] blobs smaller than this are ignored
MIN_FILL = 0.6          # a lamp fills at least this much of its bounding box
MAX_ASPECT = 5.0        # ... and is at most this elongated
MAX_IMAGE_FRACTION = 0.02  # ... and covers at most this much of the image
SIZE_RATIO = 0.55       # every lamp's area lies within [ratio, 1/ratio] x the median lamp area
ROW_GAP = 0.6           # a new row starts where centres drop by more than this x lamp height


@dataclass(frozen=True)
class DisplayReading:
    valid: bool
    message: str
    lit: tuple[bool, ...] = ()           # per legend label (row-major); empty when invalid
    brightness: tuple[float, ...] = ()   # mean brightest channel per lamp [0..1]
    lit_labels: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Blob:
    row: float      # centre [px]
    col: float
    height: int     # bounding box [px]
    width: int
    area: int
    value: float        # mean brightest channel [0..1]
    saturation: float   # mean saturation [0..1]


def read_display(rgb: np.ndarray, labels: Sequence[str], rows: Sequence[int]) -> DisplayReading:
    """Which lamps of the legend (labels row-major, rows: lamps per row) are lit in rgb.

    rgb: H x W x 3 uint8 (or float in [0, 1]). ValueError if labels and rows disagree.
    """
    rows = [int(r) for r in rows]
    labels = [str(label) for label in labels]
    if not rows or min(rows) < 1 or sum(rows) != len(labels):
        raise ValueError(f'{len(labels)} labels do not fill rows {rows}')
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] < 3 or image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError(f'expected an H x W x 3 image, got shape {image.shape}')
    colour = image[:, :, :3].astype(np.float64)
    if image.dtype == np.uint8:
        colour /= 255.0
    value = colour.max(axis=2)
    low = colour.min(axis=2)
    saturation = np.where(value > 1e-6, (value - low) / np.maximum(value, 1e-6), 0.0)
    dark = value < DARK_VALUE
    vivid = ~dark & (saturation > VIVID_SATURATION)
    blobs, clutter = _blobs(dark | vivid, value, saturation)
    legend = f'the legend has {len(labels)} in rows {rows}'
    if not blobs:
        return DisplayReading(False, f'found no lamps, {legend}')
    median = float(np.median([b.area for b in blobs]))
    odd = [b for b in blobs if not SIZE_RATIO <= b.area / median <= 1.0 / SIZE_RATIO]
    grouped = _rows(blobs)
    found = [len(r) for r in grouped]
    if found != rows:
        extra = f' ({clutter} other dark or coloured regions)' if clutter else ''
        return DisplayReading(False, f'found {len(blobs)} lamps in {len(grouped)} rows '
                              f'{found}{extra}, {legend}')
    if odd:
        return DisplayReading(False, f'{len(odd)} of {len(blobs)} lamps are cut or merged '
                              f'(area {[b.area for b in odd]} px, median {median:g} px)')
    ordered = [b for row in grouped for b in row]
    lit = tuple(bool(b.saturation > LIT_SATURATION and b.value > LIT_VALUE) for b in ordered)
    brightness = tuple(round(b.value, 4) for b in ordered)
    lit_labels = tuple(label for label, on in zip(labels, lit) if on)
    return DisplayReading(True, f'{len(ordered)} lamps in rows {found}, lit: '
                          f'{list(lit_labels)}', lit, brightness, lit_labels)


def _blobs(mask: np.ndarray, value: np.ndarray,
           saturation: np.ndarray) -> tuple[list[_Blob], int]:
    """Lamp-like blobs of the mask, and how many other (large or ragged) blobs it has."""
    labelled, count = ndimage.label(mask)
    blobs: list[_Blob] = []
    clutter = 0
    limit = MAX_IMAGE_FRACTION * mask.size
    for index, box in enumerate(ndimage.find_objects(labelled), start=1):
        if box is None:
            continue
        inside = labelled[box] == index
        area = int(inside.sum())
        if area < MIN_AREA:
            continue
        height = box[0].stop - box[0].start
        width = box[1].stop - box[1].start
        aspect = max(height, width) / max(1, min(height, width))
        if area > limit or area < MIN_FILL * height * width or aspect > MAX_ASPECT:
            clutter += 1
            continue
        rows, cols = np.nonzero(inside)
        blobs.append(_Blob(
            row=float(rows.mean()) + box[0].start, col=float(cols.mean()) + box[1].start,
            height=height, width=width, area=area,
            value=float(value[box][inside].mean()),
            saturation=float(saturation[box][inside].mean())))
    return blobs, clutter


def _rows(blobs: list[_Blob]) -> list[list[_Blob]]:
    """Blobs grouped into rows (top to bottom), each row ordered left to right."""
    ordered = sorted(blobs, key=lambda b: b.row)
    height = float(np.median([b.height for b in blobs]))
    rows: list[list[_Blob]] = [[ordered[0]]]
    for blob in ordered[1:]:
        if blob.row - rows[-1][-1].row > ROW_GAP * height:
            rows.append([])
        rows[-1].append(blob)
    return [sorted(row, key=lambda b: b.col) for row in rows]
