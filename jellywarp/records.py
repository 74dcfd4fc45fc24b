"""The record of a step on the host: its field names and columns, generated from the one record
layout the kernels write (kernels.layout, FLUID_RECORD and BODY_RECORD), and the record types
the run loop hands to ``on_step``."""

import dataclasses

import numpy as np

from jellywarp.kernels.layout import BODY_RECORD, FLUID_RECORD

FIELDS = tuple(name for name, _, _ in FLUID_RECORD)
BODY_FIELDS = tuple(name for name, _, _ in BODY_RECORD)
COLUMN = {name: k for k, name in enumerate(FIELDS + BODY_FIELDS)}   # a field's column
UNITS = {name: unit for name, unit, _ in FLUID_RECORD + BODY_RECORD}
MEANINGS = {name: meaning for name, _, meaning in FLUID_RECORD + BODY_RECORD}
COUNTS = ("inside", "reflected")   # body fields that count particles (integers)

StepRecord = dataclasses.make_dataclass(
    "StepRecord", [("step", int)] + [(name, float) for name in FIELDS])
StepRecord.__doc__ = ("A water step's record: " + "; ".join(
    f"{name} [{UNITS[name]}] {MEANINGS[name]}" for name in FIELDS))


class BellStepRecord(dataclasses.make_dataclass(
        "BellStepRecord", [(name, int if name in COUNTS else float, 0) for name in BODY_FIELDS],
        bases=(StepRecord,))):
    """A water step's record plus the body's (kernels.layout.BODY_RECORD)."""

    @property
    def energy_loss(self) -> float:
        """The paper's energy loss E^l: the water's kinetic energy [J/m]."""
        return self.kinetic_energy


def record_of(row: np.ndarray, step: int):
    """The StepRecord (or BellStepRecord) of one history row of ``step``."""
    values = dict(zip(FIELDS + BODY_FIELDS, row.tolist()))
    if len(row) > len(FIELDS):
        for name in COUNTS:
            values[name] = int(values[name])
        return BellStepRecord(step, **values)
    return StepRecord(step, **values)
