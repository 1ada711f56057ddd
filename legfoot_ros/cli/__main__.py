"""``python -m legfoot_ros.cli ARGS``: the ``legfoot`` command."""

import sys

from legfoot_ros.cli import main

sys.exit(main())
