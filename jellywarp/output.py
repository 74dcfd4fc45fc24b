"""run.h5: one HDF5 file per run (layout in README.md, "Output").

The file is changed only while a frame is appended (per-step records wait in memory until the
next frame) and flushed right after, so a run killed part-way leaves a file that h5py opens,
holding every frame written before. (SWMR mode is not used: after a crash its consistency flags
make a plain h5py.File() refuse the file until h5clear is run.)
"""

from pathlib import Path

import h5py
import numpy as np
import warp as wp

import jellywarp
from jellywarp.records import BODY_FIELDS, FIELDS
from jellywarp.scene import Scene, scene_to_toml

STEP_FIELDS = FIELDS
# a bell scene adds these; energy_loss is the water's kinetic energy [J/m] (eq. 13's E^l)
BELL_STEP_FIELDS = BODY_FIELDS + ("energy_loss",)


# what a run writes when it starts; everything else is written at its end
CREATION_ATTRS = ("scene", "jellywarp_version", "warp_version", "device", "seed")
# a creature of an evolution: its normalised fitness (attribute NORMALISED) and what it is
# normalised by (this group's attributes), written after the run (write_normalised_fitness)
NORMALISED = "fitness_normalised"
NORMALISATION = "normalisation"


class RunWriter:
    """Appends frames and per-step records to ``path``; use as a context manager."""

    def __init__(self, path, scene: Scene, num_nodes: int, device: str, seed: int,
                 contour_nodes: int = 0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = h5py.File(self.path, "w")
        self.file = f
        f.attrs["scene"] = scene_to_toml(scene)
        f.attrs["jellywarp_version"] = jellywarp.__version__
        f.attrs["warp_version"] = wp.config.version
        f.attrs["device"] = device
        f.attrs["seed"] = seed
        n = num_nodes
        frames = f.create_group("frames")
        frames.create_dataset("time", (0,), maxshape=(None,), dtype="f8")
        fluid = frames.create_group("fluid")
        chunk = lambda *s: (1,) + s  # one frame per chunk
        fluid.create_dataset("x", (0, n, 2), maxshape=(None, n, 2), dtype="f8", chunks=chunk(n, 2))
        fluid.create_dataset("u", (0, n, 2), maxshape=(None, n, 2), dtype="f8", chunks=chunk(n, 2))
        fluid.create_dataset("p", (0, n), maxshape=(None, n), dtype="f8", chunks=chunk(n))
        fluid.create_dataset("active", (0, n), maxshape=(None, n), dtype="bool", chunks=chunk(n))
        if contour_nodes:
            m = contour_nodes
            frames.create_group("bell").create_dataset(
                "contour", (0, m, 2), maxshape=(None, m, 2), dtype="f8", chunks=chunk(m, 2))
        self.fields = STEP_FIELDS + (BELL_STEP_FIELDS if contour_nodes else ())
        steps = f.create_group("steps")
        for name in self.fields:
            steps.create_dataset(name, (0,), maxshape=(None,), dtype="f8", chunks=(4096,))
        f.flush()
        self._pending = []

    @classmethod
    def reopen(cls, path, frames: int, steps: int) -> "RunWriter":
        """An existing run.h5 opened to go on writing after its first ``frames`` frames and
        ``steps`` step records (anything after them, written after the checkpoint, is cut)."""
        self = cls.__new__(cls)
        self.path = Path(path)
        self.file = h5py.File(self.path, "r+")
        f = self.file
        if "frames/time" not in f or "steps/time" not in f or \
                f["frames/time"].shape[0] < frames or f["steps/time"].shape[0] < steps:
            self.file.close()
            raise ValueError("it holds fewer frames or steps than the checkpoint")
        fr = self.file["frames"]
        for ds in [fr["time"]] + [fr["fluid"][k] for k in fr["fluid"]] + (
                [fr["bell"]["contour"]] if "bell" in fr else []):
            ds.resize((frames,) + ds.shape[1:])
        self.fields = STEP_FIELDS + (BELL_STEP_FIELDS if "bell" in fr else ())
        for name in self.fields:
            self.file["steps"][name].resize((steps,))
        for key in set(self.file.attrs) - set(CREATION_ATTRS):   # the end's results go
            del self.file.attrs[key]
        if NORMALISATION in self.file:
            del self.file[NORMALISATION]
        self.file.flush()
        self._pending = []
        return self

    def frames_written(self) -> int:
        """The number of frames in the file so far."""
        return int(self.file["frames/time"].shape[0])

    def records_written(self) -> int:
        """The number of step records in the file so far (those kept for the next frame not
        counted)."""
        return int(self.file["steps/time"].shape[0])

    def store_scene(self, scene: Scene) -> None:
        """Replace the stored scene (a resumed run's, whose time.end may be later)."""
        self.file.attrs["scene"] = scene_to_toml(scene)

    def records(self) -> np.ndarray:
        """The step records written so far (n, F), columns batch.FIELDS (+ BODY_FIELDS)."""
        names = FIELDS + (BODY_FIELDS if "body_y" in self.file["steps"] else ())
        return np.stack([self.file["steps"][n][:] for n in names], axis=1)

    def add_steps(self, rows: np.ndarray) -> None:
        """Step records (n, F), columns batch.FIELDS (+ batch.BODY_FIELDS), kept until the next
        frame."""
        if len(rows):
            self._pending.append(np.asarray(rows, dtype=np.float64))

    def _flush_steps(self) -> None:
        if not self._pending:
            return
        rows = np.concatenate(self._pending)
        columns = {name: rows[:, k] for k, name in enumerate(FIELDS + BODY_FIELDS[
            : rows.shape[1] - len(FIELDS)])}
        if "body_y" in columns:
            columns["energy_loss"] = columns["kinetic_energy"]
        for name in self.fields:
            ds = self.file["steps"][name]
            start = ds.shape[0]
            ds.resize((start + len(rows),))
            ds[start:] = columns[name]
        self._pending = []

    def add_frame(self, t: float, x, u, p, active, contour=None) -> None:
        """One frame: node positions [m] (world), velocity, pressure, active flags, and the
        bell's contour [m] (world) in a bell scene."""
        fr = self.file["frames"]
        k = fr["time"].shape[0]
        data = [(fr["fluid"], "x", x), (fr["fluid"], "u", u), (fr["fluid"], "p", p),
                (fr["fluid"], "active", active)]
        if contour is not None:
            data.append((fr["bell"], "contour", contour))
        for group, name, value in data:
            ds = group[name]
            ds.resize((k + 1,) + ds.shape[1:])
            ds[k] = value
        fr["time"].resize((k + 1,))
        fr["time"][k] = t
        self._flush_steps()
        self.file.flush()

    def close(self, **summary) -> None:
        """Write what is pending, ``summary`` as root attributes, and close."""
        if self.file.id.valid:
            self._flush_steps()
            for k, v in summary.items():
                self.file.attrs[k] = v
            self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_normalised_fitness(path, value: float, definition: str, reference: dict, weights,
                             cycles: int, evolution: str) -> None:
    """Add to a finished run.h5 its normalised fitness, as attribute ``fitness_normalised``
    beside the SI ``fitness``, and group ``/normalisation`` whose attributes say what it is:
    ``definition`` (in words), the initial creature's ``distance``, ``bending_energy`` and
    ``energy_loss`` it divides by, the ``weights`` (w_v, w_b, w_e), the ``cycles`` those terms
    were swum over and the ``evolution`` (evolve.h5) they come from."""
    with h5py.File(path, "r+") as f:
        f.attrs[NORMALISED] = value
        if NORMALISATION in f:
            del f[NORMALISATION]
        group = f.create_group(NORMALISATION)
        group.attrs["definition"] = definition
        for name in ("distance", "bending_energy", "energy_loss"):
            group.attrs[name] = reference[name]
        group.attrs["weights"] = list(weights)
        group.attrs["cycles"] = cycles
        group.attrs["evolution"] = evolution
