"""The notation table: the slides' symbols, OpenCV's names and camlib's names.

Every chapter, docstring and exercise uses these names. The table is data, so
that the book can print it and the tests can check that camlib's functions and
arguments really carry the names it gives.

The slides use two sets of names for the same intrinsics: the pinhole chapters
write ``f_u, f_v, c_u, c_v`` (pixels) and keep ``c_x, c_y`` for the principal
point in the sensor's normalised units; the collinearity and distortion slides
write ``f_x, f_y, c_x, c_y`` for the pixel quantities, as OpenCV does. camlib
follows the first set in the physical model (``camlib.intrinsics``) and
OpenCV's camera matrix ``K`` everywhere else.

>>> row = NOTATION["f_u"]
>>> row.opencv
'fx = K[0, 0]'
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Symbol", "NOTATION", "FRAMES", "as_markdown"]


class Symbol(NamedTuple):
    """One row of the notation table."""

    slides: str  #: the symbol as the slides write it (LaTeX)
    opencv: str  #: OpenCV's name for the same quantity, or "" if it has none
    camlib: str  #: camlib's argument or attribute name
    unit: str  #: metres, pixels, normalised (sensor widths), or dimensionless
    meaning: str


_ROWS = [
    # name       slides                       OpenCV                    camlib         unit
    ("x_c", Symbol(r"(x_c, y_c, z_c)", "", "points_cam", "metres", "a point in the camera frame")),
    ("x_t", Symbol(r"(x_t, y_t, z_t)", "objectPoints", "points_world", "metres", "a point in the terrain (world) frame")),
    ("f", Symbol(r"f", "", "f", "metres", "focal length: distance from the focal point O_c to the image plane")),
    ("x_p", Symbol(r"(x_p, y_p, z_p)", "", "points_plane", "metres", "projection onto the image plane z = f")),
    ("s_w", Symbol(r"s_w,\ s_h", "", "sensor_size", "metres", "sensor width and height")),
    ("c_x", Symbol(r"(c_x, c_y)", "", "principal_point", "sensor widths / heights", "principal point C in the sensor frame (0 at the sensor's centre O_s)")),
    ("x_s", Symbol(r"(x_s, y_s)", "", "points_sensor", "sensor widths / heights", "a point in the normalised sensor frame")),
    ("i_w", Symbol(r"i_w,\ i_h", "imageSize = (width, height)", "image_size", "pixels", "image width and height")),
    ("p_w", Symbol(r"p_w,\ p_h", "", "pixel_size", "metres", "pixel width and height: s_w / i_w, s_h / i_h")),
    ("f_u", Symbol(r"f_u,\ f_v", "fx = K[0, 0]", "K[0, 0], K[1, 1]", "pixels", "horizontal and vertical focal lengths (the collinearity slides' f_x, f_y)")),
    ("c_u", Symbol(r"c_u,\ c_v", "cx = K[0, 2]", "K[0, 2], K[1, 2]", "pixels", "principal point in the image (the collinearity slides' c_x, c_y)")),
    ("gamma", Symbol(r"\gamma", "K[0, 1]", "K[0, 1]", "pixels", "skew (zero on the slides; Zhang's calibration may estimate it)")),
    ("u", Symbol(r"(u, v)", "imagePoints", "pixels", "pixels", "a point in the image frame; camlib and OpenCV put pixel centres at whole numbers")),
    ("R", Symbol(r"R = [r_{ij}]", "cv2.Rodrigues(rvec)[0]", "R", "dimensionless", "rotation terrain -> camera")),
    ("t", Symbol(r"(t_x, t_y, t_z)", "tvec", "t", "metres", "translation terrain -> camera")),
    ("s", Symbol(r"(s_x, s_y, s_z)", "", "scale", "dimensionless", "per-axis scale of the slides' pose T S R (1 for a rigid pose)")),
    ("K_i", Symbol(r"K_1, K_2, K_3, \dots", "k1, k2, k3", "radial", "dimensionless", "Brown's radial distortion coefficients")),
    ("P_j", Symbol(r"P_1, P_2, P_3, \dots", "p1, p2", "tangential", "dimensionless", "Brown's tangential (decentring) coefficients")),
    ("dist_slides", Symbol(r"[K_1\ K_2\ K_3\ P_1\ P_2]", "", "dist_slides", "dimensionless", "the slides' order of the five distortion terms")),
    ("dist", Symbol(r"", "distCoeffs = (k1, k2, p1, p2[, k3[, k4, k5, k6]])", "dist", "dimensionless", "OpenCV's order, used by every camlib entry point")),
    ("x_n", Symbol(r"(x_c / z_c,\ y_c / z_c)", "", "points_norm", "normalised (z = 1)", "normalised image coordinates, where Brown's model applies")),
]

#: Symbol key -> :class:`Symbol`.
NOTATION: dict[str, Symbol] = dict(_ROWS)

#: Frame names used in function names, in the order light travels.
FRAMES = {
    "world": "terrain frame <O_t, X_t, Y_t, Z_t> of the slides (OpenCV's object points)",
    "cam": "camera frame <O_c, X_c, Y_c, Z_c>: X right, Y down, Z forward (optical axis)",
    "plane": "the image plane z = f, in the camera frame (metres)",
    "norm": "normalised image coordinates on the plane z = 1",
    "sensor": "sensor frame <O_s, X_s, Y_s>, normalised by the sensor size",
    "image": "image frame <O_i, u, v>, in pixels",
}


def as_markdown() -> str:
    """The notation table as Markdown, for the book: the names, then the meanings.

    Two narrow tables read better on a page than one wide one.

    >>> as_markdown().splitlines()[0]
    '| slides | camlib | OpenCV |'
    """
    names = ["| slides | camlib | OpenCV |", "|---|---|---|"]
    meanings = ["| slides | unit | meaning |", "|---|---|---|"]
    for s in NOTATION.values():
        slides = f"${s.slides}$" if s.slides else ""
        opencv = f"`{s.opencv}`" if s.opencv else ""
        names.append(f"| {slides} | `{s.camlib}` | {opencv} |")
        meanings.append(f"| {slides} | {s.unit} | {s.meaning} |")
    return "\n".join(names + [""] + meanings)
