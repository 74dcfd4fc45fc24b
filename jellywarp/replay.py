"""A bell's stroke replayed from a file (``bell.kinematics = "file"``), so that published or
measured kinematics can be run and compared with the thin-plate stroke.

The file holds the body's closed contour at K phases of its cycle, in the body's own frame
[m] (the frame ``bell.position`` places in the box; the thin-plate bell has its margin centre
at the origin and its apex toward +y). A phase is the fraction of the cycle, 0 <= phase < 1;
the cycle lasts ``bell.t_cont + bell.t_exp`` seconds. Each contour starts at the same point
of the body (the right margin, say) and goes once around it; any node count, different per
phase if need be, either orientation (all the same).

- NPZ: ``phase`` (K,) and ``contours`` (K, M, 2).
- CSV: a header ``phase,x,y``, then one row per node, the nodes of each phase in order along
  the contour (``#`` starts a comment line).

A contour of ``bell.nodes`` nodes is taken node for node; one of another count is first
resampled to ``bell.nodes`` nodes evenly by arc length from its first point. In time each
node follows a periodic cubic spline through the phases (the cycle wraps), and at every time
the contour is offset along its normals to the area of the contour at phase 0 (the mesoglea is
incompressible). ``area_correction`` is the largest relative area change that correction
undid. A contour that crosses itself, or turns inside out, in the file or between its phases,
is refused with the phase. A replayed stroke has no thin-plate map, so its bending energy E^b
is undefined (NaN), and so is eq. 13 unless ``fitness.w_b = 0``.
"""

from pathlib import Path

import numpy as np

from jellywarp.bell import Kinematics, keep_area, polygon_area, resample_polyline, self_intersects


class KinematicsFileError(ValueError):
    """A kinematics file that cannot be replayed; the message names the file and the phase."""


def read_contours(path) -> tuple[np.ndarray, list]:
    """(phases (K,), [contour (M_k, 2)] * K) from an NPZ or CSV file; checked for shape and
    finiteness, phases strictly increasing in [0, 1)."""
    path = Path(path)
    if not path.is_file():
        raise KinematicsFileError(f"bell.kinematics_file = {str(path)!r}: file not found")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as f:
                phases = np.asarray(f["phase"], dtype=np.float64)
                stack = np.asarray(f["contours"], dtype=np.float64)
        except (KeyError, ValueError, OSError) as err:
            raise KinematicsFileError(f"{path}: needs arrays 'phase' (K,) and 'contours' "
                                      f"(K, M, 2) ({err})") from None
        if phases.ndim != 1 or stack.ndim != 3 or stack.shape[0] != len(phases) \
                or stack.shape[2] != 2:
            raise KinematicsFileError(f"{path}: 'phase' has shape {phases.shape} and "
                                      f"'contours' {stack.shape}; expected (K,) and (K, M, 2)")
        contours = list(stack)
    elif path.suffix.lower() == ".csv":
        lines = [ln for ln in path.read_text().splitlines() if ln.strip() and
                 not ln.lstrip().startswith("#")]
        if not lines or [c.strip() for c in lines[0].split(",")] != ["phase", "x", "y"]:
            raise KinematicsFileError(f"{path}: the first line must be the header phase,x,y")
        try:
            rows = np.array([[float(c) for c in ln.split(",")] for ln in lines[1:]])
        except ValueError as err:
            raise KinematicsFileError(f"{path}: {err}") from None
        if rows.ndim != 2 or rows.shape[1] != 3:
            raise KinematicsFileError(f"{path}: every row must hold three numbers phase,x,y")
        starts = np.flatnonzero(np.r_[True, rows[1:, 0] != rows[:-1, 0]])
        phases = rows[starts, 0]
        contours = np.split(rows[:, 1:], starts[1:])
    else:
        raise KinematicsFileError(f"bell.kinematics_file = {str(path)!r}: expected a .npz or "
                                  ".csv file")
    if len(phases) == 0:
        raise KinematicsFileError(f"{path}: no contour")
    if not (np.all(np.isfinite(phases)) and all(np.all(np.isfinite(c)) for c in contours)):
        raise KinematicsFileError(f"{path}: phases and coordinates must be finite numbers")
    if phases[0] < 0.0 or phases[-1] >= 1.0 or np.any(np.diff(phases) <= 0.0):
        raise KinematicsFileError(f"{path}: phases must increase strictly within [0, 1), each "
                                  f"phase's nodes together (got {list(np.round(phases, 6))})")
    for phase, c in zip(phases, contours):
        if len(c) < 3:
            raise KinematicsFileError(f"{path}: the contour at phase {phase:g} has {len(c)} "
                                      "nodes; at least 3 are needed")
    return phases, contours


class ReplayKinematics(Kinematics):
    """The stroke of ``bell`` (its kinematics_file, nodes, t_cont + t_exp) replayed from its
    file; see the module's docstring. ``phases`` (K,), ``keyframes`` (K, M, 2) resampled,
    ``area`` [m^2] kept, ``area_correction`` (relative, largest over the file's phases)."""

    def __init__(self, bell, check_samples: int = 200):
        self.bell = bell
        self.period = bell.t_cont + bell.t_exp
        path = bell.kinematics_file
        phases, contours = read_contours(path)
        areas = np.array([polygon_area(c) for c in contours])
        if np.any(areas == 0.0) or (np.any(areas > 0) and np.any(areas < 0)):
            flipped = phases[np.sign(areas) != np.sign(areas[0])]
            where = f"{flipped[0]:g}" if len(flipped) else f"{phases[areas == 0.0][0]:g}"
            raise KinematicsFileError(f"{path}: the contour changes topology at phase {where}: "
                                      "its orientation differs from phase "
                                      f"{phases[0]:g}'s (it turns inside out or has no area)")
        if areas[0] < 0:   # clockwise: run every contour the other way from the same start
            contours = [np.vstack([c[:1], c[:0:-1]]) for c in contours]
        for phase, c in zip(phases, contours):
            if self_intersects(np.asarray(c)):
                raise KinematicsFileError(f"{path}: the contour at phase {phase:g} crosses "
                                          "itself")
        self.phases = phases
        self.keyframes = np.array([np.asarray(c) if len(c) == bell.nodes else
                                   resample_polyline(np.asarray(c), bell.nodes)
                                   for c in contours])
        if len(phases) > 1:
            from scipy.interpolate import CubicSpline   # heavy: scipy, off the scene import
            knots = np.r_[phases, phases[0] + 1.0]
            self._spline = CubicSpline(knots, np.concatenate([self.keyframes,
                                                              self.keyframes[:1]]),
                                       axis=0, bc_type="periodic")
        else:
            self._spline = None
        self.area = polygon_area(self._nodes(0.0))
        self.area_correction = float(np.max(np.abs(np.abs(areas) - self.area)) / self.area)
        self.rest = self.contour(0.0)
        for phase in np.linspace(0.0, 1.0, check_samples, endpoint=False):
            c = self._nodes(phase)
            if not polygon_area(c) > 0.0 or self_intersects(c) \
                    or not np.all(np.isfinite(self.contour_at_phase(phase))):
                k = np.searchsorted(phases, phase, side="right") - 1
                after = phases[(k + 1) % len(phases)]
                raise KinematicsFileError(
                    f"{path}: between phases {phases[k]:g} and {after:g} the interpolated "
                    f"contour crosses itself or turns inside out (at phase {phase:.3f}); give "
                    "more contours there")

    def _nodes(self, phase: float) -> np.ndarray:
        if self._spline is None:
            return self.keyframes[0]
        first = self.phases[0]   # the spline's range is [first, first + 1)
        return self._spline(first + (phase - first) % 1.0)

    def contour_at_phase(self, phase: float) -> np.ndarray:
        """(M, 2) contour [m] at the fraction ``phase`` of the cycle."""
        return keep_area(self._nodes(phase), self.area)

    def contour(self, t: float) -> np.ndarray:
        return self.contour_at_phase((t / self.period) % 1.0)


def write_npz(path, phases, contours) -> None:
    """Write a kinematics file (NPZ) of contours (K, M, 2) [m] at phases (K,)."""
    np.savez(path, phase=np.asarray(phases, dtype=np.float64),
             contours=np.asarray(contours, dtype=np.float64))


def write_csv(path, phases, contours) -> None:
    """Write a kinematics file (CSV) of contours [(M_k, 2)] [m] at phases (K,)."""
    lines = ["phase,x,y"] + [f"{float(p)!r},{float(x)!r},{float(y)!r}"
                             for p, c in zip(phases, contours) for x, y in np.asarray(c)]
    Path(path).write_text("\n".join(lines) + "\n")
