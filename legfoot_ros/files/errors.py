"""Named errors of the file readers (``legfoot_ros.files``).

Every message names the file and the item concerned (a field, marker, plate, line or column)
and says what was expected and what came, e.g.::

    /data/walk.tsv: line 14 (frame 3), column 'RHEE Y': expected a number, got 'abc'
    /data/walk.c3d: marker 'RTOE': expected among the file's 212 marker labels, got absent

No other exception type escapes a reader on a malformed or missing file: errors raised by the
underlying libraries (ezc3d, numpy, the OS) are wrapped into one of these, with the original
exception chained as ``__cause__``.
"""

from __future__ import annotations

from os import PathLike

from legfoot_ros.core.errors import LegfootError, printable

ITEM_LIMIT = 200
"""Characters of each part of a message (item, expected, got, detail) at most: a damaged file's
text is escaped and cut (``core.errors.printable``), never printed raw."""


class TrialFileError(LegfootError):
    """A trial file cannot be read as the format it claims to be.

    Attributes: ``path`` (str), ``item`` (what was being read: 'field NO_OF_FRAMES',
    "marker 'RHEE'", 'line 12, column 5', 'plate 2', ...), ``expected`` and ``got``
    (short descriptions, may be None) and ``detail`` (free text, may be None).

    ``TrialFileError("<file>: <what went wrong>")`` with a single, already composed message is
    accepted too (``path`` and ``item`` are then None); the readers here always give both.
    """

    def __init__(self, path: str | PathLike, item: str | None = None, expected: object = None,
                 got: object = None, detail: str | None = None) -> None:
        self.item = item
        self.expected = expected
        self.got = got
        self.detail = detail
        if item is None:
            self.path = None
            super().__init__(printable(path, 5 * ITEM_LIMIT))
            return
        self.path = str(path)
        message = f"{printable(self.path, 5 * ITEM_LIMIT)}: {printable(item, ITEM_LIMIT)}"
        if expected is not None:
            message += f": expected {printable(expected, ITEM_LIMIT)}"
        if got is not None:
            got_text = printable(got, ITEM_LIMIT)
            message += f", got {got_text}" if expected is not None else f": got {got_text}"
        if detail:
            message += f" ({printable(detail, ITEM_LIMIT)})"
        super().__init__(message)

    def __reduce__(self):  # keep the named arguments through pickling (multiprocessing)
        if self.item is None:
            return (type(self), (str(self),))
        return (type(self), (self.path, self.item, self.expected, self.got, self.detail))


class TruncatedFileError(TrialFileError):
    """The file ends before the data its header announces (a cut copy, an interrupted export)."""


class UnknownFormatError(TrialFileError):
    """The file is not of a format these readers know (extension or content)."""


class MissingItemError(TrialFileError):
    """A required field, column, marker or plate is absent from the file."""


class ImplausibleUnitsError(TrialFileError):
    """The data contradict the unit the file states (markers that span 1400 m 'in metres'):
    the field, the stated unit and what the data look like are named."""


class MissingFileError(TrialFileError, FileNotFoundError):
    """The file does not exist (also a ``FileNotFoundError``)."""

    def __init__(self, path: str | PathLike, item: str = "file", expected: object = "an existing file",
                 got: object = "no such file", detail: str | None = None) -> None:
        TrialFileError.__init__(self, path, item, expected, got, detail)


class RecordingFileError(TrialFileError):
    """A rosbag2 recording given as input cannot be read: an empty file or directory, no MCAP,
    damaged bytes (a chunk that does not decompress or fails its CRC), undecodable messages."""


class RecordingCutShortError(RecordingFileError):
    """A recording whose writer was stopped before closing it (killed): its MCAP ends without
    the summary, or ``metadata.yaml`` is missing. ``legfoot recording recover DIR`` finishes it."""


__all__ = ["TrialFileError", "TruncatedFileError", "UnknownFormatError", "MissingItemError",
           "ImplausibleUnitsError", "MissingFileError", "RecordingFileError", "RecordingCutShortError"]
