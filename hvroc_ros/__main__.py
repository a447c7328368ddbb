"""``python -m hvroc_ros COMMAND ...`` is ``hvroc COMMAND ...``."""

import sys

from hvroc_ros.cli import main

sys.exit(main())
