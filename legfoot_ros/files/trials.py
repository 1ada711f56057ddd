"""One entry point for every trial file: ``read_trial(path)`` dispatches on the extension.

=========  =========================================================================
``.c3d``   :func:`legfoot_ros.files.c3d.read_c3d` (markers, plates, subject, events)
``.tsv``   :func:`legfoot_ros.files.qtm_tsv.read_qtm_tsv` (QTM 3D export + ``_f_N`` force files)
``.trc``   :func:`legfoot_ros.files.opensim.read_opensim` (markers + ``<stem>_grf.mot``)
``.mcap``  a recording of our topics (:func:`legfoot_ros.recordings.recording.read_recording_trial`)
=========  =========================================================================

What the readers share (units, the vertical axis, plates in the lab) is in ``files.readers``.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import Sequence

from legfoot_ros.core.trial import Trial
from legfoot_ros.files.errors import TrialFileError, UnknownFormatError
from legfoot_ros.files.readers import check_file

SUPPORTED_SUFFIXES = (".c3d", ".tsv", ".trc")


def is_recording(path: str | PathLike) -> bool:
    """``path`` is meant as a rosbag2 recording: an ``.mcap`` file, or a directory holding
    ``metadata.yaml`` or an ``.mcap`` file (whether it is readable is for the reader to say)."""
    d = Path(path)
    if d.suffix.lower() == ".mcap":
        return d.is_file()
    return d.is_dir() and ((d / "metadata.yaml").is_file() or any(d.glob("*.mcap")))


def read_trial(path: str | PathLike, *, force_files: Sequence[str | PathLike] | None = None,
               vertical_axis: str = "auto", markers: Sequence[str] | None = None,
               subject: dict[str, float] | None = None, marker_units: str | None = None) -> Trial:
    """Read a trial file by its extension (.c3d, .tsv, .trc), or a rosbag2 recording directory
    of our topics (``recording.read_recording_trial``; its labels are mapped like a file's).

    ``force_files``: QTM force TSVs for a .tsv (default: ``<stem>_f_1.tsv``, ``_f_2`` ... next to
    it) or the GRF .mot for a .trc (default ``<stem>_grf.mot``); not used for .c3d.
    ``markers``: keep only these labels (MissingItemError if one is absent).
    ``subject``: values that override or complete what the file says (mass_kg, height_m, ...).
    ``marker_units``: 'mm', 'cm' or 'm' in place of the file's marker unit (C3D POINT:UNITS, TRC
    Units, QTM's mm), which is otherwise checked against the data (:func:`check_marker_units`);
    not for a recording (its markers are in m by our topics' definition).
    """
    d = Path(path)
    if is_recording(d):
        if marker_units is not None:
            raise TrialFileError(d, "argument marker_units", "none for a recording (its markers are in m)",
                                 repr(marker_units))
        from legfoot_ros.recordings.recording import read_recording_trial
        return read_recording_trial(d)
    p = check_file(path)
    suffix = p.suffix.lower()
    if suffix == ".c3d":
        if force_files:
            raise TrialFileError(p, "argument force_files", "none for a C3D (its plates are inside)",
                                 f"{len(force_files)} file(s)")
        from legfoot_ros.files.c3d import read_c3d
        return read_c3d(p, markers=markers, vertical_axis=vertical_axis, subject=subject, marker_units=marker_units)
    if suffix == ".tsv":
        from legfoot_ros.files.qtm_tsv import read_qtm_tsv
        return read_qtm_tsv(p, force_files, markers=markers, vertical_axis=vertical_axis, subject=subject,
                            marker_units=marker_units)
    if suffix == ".trc":
        from legfoot_ros.files.opensim import read_opensim
        mot = None
        if force_files:
            if len(force_files) != 1:
                raise TrialFileError(p, "argument force_files", "one GRF .mot for a .trc",
                                     f"{len(force_files)} files")
            mot = force_files[0]
        return read_opensim(p, mot, markers=markers, vertical_axis=vertical_axis, subject=subject,
                            marker_units=marker_units)
    if suffix == ".mot":
        raise UnknownFormatError(p, "extension '.mot'", "a marker file (.c3d, .tsv or .trc)",
                                 "an OpenSim motion/GRF file", "read the .trc and pass the .mot as force_files")
    raise UnknownFormatError(p, f"extension {suffix or '(none)'!r}",
                             "one of " + ", ".join(SUPPORTED_SUFFIXES), suffix or "no extension")
