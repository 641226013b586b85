"""Runs tests/blender with pytest inside Blender and exits with pytest's code:
    blender -b --factory-startup --python-exit-code 1 --python tests/blender/run_in_blender.py -- [pytest args]
"""
import sys
from pathlib import Path

import pytest

here = Path(__file__).resolve().parent
args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
sys.exit(pytest.main(["-q", "-p", "no:cacheprovider", "--rootdir", str(here.parents[1]), str(here), *args]))
