"""``python -m skporo.cli``."""

from __future__ import annotations

import sys

from . import main

if __name__ == "__main__":   # not on import (the docs' API reference imports it)
    sys.exit(main())

