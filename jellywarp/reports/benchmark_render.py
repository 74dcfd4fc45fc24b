"""`jellywarp benchmark --render RUN.h5`: the ray tracer's frames per second on one frame of a run
(docs/design.md)."""

import time

import h5py
import numpy as np
import warp as wp

from jellywarp.devices import check_device
from jellywarp.mesh import bell_mesh
from jellywarp.render import Camera, render_mesh, run_settings
from jellywarp.scene import SceneError


def render_benchmark(args) -> int:
    """`jellywarp benchmark --render RUN.h5`: frames per second of the ray tracer on one frame of
    the run (the bell in mid-contraction), for each samples-per-pixel count."""
    check_device(args.device)
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
        spps = [int(s) for s in args.spp.split(",")]
    except ValueError:
        raise SceneError(f"--resolution {args.resolution} --spp {args.spp}: expected e.g. "
                         "1280x720 and 1,16") from None
    scene, settings = run_settings(args.render)
    axis = scene["bell"]["position"][0]
    period = scene["bell"]["t_cont"] + scene["bell"]["t_exp"]
    with h5py.File(args.render, "r") as f:
        times = f["frames/time"][:]
        k = int(np.argmin(np.abs(times % period - 0.5 * scene["bell"]["t_cont"])))
        contour = f["frames/bell/contour"][k]
    t0 = time.perf_counter()
    verts, tris = bell_mesh(contour, axis, settings.segments)
    mesh_ms = 1e3 * (time.perf_counter() - t0)
    centre = [axis, 0.5 * (contour[:, 1].min() + contour[:, 1].max()), 0.0]
    camera = Camera.around(centre, settings, width, height)
    dev = wp.get_device(args.device)
    print(f"render benchmark: {args.render}, frame {k} (t = {times[k]:.3g} s), {width}x{height},"
          f" {len(tris)} triangles (mesh built in {mesh_ms:.1f} ms), max depth "
          f"{settings.max_depth}, device {dev} ({dev.name})")
    print(f"{'spp':>5} {'frames':>6} {'s/frame':>9} {'frames/s':>9} {'Mrays/s':>8}")
    render_mesh(verts, tris, camera, settings, (axis, 0, 0), spp=1, device=args.device)  # compile
    for spp in spps:
        repeats = 1
        while True:
            wp.synchronize_device(dev)
            t0 = time.perf_counter()
            for _ in range(repeats):
                render_mesh(verts, tris, camera, settings, (axis, 0, 0), spp=spp,
                            device=args.device)
            wp.synchronize_device(dev)
            wall = time.perf_counter() - t0
            if wall > 1.0 or repeats >= 64:
                break
            repeats *= 4
        per = wall / repeats
        print(f"{spp:>5} {repeats:>6} {per:>9.4f} {1 / per:>9.2f} "
              f"{width * height * spp / per / 1e6:>8.2f}", flush=True)
    print("per frame: the upload of the mesh, its BVH build, the kernel and the image's copy "
          "back (PNG writing excluded); Mrays/s counts camera samples")
    return 0
