"""``python -m skporo.cli``."""

import sys

from . import main

sys.exit(main())
