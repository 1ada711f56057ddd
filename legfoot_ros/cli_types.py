"""argparse types shared by the ``legfoot`` commands."""

from __future__ import annotations

import argparse
from pathlib import Path


def output_path(text: str) -> Path:
    """``--out``: a non-empty path (an empty one would write into the working directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a directory or file path, got {text!r} (an empty path would "
                                         f"write into the working directory)")
    return Path(text)
