"""`python -m spharm_tools cohort ...` (and `report ...`): the console script without an install."""
import sys

from .population.cli import main

sys.exit(main())
