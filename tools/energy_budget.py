"""Where the kinetic energy of the water goes in a step, phase by phase (water alone).

The step's phases are run in turn and the water's kinetic energy 1/2 |u|^2 (summed over the
real nodes, in units of the first step's) is read between them:

    predictor   u -> u*, the viscous predictor (eq. 6): the physical dissipation
    projection  u* -> u**, eq. 8: removes the divergence that the last move and remap made
    remap       u** -> the next u: the particles moved by dt u** and remapped to the nodes
                (with method.projection = reflect they carry 2 u** - u* at even steps, and
                this row includes what the reflection gives back)

printed as the mean relative loss per step over the steps after the first, beside the exact
viscous loss per step of the Taylor-Green vortex, 1 - exp(-16 pi^2 nu dt / L^2), for the
default scene. Defaults: the swimmer study's Taylor-Green check (20 cm box, nu = 1e-5,
U = 0.05 m/s) at 50 x 50, 60 steps.

    .venv/bin/python tools/energy_budget.py [--steps 60] [--set time.cfl=0.25 ...]
"""
import argparse
import math

import numpy as np
import warp as wp

from jellywarp.batch import Batch
from jellywarp.devices import quiet_warp
from jellywarp.reports.momentum import step_reading
from jellywarp.run import creature_of
from jellywarp.scene import load_scene

TAYLOR_GREEN = ["domain.size=[0.2,0.2]", "domain.resolution=[50,50]", "fluid.viscosity=1e-5",
                "fluid.density=1000", "initial.amplitude=0.05", "time.end=1e3"]


def budget(scene, steps: int) -> dict:
    """Mean relative kinetic energy lost per step in each phase (steps 2 .. steps)."""
    batch = Batch(scene, [creature_of(scene)], "cpu")
    n = batch.N
    energy = lambda u: 0.5 * float((u.numpy()[0, :n] ** 2).sum())
    read = {}
    readers = {"predictor": lambda: read.update(star=energy(batch.work.u_star)),
               "projection": lambda: read.update(proj=energy(batch.work.u_proj)),
               "diagnostics": lambda: read.update(next=energy(batch.state.u))}
    losses = {"predictor": [], "projection": [], "remap": []}
    for step in range(steps):
        e0 = energy(batch.state.u)
        step_reading(batch, readers)
        if step > 0:   # the first projection meets the initial field, not a moved one
            losses["predictor"].append((e0 - read["star"]) / e0)
            losses["projection"].append((read["star"] - read["proj"]) / e0)
            losses["remap"].append((read["proj"] - read["next"]) / e0)
    return {k: float(np.mean(v)) for k, v in losses.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="scenes/taylor_green.toml")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    quiet_warp()
    wp.init()
    sets = (TAYLOR_GREEN if args.scene.endswith("taylor_green.toml") else []) + args.set
    scene = load_scene(args.scene, sets)
    if scene.bell is not None or scene.body is not None:
        parser.error(f"{args.scene}: water alone (a body does work on the water, and the shares "
                     "would mix it with the losses)")
    dt = creature_of(scene).dt
    shares = budget(scene, args.steps)
    print(f"{args.scene} {' '.join(args.set)}: dt = {dt:.4g} s, mean energy lost per step "
          f"(relative), steps 2-{args.steps}")
    for name, value in shares.items():
        print(f"  {name:<11} {value:10.3e}")
    if scene.initial.velocity == "taylor_green":
        side = scene.domain.size[0]
        exact = 1.0 - math.exp(-16.0 * math.pi ** 2 * scene.fluid.viscosity * dt / side ** 2)
        print(f"  {'exact':<11} {exact:10.3e}   (viscous, the Taylor-Green vortex)")


if __name__ == "__main__":
    main()
