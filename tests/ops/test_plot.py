"""companion plot on a synthetic log dir: a real PNG, clear refusals, the no-matplotlib path."""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.app import plot


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_plot_writes_a_png_with_both_panels(synthetic_logdir: Path, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "sub" / "run.png"
    assert plot.main([str(synthetic_logdir), "--out", str(out), "--title", "synthetic"]) == 0
    w, h = _png_size(out)
    assert w > h > 400  # two panels side by side
    # Not a blank canvas: many distinct colours (tracks, circles, state bands).
    import matplotlib.image as mpimg

    img = mpimg.imread(out)
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50


def test_default_output_and_steps_only(synthetic_logdir: Path) -> None:
    pytest.importorskip("matplotlib")
    (synthetic_logdir / "truth.csv").unlink()
    assert plot.main([str(synthetic_logdir)]) == 0
    assert _png_size(synthetic_logdir / "plot.png")[0] > 0


def test_state_segments() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    got = plot._segments(t, ["A", "A", "B", "B", "A"])
    assert got == [("A", 0.0, 2.0), ("B", 2.0, 4.0), ("A", 4.0, 4.0)]


def test_bad_log_dir_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    missing = tmp_path / "no-such-run"
    assert plot.main([str(missing)]) == 1
    assert "no-such-run" in (err := capsys.readouterr().err) and "does not exist" in err
    assert plot.main([str(tmp_path)]) == 1
    assert "has no steps.csv" in capsys.readouterr().err
    (tmp_path / "steps.csv").write_text("t_s,state\n")
    assert plot.main([str(tmp_path)]) == 1
    assert "has no rows" in capsys.readouterr().err


def test_without_matplotlib_it_says_how_to_install(
    synthetic_logdir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    assert plot.main([str(synthetic_logdir)]) == 2
    assert "pip install 'companion[plot]'" in capsys.readouterr().err
    assert not (synthetic_logdir / "plot.png").exists()
