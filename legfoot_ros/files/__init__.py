"""Readers (and a writer) of trial files: C3D, Qualisys QTM TSV, OpenSim TRC + GRF .mot.

Each reader returns a :class:`legfoot_ros.core.trial.Trial` in SI units (m, N, N·m, s) in a
right-handed Z-up lab frame, occluded markers NaN, with notes saying what was converted.
Malformed or missing files raise :class:`~legfoot_ros.files.errors.TrialFileError` (or a
subclass) naming the file and the item.

Names are imported lazily, so that ``import legfoot_ros.files.<module>`` does not pull in
ezc3d or the other readers.
"""

from __future__ import annotations

from importlib import import_module

_EXPORTS = {
    "read_trial": "trials", "detect_vertical_axis": "readers", "COP_MIN_VERTICAL_FORCE_N": "readers",
    "read_c3d": "c3d",
    "read_qtm_tsv": "qtm_tsv", "write_qtm_tsv": "qtm_tsv",
    "read_trc": "opensim", "read_mot": "opensim", "read_opensim": "opensim",
    "TrialFileError": "errors", "TruncatedFileError": "errors", "UnknownFormatError": "errors",
    "MissingItemError": "errors", "MissingFileError": "errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
