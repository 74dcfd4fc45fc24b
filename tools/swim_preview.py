"""Preview of the coupling in progress (issue 3): the default [bell] stroke swimming in the
still-water box through jellywarp.body.MovingBody, before `jellywarp run` takes [bell] scenes.

    .venv/bin/python tools/swim_preview.py RESOLUTION CYCLES STEPS_PER_CYCLE [follow]
    .venv/bin/python tools/swim_preview.py 100 10 40
    .venv/bin/python tools/swim_preview.py 50 30 40 follow     # the grid follows the bell

Prints the state every quarter cycle and the distance swum in each cycle [m].
"""

import sys
import time
from pathlib import Path

import numpy as np

from jellywarp.bell import BellKinematics
from jellywarp.body import MovingBody
from jellywarp.cli import quiet_warp
from jellywarp.fluid import FluidSimulation
from jellywarp.scene import Bell, load_scene


def main(resolution: int, cycles: int, steps_per_cycle: int, follow: bool = False) -> None:
    quiet_warp()
    scene = load_scene(Path(__file__).resolve().parent.parent / "scenes" / "still_water.toml",
                       [f"domain.resolution=[{resolution},{resolution}]"])
    sim = FluidSimulation(scene, "cpu")
    bell = Bell()
    kinematics = BellKinematics(bell)
    sim.dt = (bell.t_cont + bell.t_exp) / steps_per_cycle
    body = MovingBody(sim, kinematics.contour, bell.position, follow=follow)
    t0 = time.perf_counter()
    y = []
    for step in range(cycles * steps_per_cycle):
        record = body.step()
        y.append(record["y"])
        if step % max(1, steps_per_cycle // 4) == 0:
            print({k: round(v, 5) if isinstance(v, float) else v for k, v in record.items()},
                  flush=True)
    ends = np.array(y)[steps_per_cycle - 1::steps_per_cycle]
    print("distance per cycle [m]:", np.round(np.diff(ends, prepend=0.0), 5).tolist())
    print(f"wall time {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:4]), follow=sys.argv[4:5] == ["follow"])
