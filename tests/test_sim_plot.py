"""The comparison example writes a PNG of a simulated trial beside a HIRO trial."""
import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HIRO = Path(os.environ.get("INTROSPECTION_HIRO_DATA") or ROOT.parent / "shared" / "data" / "hiro")


@pytest.mark.skipif(not (HIRO / "success_2012").is_dir(),
                    reason=f"HIRO recordings not found at {HIRO} (set INTROSPECTION_HIRO_DATA)")
def test_plot_sim_vs_hiro_writes_a_png(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("plot_sim_vs_hiro", ROOT / "examples" / "plot_sim_vs_hiro.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "cmp.png"
    assert module.main(["--seed", "2", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.tmp*"))
    assert "peak Fz" in capsys.readouterr().out
