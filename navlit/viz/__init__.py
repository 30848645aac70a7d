"""Plotting helpers shared by every chapter, and meshcat scenes as static HTML.

``use_style()`` sets the book's matplotlib style (colour-blind-safe Okabe–Ito cycle, labelled
axes, readable sizes); :class:`StaticScene` builds a meshcat scene with meshcat's own API and
renders it as one self-contained HTML page (no server).
"""

from __future__ import annotations

import matplotlib as mpl

from .meshcat_static import StaticScene, grid_scene, occupancy_mesh

__all__ = ["COLORS", "use_style", "StaticScene", "grid_scene", "occupancy_mesh", "label_panels", "glue", "show_grid", "show_belief",
           "show_values", "plot_cells"]

#: Okabe–Ito colour-blind-safe palette.
COLORS: dict[str, str] = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky": "#56B4E9",
    "green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "purple": "#CC79A7",
}

_CYCLE = [COLORS[k] for k in ("blue", "orange", "green", "vermillion", "purple", "sky", "yellow", "black")]

STYLE: dict = {
    "figure.figsize": (7.0, 4.0),
    "figure.dpi": 110,
    "savefig.dpi": 150,
    "savefig.bbox": "tight",
    "axes.prop_cycle": mpl.cycler(color=_CYCLE),
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "legend.frameon": False,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "image.cmap": "viridis",
    "image.origin": "lower",
    "font.size": 10,
}


def use_style() -> None:
    """Apply the book's figure style (idempotent). Every chapter notebook calls this first."""
    mpl.rcParams.update(STYLE)


def label_panels(axes, labels="abcdefghijklmnop", loc=(-0.02, 1.04)) -> None:
    """Put (a), (b), … above the top-left corner of each axis, as the thesis' figures do."""
    for ax, lab in zip(getattr(axes, "flat", axes), labels):
        ax.text(*loc, f"({lab})", transform=ax.transAxes, fontweight="bold", va="bottom", ha="right")


def glue(name: str, value, display: bool = False):
    """``myst_nb.glue`` when myst-nb is installed (book builds), else a no-op; returns ``value``.
    Notebooks use it to put computed numbers into the text with ``{glue:text}``."""
    try:
        from myst_nb import glue as _glue
    except ImportError:  # running without the book extras
        return value
    _glue(name, value, display=display)
    return value


def show_grid(ax, image, *, extent=None, title: str | None = None, cmap="gray_r", vmin=0.0, vmax=1.0,
              **kwargs):
    """Show a grid (row 0 at the bottom) with equal aspect, no ticks; returns the image artist."""
    im = ax.imshow(image, origin="lower", extent=extent, cmap=cmap, vmin=vmin, vmax=vmax,
                   interpolation="nearest", **kwargs)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    if title:
        ax.set_title(title)
    return im


def show_belief(ax, occupied, belief, pose=None, *, floor: float = 1e-4, title: str | None = None):
    """A probability over cells on a log colour scale (white below ``floor``), walls in gray,
    and the true ``pose`` circled."""
    import numpy as np
    from matplotlib.colors import LogNorm

    show_grid(ax, occupied, vmax=3, title=title)
    im = ax.imshow(np.ma.masked_less(belief, floor), origin="lower", cmap="magma_r",
                   norm=LogNorm(floor, 1), interpolation="nearest")
    if pose is not None:
        plot_cells(ax, pose, "o", mfc="none", mec=COLORS["sky"], ms=8, mew=2)
    return im


def show_values(ax, occupied, values, *, label: str = "$V(g)$", title: str | None = None):
    """A value per free cell (walls blank) with a colour bar."""
    import numpy as np
    import matplotlib.pyplot as plt

    im = ax.imshow(np.where(occupied, np.nan, values), origin="lower", interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    if title:
        ax.set_title(title)
    plt.colorbar(im, ax=ax, label=label)
    return im


def plot_cells(ax, cells, *args, **kwargs):
    """Plot (i, j) cell indices (N, 2) at their centres on an axis drawn by :func:`show_grid`."""
    import numpy as np

    c = np.asarray(cells).reshape(-1, 2)
    return ax.plot(c[:, 1], c[:, 0], *args, **kwargs)
