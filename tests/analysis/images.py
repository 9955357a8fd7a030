"""Checks for written pictures: the expected pixel size, and not blank."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from matplotlib.image import imread

from ens3.analysis.figure import DPI


def png_pixels(path: Path) -> np.ndarray:
    """The RGB pixels of a PNG, floats in [0, 1]."""
    return np.asarray(imread(path))[..., :3]


def assert_picture(path: Path, size_in: tuple[float, float], min_ink: float = 0.01,
                   colours: tuple[str, ...] = ()) -> np.ndarray:
    """``path`` is a PNG of ``size_in`` inches at the house DPI, with at least ``min_ink`` of
    its pixels not white, and (roughly) each hex colour of ``colours`` present; its pixels."""
    pixels = png_pixels(path)
    w, h = size_in
    assert pixels.shape[:2] == (round(h * DPI), round(w * DPI))
    ink = (pixels < 0.95).any(axis=-1).mean()
    assert ink > min_ink, f"{path}: only {ink:.2%} of the pixels are not white"
    for c in colours:
        rgb = np.array([int(c[k:k + 2], 16) / 255 for k in (1, 3, 5)])
        near = (np.abs(pixels - rgb).max(axis=-1) < 0.08).sum()
        assert near > 20, f"{path}: colour {c} hardly appears ({near} pixels)"
    return pixels


def assert_svg(path: Path, min_paths: int = 10) -> None:
    """``path`` is an SVG document with at least ``min_paths`` drawn paths."""
    root = ET.parse(path).getroot()
    assert root.tag.endswith("svg")
    paths = [e for e in root.iter() if e.tag.endswith("path")]
    assert len(paths) >= min_paths
