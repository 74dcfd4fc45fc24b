"""A batch's State: exactly what its creatures need to go on between steps, and the one pair
of functions that reads a creature's part out (a checkpoint) and puts it back (docs/design.md,
"One step").

The water's part is the node velocity and pressure (B, N + G), each creature's step count,
status, fault and fault value, and the running sums of eq. 13's energies; a body adds its own
(``state_arrays()`` of jellywarp.bodies). Everything else of a step is rebuilt from the scene
or recomputed in the next step (the work arrays, jellywarp.batch.Work)."""

import numpy as np
import warp as wp


class State:
    """The state arrays of a batch of B creatures on N + G points, on one device."""

    WATER = ("u", "p", "step_count", "status", "fault", "fault_value", "sums")

    def __init__(self, B: int, points: int, device, body_arrays: dict):
        f64 = dict(dtype=wp.float64, device=device)
        i32 = dict(dtype=wp.int32, device=device)
        self.u = wp.zeros((B, points), dtype=wp.vec2d, device=device)   # node velocity [m/s]
        self.p = wp.zeros((B, points), **f64)                          # node pressure [Pa]
        self.step_count = wp.zeros(B, **i32)     # steps each creature has run
        self.status = wp.zeros(B, **i32)         # kernels.layout RUNNING, DONE or FAILED
        self.fault = wp.zeros(B, **i32)          # the first failed check (kernels.layout FAULT_*)
        self.fault_value = wp.zeros(B, **f64)    # its offending value
        self.sums = wp.zeros((B, 2), **f64)      # sums of bending energy and kinetic energy
        self.body = dict(body_arrays)            # the body's state arrays, by name

    def arrays(self) -> dict:
        """Every state array by its checkpoint name."""
        return {**{name: getattr(self, name) for name in self.WATER}, **self.body}


def read_state(state: State, b: int) -> dict:
    """Creature b's state (host copies), by name."""
    return {name: array.numpy()[b].copy() for name, array in state.arrays().items()}


def write_state(state: State, b: int, values: dict) -> None:
    """Creature b's state put back from ``values`` (a read_state dict, or part of one)."""
    for name, array in state.arrays().items():
        if name in values:
            host = array.numpy().copy()
            host[b] = values[name]
            array.assign(host)
