"""Imported first by every benchmark and study: this checkout's ``estimator`` and ``sim``
before any installed copy (a script's own folder is all Python puts on ``sys.path``)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path[:1]:
    sys.path.insert(0, str(ROOT))
