"""What every figure of a run shares: matplotlib without a display, saving, a readable equal-aspect
view of a path, the landing's contact and release marked."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

DPI = 110
CONTACT_COLOR = "tab:red"
RELEASE_COLOR = "tab:green"


def new_figure(rows: int = 1, cols: int = 1, **kwargs):
    """``plt.subplots`` (Agg backend)."""
    return plt.subplots(rows, cols, **kwargs)


def save(fig, path, dpi: int = DPI) -> Path:
    """Writes ``fig`` as a PNG to ``path`` (its folder created) and closes it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def equal_view(ax, xs, ys, min_ratio: float = 0.4, pad: float = 0.05, nbins: int = 6) -> None:
    """Equal scales on both axes of a path view, the limits spanning ``xs`` and ``ys`` (arrays of
    every plotted coordinate) with ``pad`` m around, neither span under ``min_ratio`` times the
    other (a landing's few-centimetre side view would otherwise be a sliver with its x ticks on top
    of each other), at most ``nbins`` ticks per axis."""
    xs, ys = np.asarray(xs, float).ravel(), np.asarray(ys, float).ravel()
    xs, ys = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    (x0, x1), (y0, y1) = (xs.min() - pad, xs.max() + pad), (ys.min() - pad, ys.max() + pad)
    wx, wy = x1 - x0, y1 - y0
    if wx < min_ratio * wy:
        grow = (min_ratio * wy - wx) / 2
        x0, x1 = x0 - grow, x1 + grow
    elif wy < min_ratio * wx:
        grow = (min_ratio * wx - wy) / 2
        y0, y1 = y0 - grow, y1 + grow
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.xaxis.set_major_locator(MaxNLocator(nbins))
    ax.yaxis.set_major_locator(MaxNLocator(nbins))


def mark_landing(axes, contact_s=None, release_s=None, t_end=None) -> None:
    """The landing on time axes: a red line at the contact, a green one at the release, the landing
    (contact to release) shaded; legend entries on the first axes."""
    for k, ax in enumerate(np.ravel(axes)):
        if contact_s is not None and np.isfinite(contact_s):
            ax.axvline(contact_s, color=CONTACT_COLOR, lw=1, label="contact" if k == 0 else None)
            end = release_s if release_s is not None and np.isfinite(release_s) else t_end
            if end is not None:
                ax.axvspan(contact_s, end, color=CONTACT_COLOR, alpha=0.07)
        if release_s is not None and np.isfinite(release_s):
            ax.axvline(release_s, color=RELEASE_COLOR, lw=1, label="release" if k == 0 else None)
