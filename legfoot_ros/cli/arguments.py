"""argparse types shared by the ``legfoot`` commands."""

from __future__ import annotations

import argparse
from pathlib import Path


class UsageError(Exception):
    """A bad command line: reported on one line of stderr, exit status 2."""


def output_path(text: str) -> Path:
    """``--out``: a non-empty path (an empty one would write into the working directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a directory or file path, got {text!r} (an empty path would "
                                         f"write into the working directory)")
    return Path(text)


SUBJECT_OPTIONS: dict[str, str] = {"mass_kg": "--mass", "height_m": "--height", "foot_length_m": "--foot-length"}
"""Subject numbers given on the command line: core argument name -> flag."""


def subject_number(argument: str):
    """An argparse type for a subject number (``argument``: mass_kg, height_m or foot_length_m):
    a number within the core's bounds (``core.anthropometry.SUBJECT_BOUNDS``: mass 2-400 kg,
    height 0.4-2.8 m, foot length 0.05-0.5 m), refused at parsing (exit 2) otherwise."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        from legfoot_ros.core.anthropometry import check_subject_value  # numpy only, not the compiled core
        from legfoot_ros.core.errors import InvalidSubjectError
        try:
            return check_subject_value(argument, v)
        except InvalidSubjectError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{argument}: ")) from None
    parse.__name__ = SUBJECT_OPTIONS[argument].lstrip("-")  # argparse names the type in its messages
    return parse


def subject_overrides_error(args: argparse.Namespace, prog: str) -> str | None:
    """The usage error of subject numbers given with ``--subject`` (the subject file fixes the
    model's mass, height and foot length: a number beside it would be ignored), or None."""
    if getattr(args, "subject", None) is None:
        return None
    given = [flag for name, flag in SUBJECT_OPTIONS.items() if getattr(args, name, None) is not None]
    if not given:
        return None
    return (f"{prog}: error: {', '.join(given)} not allowed with --subject (the subject file {args.subject} fixes "
            f"the model's mass, height and foot length; calibrate again, or give --static, to change them)")


MARKER_UNITS_HELP = ("the marker unit of the trial files (mm, cm or m) in place of the one they state (C3D "
                     "POINT:UNITS, TRC Units, QTM's mm); without it the stated unit is checked against the markers' "
                     "extent and a contradiction is refused")


def add_marker_units_option(p: argparse.ArgumentParser) -> None:
    """``--marker-units mm|cm|m`` (``files.readers.check_marker_units``: the override)."""
    p.add_argument("--marker-units", choices=("mm", "cm", "m"), default=None, help=MARKER_UNITS_HELP)


def file_subject_number(path: object, argument: str, value: object) -> float:
    """A subject number taken from a trial file (``argument``: mass_kg or height_m) checked as the
    option would be: out of the core's bounds it is bad data, a ``LegfootError`` (exit 1)
    naming the file and the flag that overrides it, not a usage error of a flag not given."""
    from legfoot_ros.core.anthropometry import check_subject_value
    from legfoot_ros.core.errors import InvalidSubjectError, LegfootError
    try:
        return check_subject_value(argument, value)
    except InvalidSubjectError as exc:
        raise LegfootError(f"{path}: the file's subject {exc}; give {SUBJECT_OPTIONS[argument]} to use another "
                           f"value") from None


OUT_DEPTH = 4
"""How deep below --out the output rules look (DIR/<trial>/<leg>/report/<file> is the deepest
a command writes)."""


def add_overwrite_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--overwrite`` of the commands that write DIR/recording/ (process, replay, live, demo)."""
    p.add_argument("--overwrite", action="store_true",
                   help=f"replace {what}; without it a run refuses to start (docs/reliability.md). What is not a "
                        "recording, or a symbolic link, is never deleted")


def _entries(out: Path, depth: int = OUT_DEPTH):
    """The entries of ``out`` down to ``depth`` levels (``os.DirEntry``), links not followed."""
    import os

    stack = [(out, 1)]
    while stack:
        folder, level = stack.pop()
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError:
            continue
        for e in entries:
            yield e
            if level < depth and not e.is_symlink() and e.is_dir(follow_symlinks=False):
                stack.append((Path(e.path), level + 1))


def links_out_of(out: Path, depth: int = OUT_DEPTH) -> list[tuple[Path, Path]]:
    """The symbolic links in ``out`` (down to ``depth`` levels, links not followed) whose target
    is outside ``out``: (link, target), sorted."""
    if not out.is_dir():
        return []
    root = out.resolve()
    links = [Path(e.path) for e in _entries(out, depth) if e.is_symlink()]
    return sorted((p, p.resolve()) for p in links if not p.resolve().is_relative_to(root))


def check_output_dir(out: Path, prog: str, *, overwrite: bool, recordings: tuple[Path, ...] = (),
                     replace_own: bool = False, find_recordings: bool = False) -> None:
    """The output-directory rules of every command that writes DIR, before it writes anything:
    no symbolic link in DIR leads out of it (it is refused, naming it: results are never written
    through it), and each recording to be written (``recordings``; with ``find_recordings`` every
    ``recording`` folder in DIR as well) may be replaced (``recordings.recording.check_recording_path``:
    ``overwrite`` any recording, ``replace_own`` one this package wrote). Raises ``UsageError``
    (exit 2) with one line."""
    if not out.exists():
        return
    links = links_out_of(out)
    if links:
        (link, target), more = links[0], len(links) - 1
        raise UsageError(f"{prog}: error: --out: {link} is a symbolic link to {target}, outside {out}"
                         + (f" (and {more} more)" if more else "") + ": not followed, results are never written "
                         "outside --out; remove it or choose another --out")
    from legfoot_ros.recordings.recording import RecordingExistsError, check_recording_path

    found = [Path(e.path) for e in _entries(out) if e.name == "recording"] if find_recordings else []
    try:
        for path in dict.fromkeys([*recordings, *found]):
            check_recording_path(path, overwrite=overwrite, replace_own=replace_own)
    except RecordingExistsError as exc:
        raise UsageError(f"{prog}: error: {exc}") from None


def remove_own_recording(path: Path) -> bool:
    """Delete the recording at ``path`` if this package wrote it (``recordings.recording``:
    ``check_recording_path`` with ``replace_own``; the demo's earlier output); returns whether
    it did. Anything else there raises ``RecordingExistsError`` and stays (call
    :func:`check_output_dir` first for the one-line usage error)."""
    import shutil

    from legfoot_ros.recordings.recording import check_recording_path

    if check_recording_path(path, replace_own=True) != "own":
        return False
    shutil.rmtree(path)
    return True
