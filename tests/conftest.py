"""Shared test set-up: the repository root on ``sys.path``, so that tests can import ``sitl_fixtures``."""

from __future__ import annotations

import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
