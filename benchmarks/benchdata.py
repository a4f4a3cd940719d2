"""Where the benchmarks find the shared models and clips (one rule for all of them).

``$USDRIG_TEST_DATA`` if set (the tests read the same variable), else
``../shared/data`` beside the repository. Benchmarks run as scripts, so this
folder is on ``sys.path`` and they ``import benchdata``.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def default_data_dir() -> Path:
    """The shared data folder the benchmarks read by default."""
    env = os.environ.get("USDRIG_TEST_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"
