"""Running a scene: the time loop, frames to run.h5, progress and the closing summary."""

import math
import time
from dataclasses import dataclass
from pathlib import Path

from jellywarp.fluid import FluidSimulation, SimulationError
from jellywarp.output import RunWriter
from jellywarp.progress import Progress
from jellywarp.scene import Scene


@dataclass
class RunSummary:
    steps: int
    wall_time: float
    simulated_time: float
    dt: float
    max_solver_residual: float
    kinetic_energy: float
    max_divergence_before: float
    max_divergence: float
    path: Path | None
    error: str | None = None
    swim: dict | None = None   # a bell scene's results (Swimmer.results)

    def lines(self) -> list[str]:
        out = [f"steps {self.steps}, simulated {self.simulated_time:.4g} s with dt {self.dt:.4g} s,"
               f" wall time {self.wall_time:.1f} s ({1e3 * self.wall_time / max(self.steps, 1):.1f}"
               " ms/step)",
               f"worst relative solver residual {self.max_solver_residual:.2e}",
               f"final kinetic energy {self.kinetic_energy:.6g} J/m",
               f"max |div u| over the run: before projection {self.max_divergence_before:.3e} 1/s,"
               f" after {self.max_divergence:.3e} 1/s"]
        if self.swim:
            s = self.swim
            per = ", ".join(f"{1e3 * d:.2f}" for d in s["distance_per_cycle"])
            out += [f"bell: swam {1e3 * s['distance']:.2f} mm, mean speed "
                    f"{1e3 * s['mean_speed']:.2f} mm/s; per cycle [mm]: {per or 'no whole cycle'}",
                    f"bell: {s['substeps']} sub-step(s) per paper step (wall CFL "
                    f"{s['wall_cfl']:.2f}); particles ending a step inside it: "
                    f"{s['particles_inside']}; smallest added mass {s['min_added_mass']:.4g} kg/m",
                    f"fitness (eq. 13) {s['fitness']:.5g} = w_v D - w_b E^b - w_e E^l with D "
                    f"{s['distance']:.4g} m, E^b {s['bending_energy']:.4g}, E^l "
                    f"{s['energy_loss']:.4g} J/m"]
        if self.path:
            out.append(f"wrote {self.path}")
        if self.error:
            out.append(f"STOPPED: {self.error}")
        return out


def step_count(scene: Scene, dt: float) -> tuple[int, float]:
    """Number of steps to reach time.end and the step used. A fixed dt is kept; an automatic dt
    is shortened so that a whole number of steps fills each frame interval (frames fall on
    multiples of output.frame_interval)."""
    if scene.time.dt > 0:
        return max(1, math.ceil(scene.time.end / dt - 1e-6)), dt
    per_frame = math.ceil(scene.output.frame_interval / dt - 1e-9)
    dt = scene.output.frame_interval / per_frame
    return max(1, math.ceil(scene.time.end / dt - 1e-6)), dt


def run_scene(scene: Scene, out_dir=None, device: str = "cpu", seed: int = 0,
              progress: bool = True, on_step=None) -> tuple[RunSummary, FluidSimulation]:
    """Run ``scene`` to its end time. Writes ``out_dir/run.h5`` when ``out_dir`` is given.

    A SimulationError stops the loop; the frames written so far stay in the file and the error
    is returned in the summary (``error``). Whatever ends the loop (Ctrl-C included), the file is
    closed with the steps run and the cause in its ``stopped`` attribute. The last state is
    always written as a frame.
    """
    sim = FluidSimulation(scene, device)
    swimmer = None
    if scene.bell is not None:
        from jellywarp.swim import Swimmer
        swimmer = Swimmer(scene, sim)
        n_steps = swimmer.steps_to(scene.time.end)
    else:
        n_steps, sim.dt = step_count(scene, sim.dt)
    writer = None
    if out_dir is not None:
        writer = RunWriter(Path(out_dir) / "run.h5", scene, sim.N, str(sim.device), seed,
                           contour_nodes=scene.bell.nodes if swimmer else 0)
    frame_dt = scene.output.frame_interval
    next_frame = 0.0
    bar = Progress(n_steps, scene.name) if progress else None
    worst = dict(res=0.0, d0=0.0, d1=0.0)
    record = None
    error = None
    t0 = time.perf_counter()

    def frame():
        if swimmer:
            writer.add_frame(sim.time, swimmer.node_positions(), sim.velocity(), sim.pressure(),
                             sim.active_nodes(), swimmer.world_contour())
        else:
            writer.add_frame(sim.time, sim.nodes(), sim.velocity(), sim.pressure(),
                             sim.active_nodes())

    last_frame_time = None
    try:
        if writer:
            frame()
            last_frame_time = sim.time
            next_frame += frame_dt
        for _ in range(n_steps):
            record = swimmer.step() if swimmer else sim.step()
            worst["res"] = max(worst["res"], record.solver_residual)
            worst["d0"] = max(worst["d0"], record.max_divergence_before)
            worst["d1"] = max(worst["d1"], record.max_divergence)
            if writer:
                writer.add_step(record)
                if sim.time >= next_frame - 0.5 * sim.dt:
                    frame()
                    last_frame_time = sim.time
                    next_frame += frame_dt
            if on_step:
                on_step(sim, record)
            if bar:
                bar.update(record.step, f"y {1e3 * record.body_y:.1f} mm" if swimmer else
                           f"KE {record.kinetic_energy:.3e}")
        if writer and last_frame_time != sim.time:
            frame()
    except SimulationError as err:   # BodyError included
        error = str(err)
        if writer and last_frame_time != sim.time:
            frame()   # the state that failed the check, to look at
    except BaseException as err:
        error = f"interrupted at step {sim.step_index}, t = {sim.time:.6g} s ({type(err).__name__})"
        if writer:
            writer.close(steps=sim.step_index, wall_time=time.perf_counter() - t0,
                         max_solver_residual=worst["res"], stopped=error)
        raise
    finally:
        if bar:
            bar.close()
    wall = time.perf_counter() - t0
    summary = RunSummary(
        steps=sim.step_index, wall_time=wall, simulated_time=sim.time, dt=sim.dt,
        max_solver_residual=worst["res"],
        kinetic_energy=record.kinetic_energy if record else 0.0,
        max_divergence_before=worst["d0"], max_divergence=worst["d1"],
        path=writer.path if writer else None, error=error)
    attrs = {}
    if swimmer and swimmer.records:
        summary.swim = swimmer.results()
        attrs = {k: v for k, v in summary.swim.items()}
    if writer:
        writer.close(steps=summary.steps, wall_time=wall, max_solver_residual=worst["res"],
                     stopped=error or "", **attrs)
    return summary, sim
