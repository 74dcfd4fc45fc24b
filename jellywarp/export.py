"""ParaView export of a run through pyvista: per frame, the water's nodes as points with
velocity, pressure, vorticity and the active flag, and the revolved bell surface; a ``.pvd``
collection that ParaView opens as an animation (part 0 the water, part 1 the bell)."""

import tomllib
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

from jellywarp.mesh import bell_mesh
from jellywarp.plots import vorticity
from jellywarp.render import frame_range
from jellywarp.scene import Render, SceneError


def export_vtk(run: Path, out: Path, frames: str | None = None) -> Path:
    """Write ``out/fluid_NNNNN.vtp``, ``out/bell_NNNNN.vtp`` (a bell run) and ``out/run.pvd``."""
    try:
        import pyvista as pv   # optional (jellywarp[vtk]), imported only when exporting
    except ModuleNotFoundError:
        raise ModuleNotFoundError("pyvista (the export needs it: pip install jellywarp[vtk], or "
                                  "./setup.sh)") from None
    out.mkdir(parents=True, exist_ok=True)
    with h5py.File(run, "r") as f:
        scene = tomllib.loads(f.attrs["scene"])
        nx, ny = scene["domain"]["resolution"]
        h = scene["domain"]["size"][0] / nx
        times = f["frames/time"][:]
        chosen = frame_range(frames, len(times))
        if not len(chosen):
            raise SceneError(f"--frames {frames}: no frame of the {len(times)} in the run selected")
        bell = "frames/bell/contour" in f
        segments = (Render(**scene["render"]) if "render" in scene else Render()).segments
        entries = []
        for k in chosen:
            x, u = f["frames/fluid/x"][k], f["frames/fluid/u"][k]
            fluid = pv.PolyData(np.column_stack([x, np.zeros(len(x))]))
            fluid.point_data["velocity"] = np.column_stack([u, np.zeros(len(u))])
            fluid.point_data["pressure"] = f["frames/fluid/p"][k]
            fluid.point_data["vorticity"] = vorticity(u, nx, ny, h).ravel()
            fluid.point_data["active"] = f["frames/fluid/active"][k].astype(np.uint8)
            name = f"fluid_{k:05d}.vtp"
            fluid.save(out / name)
            entries.append((times[k], 0, name))
            if bell:
                verts, tris = bell_mesh(f["frames/bell/contour"][k], scene["bell"]["position"][0],
                                        segments)
                surface = pv.PolyData(verts, np.column_stack([np.full(len(tris), 3), tris]).ravel())
                name = f"bell_{k:05d}.vtp"
                surface.save(out / name)
                entries.append((times[k], 1, name))
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    lines += [f'    <DataSet timestep="{float(t)!r}" group="" part="{part}" file={quoteattr(name)}/>'
              for t, part, name in entries]
    lines += ["  </Collection>", "</VTKFile>"]
    series = out / "run.pvd"
    series.write_text("\n".join(lines) + "\n")
    return series
