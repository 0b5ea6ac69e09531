"""``python -m viewplan_ros.cli``: the same as the ``viewplan`` command."""
import sys

from . import main

sys.exit(main())
