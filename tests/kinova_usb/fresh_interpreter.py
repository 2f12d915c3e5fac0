"""Run test code in a fresh interpreter with the SDK stand-ins installed.

The dynamic loader reads ``LD_LIBRARY_PATH`` only when a process starts, so tests of how the SDK
and its command layer are found run their code in a new ``python -c``, with the fake SDK's
variables of this process removed and the test's own set.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parents[1]


def run_python(code: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """Run ``code`` (dedented) in a fresh interpreter with ``env`` over a clean environment."""
    prelude = (
        f"import sys; sys.path.insert(0, {str(HERE)!r}); import standins; standins.install()\n"
    )
    clean = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("FAKE_KINOVA") and k not in ("HAPEX_KINOVA_SDK_DIR", "LD_LIBRARY_PATH")
    }
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        env={**clean, **env},
        capture_output=True,
        text=True,
        cwd=PROJECT,
        timeout=60,
    )
