"""Pictures of a run: `jellywarp plot RUN.h5` draws a frame's speed, streamlines and pressure,
and for a bell run its velocity over the cycles (the paper's Fig. 4) and the vorticity (Fig. 3);
and an evolution's fitness, contours and genes (plot_evolution, after `jellywarp evolve`)."""

import tomllib
from pathlib import Path

import h5py
import numpy as np

from jellywarp.bell import BellKinematics
from jellywarp.genome import Genome
from jellywarp.scene import stored_scene

# matplotlib is imported inside the drawing functions: it is heavy, a simulation needs none of
# it, and its Agg backend must be chosen before pyplot is imported


def plot_frame(run: Path, out: Path, frame: int = -1) -> Path:
    """PNG of one frame of run.h5: speed with streamlines, and pressure. Returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(run, "r") as f:
        scene = tomllib.loads(f.attrs["scene"])
        t = f["frames/time"][frame]
        x = f["frames/fluid/x"][frame]
        u = f["frames/fluid/u"][frame]
        p = f["frames/fluid/p"][frame]
    nx, ny = scene["domain"]["resolution"]
    xs, ys, extent = _grid_extent(x, nx, ny, scene["domain"]["size"][0] / nx)
    ux, uy = u[:, 0].reshape(ny, nx), u[:, 1].reshape(ny, nx)
    speed = np.hypot(ux, uy)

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


def _grid_extent(x: np.ndarray, nx: int, ny: int, h: float):
    """Node coordinates along x and y and the image extent of a frame's nodes (world) [m]."""
    xs, ys = x[:nx, 0], x[::nx, 1][:ny]
    return xs, ys, (xs[0] - h / 2, xs[-1] + h / 2, ys[0] - h / 2, ys[-1] + h / 2)


def vorticity(u: np.ndarray, nx: int, ny: int, h: float) -> np.ndarray:
    """omega = dv/dx - du/dy [1/s] on the node grid (ny, nx), central differences."""
    ux, uy = u[:, 0].reshape(ny, nx), u[:, 1].reshape(ny, nx)
    return np.gradient(uy, h, axis=1) - np.gradient(ux, h, axis=0)


def swim_png_paths(frame_png: Path) -> tuple[Path, Path]:
    """A bell run's two other PNGs, named after the frame's: X.png -> (X_bell_velocity.png,
    X_vorticity.png), beside it."""
    return (frame_png.with_name(f"{frame_png.stem}_bell_velocity{frame_png.suffix}"),
            frame_png.with_name(f"{frame_png.stem}_vorticity{frame_png.suffix}"))


def plot_swim(run: Path, velocity_png: Path, vorticity_png: Path, frame: int = -1) -> list[Path]:
    """The bell's PNGs: its velocity over each cycle and the distance swum (the paper's Fig. 4)
    to ``velocity_png``, and the vorticity with the contour at one frame (Fig. 3) to
    ``vorticity_png``. Returns the paths written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(run, "r") as f:
        scene = tomllib.loads(f.attrs["scene"])
        t, v, y = (f[f"steps/{k}"][:] for k in ("time", "body_v", "body_y"))
        frame = frame % f["frames/time"].shape[0]
        tf = f["frames/time"][frame]
        x = f["frames/fluid/x"][frame]
        u = f["frames/fluid/u"][frame]
        active = f["frames/fluid/active"][frame]
        contour = f["frames/bell/contour"][frame]
    bell = scene["bell"]
    period = bell["t_cont"] + bell["t_exp"]
    nx, ny = scene["domain"]["resolution"]
    h = scene["domain"]["size"][0] / nx
    for png in (velocity_png, vorticity_png):
        png.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    if len(t):   # a run stopped in its first step has no step to draw
        paths.append(_plot_bell_velocity(scene, t, v, y, velocity_png))
    xs, ys, extent = _grid_extent(x, nx, ny, h)
    w = np.ma.masked_where(~active.reshape(ny, nx), vorticity(u, nx, ny, h))
    lim = float(np.percentile(np.abs(w.compressed()), 99)) or 1.0
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=110)
    im = ax.imshow(w, origin="lower", extent=extent, cmap="RdBu_r", vmin=-lim, vmax=lim)
    ax.fill(contour[:, 0], contour[:, 1], color="0.85", ec="k", lw=0.8)
    fig.colorbar(im, ax=ax, label="vorticity [1/s] (range: 99th percentile)", extend="both")
    phase = (tf % period) / period
    ax.set_title(f"{scene['name']}: vorticity, t = {tf:.3g} s ({phase:.2f} of a cycle)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    fig.tight_layout()
    paths.append(vorticity_png)
    fig.savefig(paths[-1])
    plt.close(fig)
    return paths


def _plot_bell_velocity(scene: dict, t, v, y, path: Path) -> Path:
    """The paper's Fig. 4: the bell's velocity over each cycle, and the distance swum."""
    import matplotlib.pyplot as plt
    bell = scene["bell"]
    period = bell["t_cont"] + bell["t_exp"]
    fig, (ax, ay) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    cycle = np.floor(t / period - 1e-9).astype(int)
    cmap = plt.get_cmap("viridis")
    last = max(cycle.max(), 1)
    for c in np.unique(cycle):
        sel = cycle == c
        ax.plot(t[sel] - c * period, 1e3 * v[sel], color=cmap(c / last), lw=1.2,
                label=f"cycle {c + 1}" if c in (0, cycle.max()) else None)
    ax.axvline(bell["t_cont"], color="grey", ls="--", lw=0.8)
    ax.text(bell["t_cont"], ax.get_ylim()[1], " end of contraction", va="top", fontsize=8)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time in the cycle [s]")
    ax.set_ylabel("bell velocity [mm/s]")
    ax.set_title(f"{scene['name']}: bell velocity over each cycle")
    ax.legend()
    ay.plot(t, 1e3 * y, color="C0")
    ends = np.arange(1, int(t[-1] / period + 1e-9) + 1) * period
    if len(ends):
        yend = np.interp(ends, t, y)
        per = np.diff(yend, prepend=0.0)
        ay.plot(ends, 1e3 * yend, "o", color="C0", ms=3)
        ay2 = ay.twinx()
        ay2.bar(ends - period / 2, 1e3 * per, width=0.8 * period, alpha=0.25, color="C1")
        ay2.set_ylabel("distance per cycle [mm] (bars)", color="C1")
    ay.set_xlabel("time [s]")
    ay.set_ylabel("distance swum [mm]")
    ay.set_title("distance swum")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def read_evolution(run: Path) -> dict:
    """What the evolution figures draw, read from evolve.h5: its scene, optimizer, gene names,
    per generation best, mean and worst (``generations``), every creature's generation, genes,
    fitness and feasibility (``creatures``), the best creature's genes and the initial
    creature's fitness (None in a file without it)."""
    with h5py.File(run, "r") as f:
        creatures = {k: f["creatures"][k][:] for k in ("generation", "genes", "fitness",
                                                       "feasible")}
        initial = f["initial"].attrs["fitness"] if "initial" in f else None
        if initial is None and (creatures["generation"] == -1).any():
            initial = creatures["fitness"][creatures["generation"] == -1][0]
        return dict(scene=stored_scene(tomllib.loads(f.attrs["scene"])),
                    generations={k: f["generations"][k][:] for k in f["generations"]},
                    creatures=creatures, names=list(f.attrs["gene_names"]),
                    best_genes=f.attrs.get("best_genes"), optimizer=f.attrs["optimizer"],
                    initial_fitness=None if initial is None else float(initial))


def plot_evolution(run: Path, out: Path) -> list[Path]:
    """PNGs of an evolution (evolve.h5): fitness.png (``fitness_figure``), contours.png (the
    best creature's rest and contracted contours over the initial creature's) and genes.png
    (``genes_figure``). Returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evo = read_evolution(run)
    figures = [("fitness.png", fitness_figure(evo)), ("contours.png", contours_figure(evo)),
               ("genes.png", genes_figure(evo))]
    paths = []
    for name, fig in figures:
        if fig is not None:
            paths.append(out / name)
            fig.savefig(paths[-1])
            plt.close(fig)
    return paths


def fitness_figure(evo: dict):
    """The population's best, mean and worst fitness against generation, and the initial
    creature's (generation -1, a star and a dotted line across)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    scene, g = evo["scene"], evo["generations"]
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    for key, style in (("best", "o-"), ("mean", "s--"), ("worst", "v:")):
        values = np.where(np.isfinite(g[key]), g[key], np.nan)
        ax.plot(g["generation"], values, style, label=key, markersize=3)
    if evo["initial_fitness"] is not None:
        f0 = evo["initial_fitness"]
        ax.axhline(f0, color="0.4", ls=":", lw=0.8)
        ax.plot([-1], [f0], "*", color="k", markersize=9,
                label=f"initial creature ({f0:.4g}), generation -1")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel(f"fitness (eq. 13, {scene.fitness.normalise} scale)")
    ax.set_title(f"{scene.name}: {evo['optimizer']}, population's fitness")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def contours_figure(evo: dict):
    """The best creature's rest and contracted contours over the initial creature's (None when
    no creature was feasible)."""
    import matplotlib.pyplot as plt
    if evo["best_genes"] is None:
        return None
    scene = evo["scene"]
    genome = Genome(scene)
    best = genome.scene_of([gene.scaled(v) for gene, v in zip(genome.genes, evo["best_genes"])])
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=110)
    for bell, colour, label in ((scene.bell, "0.5", "initial"), (best.bell, "C3", "best")):
        kin = BellKinematics(bell)
        for phase, style in ((0.0, "-"), (1.0, "--")):
            c = kin.contour_at_phase(phase)
            c = np.vstack([c, c[:1]])
            state = "rest" if phase == 0.0 else "contracted"
            ax.plot(1e3 * c[:, 0], 1e3 * c[:, 1], style, color=colour, label=f"{label}, {state}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"best creature: t_cont {best.bell.t_cont:.3g} s, t_exp {best.bell.t_exp:.3g} s")
    ax.legend(fontsize=7, loc="lower center", ncol=2)
    fig.tight_layout()
    return fig


def genes_figure(evo: dict):
    """Every creature's genes over the generations (the initial creature at -1), coloured by
    its fitness on one scale (the colour bar), the infeasible as red crosses."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.ticker import MaxNLocator
    scene, names, creatures = evo["scene"], evo["names"], evo["creatures"]
    fig, axes = plt.subplots(len(names), 1, figsize=(7.2, 1.8 * len(names) + 0.6), dpi=110,
                             sharex=True, squeeze=False, layout="constrained")
    ok = creatures["feasible"]
    scored = creatures["fitness"][ok & np.isfinite(creatures["fitness"])]
    scale = Normalize(scored.min(), scored.max()) if len(scored) else Normalize(0.0, 1.0)
    for k, (ax, name) in enumerate(zip(axes[:, 0], names)):
        dots = ax.scatter(creatures["generation"][ok], creatures["genes"][ok, k], s=6,
                          c=creatures["fitness"][ok], cmap="viridis", norm=scale)
        ax.scatter(creatures["generation"][~ok], creatures["genes"][~ok, k], s=8, marker="x",
                   color="C3", label="infeasible" if k == 0 and (~ok).any() else None)
        ax.set_ylabel(name, fontsize=7)
    fig.colorbar(dots, ax=axes[:, 0].tolist(),
                 label=f"fitness (eq. 13, {scene.fitness.normalise} scale)")
    axes[-1, 0].xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[-1, 0].set_xlabel("generation (-1: the initial creature)")
    axes[0, 0].set_title(f"{scene.name}: genes over the generations (colour: fitness)")
    if (~ok).any():
        axes[0, 0].legend(fontsize=7)
    return fig
