"""The ``legfoot`` command: :func:`main`, the subcommands one module each (``cli.replay``,
``cli.process``, ...), the command table in ``cli.commands``.

Importing this package is cheap: ``main`` imports the command table when it runs.
"""

from __future__ import annotations


def main(argv: list[str] | None = None) -> int:
    """``legfoot ARGV`` (``sys.argv[1:]`` when None): the exit status (``cli.commands.main``)."""
    from legfoot_ros.cli.commands import main as run

    return run(argv)
