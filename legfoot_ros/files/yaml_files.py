"""Reading the package's YAML inputs (marker maps, subject files) with bounds: a size cap, UTF-8
text and few aliases, so that a damaged or hostile file is a one-line error naming it, not a
``UnicodeDecodeError`` traceback or an alias bomb that takes gigabytes."""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import Final

import yaml

from legfoot_ros.files.errors import TrialFileError

MAX_YAML_BYTES: Final = 1_000_000
"""Largest YAML input read, bytes (a marker map or subject file is a few kB)."""
MAX_YAML_ALIASES: Final = 20
"""Most YAML aliases (``*name``) a file may hold: the shipped maps use none, and an alias bomb needs
many (9 levels of 9 aliases make 9**9 elements once walked)."""

_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class YamlFileError(TrialFileError):
    """A YAML input that is too large, not UTF-8, holds too many aliases or is not valid YAML."""


def read_yaml(path: str | PathLike, what: str, error: type[Exception] = YamlFileError) -> object:
    """The document of the YAML file ``path`` (``what``: what it is, for the messages), or
    ``error`` naming the file and what is wrong."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if len(data) > MAX_YAML_BYTES:
        raise error(f"{path}: the {what} is over {MAX_YAML_BYTES:,} bytes; expected a small YAML file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: the {what} is not UTF-8 text (byte {data[exc.start]:#04x} at offset {exc.start})") from None
    try:
        aliases = sum(isinstance(e, yaml.AliasEvent) for e in yaml.parse(text, Loader=_LOADER))
        if aliases > MAX_YAML_ALIASES:
            raise error(f"{path}: the {what} holds {aliases} YAML aliases; at most {MAX_YAML_ALIASES} are read")
        return yaml.load(text, Loader=_LOADER)
    except yaml.YAMLError as exc:
        raise error(f"{path}: the {what} is not valid YAML ({str(exc).splitlines()[0]})") from None
