"""Error measures of a finished run against its scene's reference (``[validation] reference``)."""

import numpy as np

from jellywarp import reference as ref
from jellywarp.scene import Scene


class ModeAmplitude:
    """Tracks the Taylor-Green mode amplitude each step (an ``on_step`` callback of run_scene)."""

    MIN_STEPS = 3   # the fewest steps the decay rate is fitted over

    def __init__(self, scene: Scene):
        self.scene = scene
        self.times, self.amplitudes = [], []
        self._shape = None

    def __call__(self, sim, record):
        if self._shape is None:
            x = sim.nodes()
            self._shape = ref.taylor_green_velocity(x, 0.0, self.scene) / self.scene.initial.amplitude
        u = sim.velocity()
        a = np.sum(u * self._shape) / np.sum(self._shape * self._shape)
        self.times.append(record.time)
        self.amplitudes.append(a)

    def decay_rate(self) -> float:
        """Least-squares slope of -log(amplitude) against time [1/s]; NaN over fewer than
        MIN_STEPS steps (no fit)."""
        if len(self.times) < self.MIN_STEPS:
            return float("nan")
        return float(-np.polyfit(np.array(self.times), np.log(np.array(self.amplitudes)), 1)[0])


def _relative_l2(u: np.ndarray, exact: np.ndarray) -> float:
    """||u - exact|| / ||exact||; NaN where the reference is zero everywhere (decayed below the
    smallest double, or never driven)."""
    norm = np.linalg.norm(exact)
    return float(np.linalg.norm(u - exact) / norm) if norm > 0 else float("nan")


def measure(scene: Scene, sim, tracker=None) -> dict:
    """Errors of the final state; keys depend on the reference.

    taylor_green: ``l2`` (relative L2 velocity error at the end), ``decay_rate``,
    ``decay_rate_exact``, ``decay_error`` (relative), ``nu_effective`` (the viscosity the decay
    rate implies). poiseuille: ``l2``, ``nu_effective`` (from a least-squares parabola).
    ghia: ``max_dev`` (worst deviation over Ghia's tabulated points, in lid-speed units),
    ``max_dev_u``, ``max_dev_v``, and at Re = 400 ``max_dev_without_suspect_point`` (see
    reference.GHIA_SUSPECT_V). still_water: ``max_speed``.
    """
    kind = scene.validation.reference
    x, u = sim.nodes(), sim.velocity()
    if kind == "taylor_green":
        exact = ref.taylor_green_velocity(x, sim.time, scene)
        out = dict(l2=_relative_l2(u, exact))
        rate = tracker.decay_rate() if tracker is not None else float("nan")
        if np.isfinite(rate):
            rate0 = ref.taylor_green_decay_rate(scene)
            out.update(decay_rate=rate, decay_rate_exact=rate0)
            if rate0 > 0:   # inviscid: no relative error, the effective viscosity still is one
                out["decay_error"] = rate / rate0 - 1.0
            out["nu_effective"] = rate / ref.taylor_green_decay_rate(scene, 1.0)
        return out
    if kind == "poiseuille":
        exact = ref.poiseuille_velocity(x, scene)
        peak = np.abs(exact).max()
        if peak == 0.0:   # a body force too small for the profile to be a double
            return dict(l2=float("nan"), nu_effective=float("nan"))
        shape = exact / peak
        amp = np.sum(u * shape) / np.sum(shape * shape)
        return dict(l2=_relative_l2(u, exact),
                    nu_effective=float(scene.fluid.viscosity * peak / amp))
    if kind == "ghia":
        lid = scene.domain.top_velocity[0]
        re = ref.cavity_reynolds(scene)   # a tabulated one: checked when the scene was read
        nx, ny = scene.domain.resolution
        u_line, v_line = ref.cavity_centrelines(u, nx, ny, lid)
        du = np.abs(u_line - ref.GHIA_U[re])
        dv = np.abs(v_line - ref.GHIA_V[re])
        out = dict(max_dev=float(max(du.max(), dv.max())), max_dev_u=float(du.max()),
                   max_dev_v=float(dv.max()), reynolds=re)
        if re in ref.GHIA_SUSPECT_V:
            out["max_dev_without_suspect_point"] = float(
                max(du.max(), np.delete(dv, ref.GHIA_SUSPECT_V[re]).max()))
        return out
    if kind == "still_water":
        return dict(max_speed=float(np.abs(u).max()))
    return {}
