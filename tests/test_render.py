"""Rendering (issue 4): the revolved mesh, the ray tracer's optics and geometry against analytic
values, the render and export commands on a real swimming run."""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from jellywarp.bell import BellKinematics, polygon_area
from jellywarp.mesh import (Tentacles, bell_mesh, check_closed_and_oriented, half_profile,
                            merge, revolve, signed_volume, tube)
from jellywarp.scene import Render, load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"


@pytest.fixture(scope="module")
def swim_run(tmp_path_factory):
    """aurelia_small swum for one cycle, 11 frames."""
    from jellywarp.run import run_scene
    out = tmp_path_factory.mktemp("swim")
    scene = load_scene(SCENES / "aurelia_small.toml", ["time.end=1.0"])
    summary, _ = run_scene(scene, out, progress=False)
    assert summary.error is None
    return out / "run.h5"


def _sphere(radius, n):
    """A UV sphere as a profile revolved about the y axis."""
    phi = np.linspace(0, np.pi, n)
    profile = np.column_stack([radius * np.sin(phi), radius * np.cos(phi)])
    return revolve(profile, 2 * n)


def test_revolved_profile_is_closed_oriented_and_has_pappus_volume():
    kin = BellKinematics(load_scene(SCENES / "aurelia.toml").bell)
    for phase in (0.0, 0.5, 1.0):
        contour = kin.contour_at_phase(phase) + (0.1, 0.06)
        profile = half_profile(contour, 0.1)
        assert profile[0, 0] == 0 and profile[-1, 0] == 0 and profile[0, 1] > profile[-1, 1]
        verts, tris = bell_mesh(contour, 0.1, 256)
        check_closed_and_oriented(tris)
        # Pappus: 2 pi times the half-section's area times its centroid's radius
        x, y = profile[:, 0], profile[:, 1]
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        area = polygon_area(profile)
        centroid_r = np.sum((x + np.roll(x, -1)) * cross) / (6 * area)
        pappus = 2 * np.pi * abs(area) * centroid_r
        assert signed_volume(verts, tris) == pytest.approx(pappus, rel=2e-4)


def test_perturbed_mesh_and_tentacle_tubes_are_closed_and_oriented():
    kin = BellKinematics(load_scene(SCENES / "aurelia.toml").bell)
    verts, tris = bell_mesh(kin.rest + (0.1, 0.06), 0.1, 48, perturbation=0.05, seed=3)
    check_closed_and_oriented(tris)
    plain, _ = bell_mesh(kin.rest + (0.1, 0.06), 0.1, 48)
    assert 0 < np.abs(verts - plain).max() < 0.1 * 0.05 * 2   # bumps, a few percent of r
    path = np.column_stack([np.linspace(0, 0.01, 12), -np.linspace(0, 0.05, 12), np.zeros(12)])
    tv, tt = tube(path, 0.001)
    check_closed_and_oriented(tt)
    assert signed_volume(tv, tt) > 0
    _, mt = merge((verts, tris), (tv, tt))
    check_closed_and_oriented(mt)
    from jellywarp.mesh import MeshError
    with pytest.raises(MeshError, match="not consistent"):
        check_closed_and_oriented(np.vstack([tris[:-1], tris[-1:, ::-1]]))
    with pytest.raises(MeshError, match="not closed"):
        check_closed_and_oriented(tris[:-1])


def test_tentacles_hang_and_follow_the_flow():
    tentacles = Tentacles(4, 0.05, points=11)
    margin = np.array([0.05, 0.06])
    tentacles.update(margin, lambda p: np.zeros_like(p), 0.0)
    np.testing.assert_allclose(tentacles.chains[:, -1], [[0.05, 0.01]] * 4, atol=1e-12)
    outward = lambda p: np.tile([0.02, 0.0], (len(p), 1))  # noqa: E731
    for _ in range(20):
        tentacles.update(margin, outward, 0.05)
    tips = tentacles.chains[:, -1]
    assert (tips[:, 0] > 0.06).all()                          # swept outward by the flow
    seg = np.linalg.norm(np.diff(tentacles.chains, axis=1), axis=2)
    np.testing.assert_allclose(seg, 0.005, rtol=1e-9)          # and no longer than they are


def test_ray_mesh_hits_match_an_analytic_sphere(device, rng):
    radius, n = 0.05, 96
    verts, tris = _sphere(radius, n)
    check_closed_and_oriented(tris)
    mesh = wp.Mesh(points=wp.array(verts.astype(np.float32), dtype=wp.vec3, device=device),
                   indices=wp.array(tris.ravel(), dtype=wp.int32, device=device))
    origins = rng.normal(size=(500, 3))
    origins = 0.3 * origins / np.linalg.norm(origins, axis=1, keepdims=True)
    aim = rng.uniform(-0.07, 0.07, size=(500, 3))
    d = aim - origins
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = wp.zeros(500, dtype=float, device=device)
    wp.launch(KR().trace_first_hit, 500, [mesh.id, wp.array(origins.astype(np.float32),
                                                             dtype=wp.vec3, device=device),
                                           wp.array(d.astype(np.float32), dtype=wp.vec3,
                                                    device=device), t], device=device)
    t = t.numpy()
    b = np.einsum("ij,ij->i", origins, d)
    disc = b**2 - (np.einsum("ij,ij->i", origins, origins) - radius**2)
    exact = np.where(disc > 0, -b - np.sqrt(np.maximum(disc, 0)), -1.0)
    sagitta = radius * (1 - np.cos(np.pi / n))    # the facets lie at most this far inside
    clear = (disc > 0) & (np.sqrt(np.maximum(disc, 0)) > 0.005)   # not grazing
    miss = disc < -0.005 * radius
    assert clear.sum() > 200 and miss.sum() > 50
    assert (t[miss] == -1).all()
    err = t[clear] - exact[clear]
    assert err.min() > -1e-6 and err.max() < 4 * sagitta


def KR():
    from jellywarp.kernels import render
    return render


def test_refraction_obeys_snell_and_fresnel_conserves_energy(device, rng):
    m = 2000
    n = rng.normal(size=(m, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = rng.normal(size=(m, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where(np.einsum("ij,ij->i", d, n)[:, None] > 0, -d, d)   # toward the surface
    n_i = rng.choice([1.0, 1.33, 1.45], m)
    n_t = rng.choice([1.0, 1.33, 1.45], m)
    arr = lambda a, t=wp.vec3: wp.array(a.astype(np.float32), dtype=t, device=device)  # noqa
    out = wp.zeros(m, dtype=wp.vec3, device=device)
    rt = wp.zeros(m, dtype=wp.vec2, device=device)
    wp.launch(KR().optics, m, [arr(d), arr(n), arr(n_i, float), arr(n_t, float), out, rt],
              device=device)
    t, rt = out.numpy().astype(np.float64), rt.numpy().astype(np.float64)
    cos_i = -np.einsum("ij,ij->i", d, n)
    sin_i = np.sqrt(1 - cos_i**2)
    tir = n_i * sin_i > n_t
    assert tir.sum() > 50 and (~tir).sum() > 1000
    ok = ~tir & (n_i * sin_i < 0.999 * n_t)
    np.testing.assert_allclose(np.linalg.norm(t[ok], axis=1), 1, atol=1e-5)
    sin_t = np.linalg.norm(np.cross(t[ok], n[ok]), axis=1)
    np.testing.assert_allclose(n_i[ok] * sin_i[ok], n_t[ok] * sin_t, atol=2e-5)
    assert (np.einsum("ij,ij->i", t[ok], n[ok]) < 0).all()          # through the surface
    coplanar = np.einsum("ij,ij->i", np.cross(d[ok], n[ok]), t[ok])
    np.testing.assert_allclose(coplanar, 0, atol=1e-5)
    np.testing.assert_array_equal(t[tir], 0)
    np.testing.assert_allclose(rt[:, 0] + rt[:, 1], 1, atol=1e-5)   # R + T = 1
    np.testing.assert_array_equal(rt[tir], [[1, 0]] * tir.sum())
    normal = (~tir) & (cos_i > 0.9999)
    r0 = ((n_i - n_t) / (n_i + n_t)) ** 2
    np.testing.assert_allclose(rt[normal, 0], r0[normal], atol=1e-4)


def test_a_rendered_bell_is_where_the_camera_says(device):
    from jellywarp.render import Camera, render_mesh
    kin = BellKinematics(load_scene(SCENES / "aurelia.toml").bell)
    contour = kin.rest + (0.1, 0.06)
    verts, tris = bell_mesh(contour, 0.1, 64)
    flat = Render(top_color=(0.2, 0.3, 0.4), bottom_color=(0.2, 0.3, 0.4),
                  sun_color=(0.0, 0.0, 0.0), camera_elevation=25.0, camera_azimuth=30.0)
    camera = Camera.around((0.1, 0.075, 0.0), flat, 96, 64)
    image = render_mesh(verts, tris, camera, flat, spp=1, device=device)
    bell = np.abs(image - [0.2, 0.3, 0.4]).max(axis=2) > 1e-4
    assert 0.05 < bell.mean() < 0.6
    rows, cols = np.nonzero(bell)
    px = camera.project(verts)
    assert cols.min() == pytest.approx(px[:, 0].min(), abs=1.5)
    assert cols.max() + 1 == pytest.approx(px[:, 0].max(), abs=1.5)
    assert rows.min() == pytest.approx(px[:, 1].min(), abs=1.5)
    assert rows.max() + 1 == pytest.approx(px[:, 1].max(), abs=1.5)


def test_every_frame_of_a_swimming_run_revolves_to_a_closed_mesh(swim_run):
    import pyvista as pv
    with h5py.File(swim_run, "r") as f:
        contours = f["frames/bell/contour"][:]
    assert len(contours) == 11
    for contour in contours:
        verts, tris = bell_mesh(contour, 0.1, 64)
        check_closed_and_oriented(tris)
        assert signed_volume(verts, tris) > 0
        surface = pv.PolyData(verts, np.column_stack([np.full(len(tris), 3), tris]).ravel())
        assert surface.is_manifold and surface.n_open_edges == 0


def test_render_command_writes_frames_and_a_video(swim_run, tmp_path):
    from jellywarp.cli import main
    out = tmp_path / "render"
    assert main(["render", str(swim_run), "--out", str(out), "--width", "48", "--height", "32",
                 "--spp", "2", "--frames", "2:5", "--quiet"]) == 0
    pngs = sorted(out.glob("frame_*.png"))
    assert [p.name for p in pngs] == ["frame_00002.png", "frame_00003.png", "frame_00004.png"]
    from PIL import Image
    image = np.asarray(Image.open(pngs[0]))
    assert image.shape == (32, 48, 3) and image.std() > 1
    videos = list(out.glob("bell.mp4")) + list(out.glob("bell.gif"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


def test_render_reads_a_file_whose_reference_this_version_refuses(swim_run, tmp_path):
    # what the run compared against does not matter to a render (an older file may name a
    # reference the scene check now refuses for this scene)
    import shutil
    import h5py
    from jellywarp.cli import main
    old = tmp_path / "old.h5"
    shutil.copy(swim_run, old)
    with h5py.File(old, "a") as f:
        f.attrs["scene"] = f.attrs["scene"] + '\n[validation]\nreference = "poiseuille"\n' \
            if "[validation]" not in f.attrs["scene"] else \
            f.attrs["scene"].replace('reference = "none"', 'reference = "poiseuille"')
        assert 'reference = "poiseuille"' in f.attrs["scene"]
    assert main(["render", str(old), "--out", str(tmp_path / "r"), "--width", "16", "--height",
                 "12", "--spp", "1", "--frames", "0:1", "--quiet"]) == 0
    assert (tmp_path / "r" / "frame_00000.png").is_file()


def test_export_writes_a_pvd_series_that_pyvista_loads(swim_run, tmp_path):
    import pyvista as pv
    from jellywarp.cli import main
    assert main(["export", str(swim_run), "--vtk", str(tmp_path / "vtk"), "--frames", "0:4"]) == 0
    reader = pv.get_reader(str(tmp_path / "vtk" / "run.pvd"))
    np.testing.assert_allclose(reader.time_values, [0.0, 0.1, 0.2, 0.3])
    reader.set_active_time_value(reader.time_values[2])
    blocks = reader.read()
    fluid, bell = blocks[0], blocks[1]
    with h5py.File(swim_run, "r") as f:
        u = f["frames/fluid/u"][2]
        p = f["frames/fluid/p"][2]
    assert set(fluid.point_data.keys()) >= {"velocity", "pressure", "vorticity", "active"}
    np.testing.assert_allclose(fluid.point_data["velocity"][:, :2], u)
    np.testing.assert_allclose(fluid.point_data["pressure"], p)
    assert bell.n_cells > 0 and bell.is_manifold


def test_a_simulation_never_imports_the_renderer(tmp_path):
    code = ("import sys; from jellywarp.cli import main; "
            f"rc = main(['run', {str(SCENES / 'aurelia_small.toml')!r}, '--out', "
            f"{str(tmp_path)!r}, '--quiet', '--set', 'time.end=0.1']); "
            "assert rc == 0; bad = [m for m in sys.modules if 'render' in m or 'pyvista' in m "
            "or m == 'jellywarp.mesh']; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
