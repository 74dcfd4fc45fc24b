"""Wall time of a step's phases: a recorder the step enters phase by phase (docs/design.md,
"One step")."""

import time
from contextlib import contextmanager

import warp as wp


class PhaseTimer:
    """Seconds spent in each named phase, summed over steps. With ``synchronize`` (a profile) the
    device is synchronised at the end of each phase, so its kernels are charged to it; without,
    a CUDA phase times only its launches."""

    def __init__(self, phases, device, synchronize: bool = False):
        self.device, self.synchronize = device, synchronize
        self.totals = dict.fromkeys(phases, 0.0)

    def reset(self) -> None:
        """Every phase back to zero (after warm-up steps)."""
        for name in self.totals:
            self.totals[name] = 0.0

    @contextmanager
    def phase(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if self.synchronize:
                wp.synchronize_device(self.device)
            self.totals[name] += time.perf_counter() - t0
