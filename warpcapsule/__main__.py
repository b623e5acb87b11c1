"""python -m warpcapsule ...: the same as the warpcapsule command (warpcapsule/cli.py)."""

import sys

from .cli import main

sys.exit(main())
