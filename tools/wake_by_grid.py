"""The wake of one bell scene run on several grids, side by side: the vorticity around the bell
at chosen frames (one row per run, one column per time) and a table of the water's kinetic
energy by distance from the contour at those frames. Reads run.h5 files written with frames
(`--set output.frame_interval=1` writes one at the end of each cycle).

    python tools/wake_by_grid.py RUN_DIR [RUN_DIR ...] --times 2,5,10 --png wake.png
"""

import argparse
from pathlib import Path

import h5py
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jellywarp.plots import vorticity  # noqa: E402

SHELLS = (0.0, 1.0, 2.0, 3e-3, 1e-2, 3e-2, np.inf)   # [h, h, h, m, m, m, m]: see shells()


def contour_distance(x: np.ndarray, contour: np.ndarray) -> np.ndarray:
    """Each point's distance to the closed polygon ``contour`` [m]."""
    d = np.full(len(x), np.inf)
    for a, b in zip(contour, np.roll(contour, -1, axis=0)):
        ab = b - a
        t = np.clip((x - a) @ ab / (ab @ ab), 0.0, 1.0)
        d = np.minimum(d, np.linalg.norm(x - (a + t[:, None] * ab), axis=1))
    return d


def shells(h: float) -> list:
    """The distance shells of the table: [0, h), [h, 2h), [2h, 3 mm), [3, 10), [10, 30), 30+ mm."""
    edges = [SHELLS[0], SHELLS[1] * h, SHELLS[2] * h, *SHELLS[3:]]
    return list(zip(edges[:-1], edges[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (or run.h5 files)")
    parser.add_argument("--times", default="2,5,10", help="frame times [s], comma-separated")
    parser.add_argument("--png", type=Path, default=Path("wake_by_grid.png"))
    parser.add_argument("--window", type=float, default=0.1,
                        help="half width of the picture around the bell [m]")
    args = parser.parse_args()
    times = [float(t) for t in args.times.split(",")]
    fig, axes = plt.subplots(len(args.runs), len(times), squeeze=False,
                             figsize=(3.6 * len(times), 3.2 * len(args.runs)))
    print(f"{'run':24s} {'t':>5s} {'h mm':>6s} {'KE uJ/m':>9s}  by distance: "
          "[0,h) [h,2h) [2h,3mm) [3,10mm) [10,30mm) 30mm+")
    for row, run in enumerate(args.runs):
        path = run / "run.h5" if run.is_dir() else run
        with h5py.File(path, "r", locking=False) as f:
            frame_times = f["frames/time"][:]
            for col, t in enumerate(times):
                k = int(np.argmin(abs(frame_times - t)))
                x = f["frames/fluid/x"][k]
                u = f["frames/fluid/u"][k]
                active = f["frames/fluid/active"][k]
                contour = f["frames/bell/contour"][k]
                h = x[1, 0] - x[0, 0]
                nx = int(np.argmax(x[1:, 0] < x[:-1, 0])) + 1
                ny = len(x) // nx
                energy = 0.5 * 1000.0 * (u**2).sum(axis=1) * h * h
                distance = contour_distance(x, contour)
                parts = [energy[active & (distance >= lo) & (distance < hi)].sum()
                         for lo, hi in shells(h)]
                print(f"{str(run)[-24:]:24s} {frame_times[k]:5.1f} {h * 1e3:6.3f} "
                      f"{energy[active].sum() * 1e6:9.3f}  "
                      + " ".join(f"{p * 1e6:7.3f}" for p in parts))
                omega = np.where(active.reshape(ny, nx), vorticity(u, nx, ny, h), np.nan)
                centre = contour.mean(axis=0)
                ax = axes[row, col]
                mesh = ax.pcolormesh(x[:, 0].reshape(ny, nx) - centre[0],
                                     x[:, 1].reshape(ny, nx) - centre[1], omega,
                                     cmap="RdBu_r", vmin=-1, vmax=1, shading="auto")
                ax.fill(*(contour - centre).T, color="0.6")
                ax.set_xlim(-args.window, args.window)
                ax.set_ylim(-1.2 * args.window, 0.6 * args.window)
                ax.set_aspect("equal")
                ax.set_title(f"h = {h * 1e3:.2f} mm, t = {frame_times[k]:.0f} s", fontsize=9)
    fig.colorbar(mesh, ax=axes, shrink=0.6, label="vorticity [1/s]")
    fig.savefig(args.png, dpi=110)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
