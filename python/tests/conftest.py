"""The package from this checkout, installed or not (`pip install ./python` installs it)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
