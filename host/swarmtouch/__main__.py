"""Allow ``python -m swarmtouch``."""

import sys

from swarmtouch.cli import main

sys.exit(main())
