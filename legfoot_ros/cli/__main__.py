"""``python -m legfoot_ros.cli ARGS``: the ``legfoot`` command."""

from legfoot_ros.cli import run

run()
