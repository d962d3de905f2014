"""The real-firmware tier: opt-in (`pytest -m real_sitl -p no:xdist`), skipped without firmware.

``ARDUPLANE_SITL``: the `arduplane` binary of an ArduPilot build (``./waf configure --board
sitl && ./waf plane``); ``PX4_SITL_DIR``: a PX4 ``build/px4_sitl_default`` directory
(``make px4_sitl_default``). See docs/real_sitl.md.
"""

from __future__ import annotations

import pytest

from tests.real_sitl.firmware import arduplane_binary, px4_dir


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if "real_sitl" not in str(item.path):
            continue
        item.add_marker(pytest.mark.real_sitl)
        if "arduplane" in item.path.name:
            binary = arduplane_binary()
            if binary is None:
                item.add_marker(pytest.mark.skip(reason="ARDUPLANE_SITL is not set"))
            elif not binary.is_file():
                item.add_marker(pytest.mark.skip(reason=f"ARDUPLANE_SITL={binary}: no such file"))
        if "px4" in item.path.name:
            build = px4_dir()
            if build is None:
                item.add_marker(pytest.mark.skip(reason="PX4_SITL_DIR is not set"))
            elif not (build / "bin" / "px4").is_file():
                item.add_marker(pytest.mark.skip(reason=f"PX4_SITL_DIR={build}: no bin/px4"))
