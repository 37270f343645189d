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


@pytest.mark.skipif(not (HIRO / "success_2012").is_dir(),
                    reason=f"HIRO recordings not found at {HIRO} (set INTROSPECTION_HIRO_DATA)")
def test_plot_sim_vs_hiro_names_the_skill_each_boundary_starts(tmp_path):
    """The dashed boundaries alone left the reader to guess which skill is which (protocol 2's
    one-frame align puts two of them on one line): the top panels name each skill at its start."""
    import matplotlib.pyplot as plt

    spec = importlib.util.spec_from_file_location("plot_sim_vs_hiro", ROOT / "examples" / "plot_sim_vs_hiro.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    before = set(plt.get_fignums())
    assert module.main(["--protocol", "2", "--seed", "0", "--out", str(tmp_path / "cmp.png")]) == 0
    (num,) = set(plt.get_fignums()) - before
    fig = plt.figure(num)
    try:
        for ax in fig.axes[:2]:   # the top row: HIRO, then the simulated trial
            names = [t.get_text() for t in ax.texts]
            assert names == ["approach", "align", "insert", "mate"]
            boundaries = [line.get_xdata()[0] for line in ax.get_lines()[3:]]
            assert [t.get_position()[0] for t in ax.texts] == boundaries
    finally:
        plt.close(fig)
