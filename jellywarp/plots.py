"""Pictures of a run: `jellywarp plot RUN.h5` draws a frame's speed, streamlines and pressure."""

import tomllib
from pathlib import Path

import h5py
import numpy as np


def plot_frame(run: Path, out: Path, frame: int = -1) -> Path:
    """PNG of one frame of run.h5: speed with streamlines, and pressure. Returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(run, "r") as f:
        scene = tomllib.loads(f.attrs["scene"])
        t = f["frames/time"][frame]
        u = f["frames/fluid/u"][frame]
        p = f["frames/fluid/p"][frame]
    nx, ny = scene["domain"]["resolution"]
    (ox, oy), (sx, sy) = scene["domain"]["origin"], scene["domain"]["size"]
    xs = ox + (np.arange(nx) + 0.5) * sx / nx
    ys = oy + (np.arange(ny) + 0.5) * sy / ny
    ux, uy = u[:, 0].reshape(ny, nx), u[:, 1].reshape(ny, nx)
    speed = np.hypot(ux, uy)
    extent = (ox, ox + sx, oy, oy + sy)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), dpi=110)
    im = axes[0].imshow(speed, origin="lower", extent=extent, cmap="viridis")
    if speed.max() > 0:
        axes[0].streamplot(xs, ys, ux, uy, color="white", linewidth=0.6, density=1.4,
                           arrowsize=0.6)
    fig.colorbar(im, ax=axes[0], label="|u| [m/s]")
    axes[0].set_title(f"{scene['name']}: speed and streamlines, t = {t:.3g} s")
    lim = float(np.percentile(np.abs(p), 98)) or 1.0  # corner singularities would wash it out
    im = axes[1].imshow(p.reshape(ny, nx), origin="lower", extent=extent, cmap="RdBu_r",
                        vmin=-lim, vmax=lim)
    fig.colorbar(im, ax=axes[1], label="p [Pa] (mean zero)", extend="both")
    axes[1].set_title("pressure (colour range: 98th percentile of |p|)")
    for ax in axes:
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
