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

_BASE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _DuplicateKey(Exception):
    """A mapping of the document holds one key twice (``key``, the 1-based ``lines`` of both)."""

    def __init__(self, key: object, lines: tuple[int, int]) -> None:
        super().__init__(key, lines)
        self.key = key
        self.lines = lines


class _Loader(_BASE_LOADER):  # type: ignore[misc,valid-type]
    """The safe loader, refusing a mapping that holds a key twice (PyYAML keeps the last one
    silently: a marker map's second ``M5:`` replaced the first without a word)."""

    def construct_mapping(self, node, deep=False):  # noqa: ANN001, ANN201 - PyYAML's signature
        if isinstance(node, yaml.MappingNode):
            seen: dict[object, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":   # '<<: *base': its keys may be overridden
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:           # an unhashable key: PyYAML's own error follows
                    continue
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise _DuplicateKey(key, (first, line))
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


_LOADER = _Loader


class YamlFileError(TrialFileError):
    """A YAML input that is too large, not UTF-8, holds too many aliases or is not valid YAML."""


def read_yaml(path: str | PathLike, what: str, error: type[Exception] = YamlFileError) -> object:
    """The document of the YAML file ``path`` (``what``: what it is, for the messages), or
    ``error`` naming the file and what is wrong (a key given twice in one mapping included)."""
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
    except _DuplicateKey as exc:
        raise error(f"{path}: the {what} has the key {exc.key!r} twice in one mapping (lines {exc.lines[0]} and "
                    f"{exc.lines[1]}); expected each key once (YAML would keep the last silently)") from None
    except yaml.YAMLError as exc:
        raise error(f"{path}: the {what} is not valid YAML ({str(exc).splitlines()[0]})") from None
