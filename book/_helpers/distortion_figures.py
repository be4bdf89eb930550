"""Figures of the distortion chapter: what a lens does to a square grid.

The chapter calls each function once; the mathematics stays in the chapter,
the matplotlib code here. The distortion itself is passed in (for example
:func:`camlib.distort`), so the figure shows exactly the model the chapter
derives.
"""

from __future__ import annotations

import numpy as np

__all__ = ["grid_lines", "distorted_grids"]


def grid_lines(extent: float = 0.6, lines: int = 9, samples: int = 121) -> np.ndarray:
    """A square grid of normalised image coordinates, as polylines.

    Parameters
    ----------
    extent : float
        Half-width of the square: the grid spans ``[-extent, extent]^2`` on
        the plane z = 1 (normalised units, origin at the principal point).
    lines : int
        Number of vertical lines, and of horizontal lines.
    samples : int
        Points per line.

    Returns
    -------
    ndarray, shape (2 * lines, samples, 2)
        The vertical lines first, then the horizontal ones; points are rows.

    Examples
    --------
    >>> g = grid_lines(1.0, 3, 5)
    >>> g.shape
    (6, 5, 2)
    >>> g[0, :, 0].tolist()   # the first vertical line is x = -1
    [-1.0, -1.0, -1.0, -1.0, -1.0]
    """
    ticks = np.linspace(-extent, extent, lines)
    s = np.linspace(-extent, extent, samples)
    vertical = np.stack(np.broadcast_arrays(ticks[:, None], s[None, :]), axis=-1)
    horizontal = vertical[..., ::-1]
    return np.concatenate([vertical, horizontal], axis=0)


def distorted_grids(distort, cases, *, extent: float = 0.6, lines: int = 9, figsize=None):
    """One panel per distortion: the ideal grid (grey) and its distorted image.

    Parameters
    ----------
    distort : callable
        ``distort(points_norm, dist) -> points_norm``, points ``(..., N, 2)``
        (for example :func:`camlib.distort`).
    cases : dict
        Panel title -> distortion coefficients, passed to ``distort`` as is.
    extent, lines : float, int
        The grid, as for :func:`grid_lines`.
    figsize : (float, float), optional
        Figure size in inches; by default 3 inches per panel.

    Returns
    -------
    matplotlib.figure.Figure
        Already closed in pyplot: a notebook shows it once, as the cell's
        value, and no figure is left open.
    """
    import matplotlib.pyplot as plt

    grid = grid_lines(extent, lines)
    n = len(cases)
    fig, axes = plt.subplots(1, n, figsize=figsize or (3.0 * n, 3.2), squeeze=False)
    plt.close(fig)
    lim = 1.4 * extent
    for ax, (title, dist) in zip(axes[0], cases.items()):
        bent = distort(grid, dist)
        for ideal, line in zip(grid, bent):
            ax.plot(ideal[:, 0], ideal[:, 1], color="0.8", lw=0.8)
            ax.plot(line[:, 0], line[:, 1], color="C0", lw=1.2)
        ax.set_title(title, fontsize=10)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(lim, -lim)  # y down, as in the camera frame and the image
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    return fig
