"""No scipy or filterpy at run time (issue 12 §4, "a fast start"): they are test-time oracles.

Importing ``scipy.stats`` (directly, or through ``filterpy.kalman``) cost 2 to 4 s of start-up.
The import runs in a fresh interpreter, so that what this test process has loaded does not count.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

CODE = (
    "import companion.app.daemon, sys; "
    "print(' '.join(sorted(m for m in sys.modules if m.startswith(('scipy', 'filterpy')))))"
)


@pytest.mark.timeout(120)
def test_importing_the_daemon_loads_no_scipy_and_no_filterpy() -> None:
    out = subprocess.run(
        [sys.executable, "-c", CODE], capture_output=True, text=True, check=True, timeout=100
    )
    assert out.stdout.split() == [], out.stdout
