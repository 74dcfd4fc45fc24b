"""Offline rendering of a recorded run (paper sec. 6 and 7): each frame's contour revolved into a
3D bell and ray-traced in Warp as a transparent body in water; PNGs and a video.

Used only by `jellywarp render` and the render benchmark; a simulation never imports it.
"""

import math
import os
import shutil
import subprocess
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import warp as wp
from PIL import Image

from jellywarp.kernels import render as KR
from jellywarp.mesh import Tentacles, bell_mesh, merge, vertex_normals
from jellywarp.progress import Progress
from jellywarp.scene import Render, SceneError, parse_override, stored_scene


@dataclass
class Camera:
    """A pinhole camera at ``eye`` looking at ``target``, world y up, vertical field of view
    ``fov`` [degrees]."""

    eye: np.ndarray
    target: np.ndarray
    fov: float
    width: int
    height: int

    def basis(self):
        forward = self.target - self.eye
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right)
        return forward, right, np.cross(right, forward)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel (column, row) of world points (n, 3), row 0 at the top; the inverse of the
        ray the render kernel shoots through a pixel."""
        forward, right, up = self.basis()
        rel = points - self.eye
        depth = rel @ forward
        t = math.tan(math.radians(self.fov) / 2)
        sx = (rel @ right) / depth / (t * self.width / self.height)
        sy = (rel @ up) / depth / t
        return np.column_stack([(sx + 1) / 2 * self.width, (1 - sy) / 2 * self.height])

    @classmethod
    def around(cls, target, settings: Render, width: int, height: int) -> "Camera":
        el, az = math.radians(settings.camera_elevation), math.radians(settings.camera_azimuth)
        offset = settings.camera_distance * np.array([math.cos(el) * math.sin(az), math.sin(el),
                                                      math.cos(el) * math.cos(az)])
        target = np.asarray(target, dtype=np.float64)
        return cls(target + offset, target, settings.fov, width, height)


def render_mesh(verts: np.ndarray, tris: np.ndarray, camera: Camera, settings: Render,
                axis=(0.0, 0.0, 0.0), spp: int | None = None, seed: int = 0,
                device: str = "cpu") -> np.ndarray:
    """Linear RGB image (height, width, 3) of the closed mesh seen by ``camera``."""
    dev = wp.get_device(device)
    points = wp.array(verts.astype(np.float32), dtype=wp.vec3, device=dev)
    indices = wp.array(tris.astype(np.int32).ravel(), dtype=wp.int32, device=dev)
    mesh = wp.Mesh(points=points, indices=indices)
    normals = wp.array(vertex_normals(verts, tris).astype(np.float32), dtype=wp.vec3, device=dev)
    image = wp.zeros((camera.height, camera.width), dtype=wp.vec3, device=dev)
    forward, right, up = camera.basis()
    sun = np.asarray(settings.sun_direction, dtype=np.float64)
    if not np.linalg.norm(sun) > 0:
        raise SceneError(f"render.sun_direction = {list(settings.sun_direction)}: must not be zero "
                         "(set render.sun_color = [0, 0, 0] for no sun)")
    v3 = lambda a: wp.vec3(*(float(c) for c in a))  # noqa: E731
    wp.launch(KR.render, (camera.height, camera.width),
              [mesh.id, normals, indices, v3(camera.eye), v3(forward), v3(right), v3(up),
               math.tan(math.radians(camera.fov) / 2), camera.width, camera.height,
               spp or settings.spp, seed, settings.max_depth, settings.ior_water,
               settings.ior_bell, v3(settings.absorption), v3(axis), settings.veins,
               settings.vein_strength, v3(settings.top_color), v3(settings.bottom_color),
               v3(sun / np.linalg.norm(sun)), v3(settings.sun_color), image], device=dev)
    return image.numpy()


def to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear RGB -> 8-bit sRGB (the standard transfer curve), clipped."""
    c = np.clip(linear, 0.0, 1.0)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.round(255 * s).astype(np.uint8)


def save_png(image8: np.ndarray, path: Path) -> None:
    """Write the PNG whole or not at all (a killed render leaves no half-written frame)."""
    tmp = path.with_name(path.name + ".tmp")
    Image.fromarray(image8).save(tmp, format="PNG")
    os.replace(tmp, path)


def run_settings(run: Path, overrides=()) -> tuple[dict, Render]:
    """The run's scene (as a dict) and its [render] settings (defaults where absent), with
    ``render.key=value`` overrides."""
    with h5py.File(run, "r") as f:
        if "frames/bell/contour" not in f:
            raise SceneError(f"{run}: no bell in this run (/frames/bell/contour is missing); "
                             "render needs a run of a scene with [bell]")
        text = f.attrs["scene"]
    data = tomllib.loads(text)
    for item in overrides:
        keys, value = parse_override(item)
        if len(keys) != 2 or keys[0] != "render":
            raise SceneError(f"--set {item}: render takes render.key=value only")
        data.setdefault("render", {})[keys[1]] = value
    scene = stored_scene(data)
    return data, scene.render or Render()


def frame_range(text: str | None, count: int) -> range:
    """--frames a:b (Python slice of the frame indices) -> range."""
    if not text:
        return range(count)
    try:
        a, _, b = text.partition(":")
        return range(count)[slice(int(a) if a else None, int(b) if b else None)]
    except ValueError:
        raise SceneError(f"--frames {text}: expected a:b, e.g. 0:40") from None


class FlowSampler:
    """The water's (u_r, u_y) at (r, y) points of one frame, by bilinear interpolation on the
    node grid, mirrored about the bell's axis (the flow of the meridional plane)."""

    def __init__(self, x, u, nx, ny, axis):
        self.x0, self.y0 = x[0, 0], x[0, 1]
        self.h = x[1, 0] - x[0, 0]
        self.u = u.reshape(ny, nx, 2)
        self.nx, self.ny, self.axis = nx, ny, axis

    def __call__(self, p: np.ndarray) -> np.ndarray:
        fx = np.clip((self.axis + p[:, 0] - self.x0) / self.h, 0, self.nx - 1.001)
        fy = np.clip((p[:, 1] - self.y0) / self.h, 0, self.ny - 1.001)
        i, j = fx.astype(int), fy.astype(int)
        a, b = (fx - i)[:, None], (fy - j)[:, None]
        u = self.u
        return ((1 - a) * (1 - b) * u[j, i] + a * (1 - b) * u[j, i + 1]
                + (1 - a) * b * u[j + 1, i] + a * b * u[j + 1, i + 1])


def write_video(frames: list[Path], out: Path, fps: float) -> Path:
    """An MP4 through ffmpeg when it is on the PATH, else a GIF through Pillow."""
    if shutil.which("ffmpeg"):
        path = out.with_suffix(".mp4")
        pattern = frames[0].parent / "frame_%05d.png"
        first = int(frames[0].stem.split("_")[1])
        subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-framerate", f"{fps}",
                        "-start_number", str(first), "-i", str(pattern), "-frames:v",
                        str(len(frames)), "-pix_fmt", "yuv420p", "-vf",
                        "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(path)], check=True)
        return path
    path = out.with_suffix(".gif")
    images = [Image.open(p).convert("RGB") for p in frames]
    images[0].save(path, save_all=True, append_images=images[1:],
                   duration=max(1, round(1000 / fps)), loop=0)
    return path


def render_run(run: Path, out: Path, width=None, height=None, spp=None, frames=None,
               device: str = "cpu", progress: bool = True, overrides=()) -> dict:
    """Render the frames of a bell run to ``out/frame_NNNNN.png`` and a video. Returns what was
    written and the time per frame."""
    scene, settings = run_settings(run, overrides)
    width, height = width or settings.width, height or settings.height
    for name, value, lo in (("--width", width, 8), ("--height", height, 8), ("--spp", spp or 1, 1)):
        if not lo <= value <= 16384:
            raise SceneError(f"{name} {value}: allowed range is {lo} to 16384")
    out.mkdir(parents=True, exist_ok=True)
    axis = scene["bell"]["position"][0]
    nx, ny = scene["domain"]["resolution"]
    with h5py.File(run, "r") as f:
        times = f["frames/time"][:]
        chosen = frame_range(frames, len(times))
        contours = f["frames/bell/contour"][:]
        tentacles = None
        if settings.tentacles:
            tentacles = Tentacles(settings.tentacles, settings.tentacle_length,
                                  seed=settings.seed)
        first = contours[0]      # render.follow = false: the camera stays on the bell's start
        first_centre = np.array([axis, 0.5 * (first[:, 1].min() + first[:, 1].max()), 0.0])
        paths, seconds = [], 0.0
        bar = Progress(len(chosen), "render") if progress else None
        last = min(chosen[-1] + 1, len(times)) if len(chosen) else 0
        for k in range(last):
            contour = contours[k]
            if tentacles is not None:   # the tentacles trail every frame, drawn or not
                # node 0 is the margin's tip; the root sits just below it, outside the bell
                margin = np.array([contour[0, 0] - axis,
                                   contour[0, 1] - 2 * settings.tentacle_radius])
                dt = times[k] - times[k - 1] if k else 0.0
                tentacles.update(margin, FlowSampler(f["frames/fluid/x"][k], f["frames/fluid/u"][k],
                                                     nx, ny, axis), dt)
            if k not in chosen:
                continue
            t0 = time.perf_counter()
            verts, tris = bell_mesh(contour, axis, settings.segments, settings.perturbation,
                                    settings.seed)
            if tentacles is not None:
                verts, tris = merge((verts, tris), *tentacles.meshes(axis,
                                                                    settings.tentacle_radius))
            centre = np.array([axis, 0.5 * (contour[:, 1].min() + contour[:, 1].max()), 0.0])
            camera = Camera.around(centre if settings.follow else first_centre, settings,
                                   width, height)
            image = render_mesh(verts, tris, camera, settings, axis=(axis, 0.0, 0.0), spp=spp,
                                seed=settings.seed + k, device=device)
            paths.append(out / f"frame_{k:05d}.png")
            save_png(to_srgb8(image), paths[-1])
            seconds += time.perf_counter() - t0
            if bar:
                bar.update(len(paths), f"frame {k}")
        if bar:
            bar.close()
    if not paths:
        raise SceneError(f"--frames {frames}: no frame of the {len(times)} in the run selected")
    video = write_video(paths, out / "bell", settings.fps)
    return dict(frames=paths, video=video, seconds_per_frame=seconds / len(paths),
                width=width, height=height)
