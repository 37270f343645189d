"""benchmarks/length_effect.py: the statistic-against-length figure leaves its points inside the axes."""
import importlib.util
import json
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from introspection.datasets import Segment, Trial
from introspection.datasets.trial_folder import write_trial

ROOT = Path(__file__).resolve().parents[1]


def _trials(folder: Path, names_seconds: dict) -> None:
    for name, seconds in names_seconds.items():
        n = int(seconds * 10)
        write_trial(Trial(name, 10.0, np.arange(n) / 10, np.zeros((n, 6)), np.zeros((n, 6)),
                          [Segment("approach", 0, n)]), folder / name)


def test_the_top_points_and_their_circles_stay_inside_the_log_axes(tmp_path, monkeypatch):
    """The scales were set after the points: autoscaling's margins were linear ones, so on the
    symlog axis the highest points (the flagged, circled ones) sat on the frame and an empty band
    reached below 0 though every statistic is above 1."""
    nominal = {"n1": 60.0, "n2": 90.0, "n3": 120.0}
    anomalous = {"a1": 10.0, "a2": 12.0, "a3": 18.0}
    _trials(tmp_path / "nominal", nominal)
    _trials(tmp_path / "anomalous", anomalous)
    scores = {"nominal": {"n1": 6.0, "n2": 20.0, "n3": 177.0}, "anomalous": {"a1": 1.9, "a2": 55.0, "a3": 184.0}}
    alarms = {"nominal": {"n1": False, "n2": False, "n3": True}, "anomalous": {"a1": False, "a2": False, "a3": True}}
    cv = tmp_path / "cv.json"
    cv.write_text(json.dumps({"configs": {"c": {"scores": scores, "alarms": alarms}}, "settings": {"window_s": 0.1}}))
    spec = importlib.util.spec_from_file_location("length_effect", ROOT / "benchmarks" / "length_effect.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(sys, "argv", ["length_effect.py", str(tmp_path / "out.png"), str(cv),
                                      "--nominal", str(tmp_path / "nominal"), "--anomalous", str(tmp_path / "anomalous")])
    before = set(plt.get_fignums())
    module.main()
    (num,) = set(plt.get_fignums()) - before
    fig = plt.figure(num)
    try:
        (ax,) = fig.axes
        assert ax.get_yscale() == "symlog" and ax.get_xscale() == "log"
        low, high = ax.get_ylim()
        assert low > 0   # nothing drawn below the smallest statistic's decade
        # room above the highest statistic for the whole of its circle (s=150 points squared)
        fig.canvas.draw()
        y = ax.transData.transform([[18.0, 184.0]])[0, 1]
        radius_px = np.sqrt(150) / 2 * fig.dpi / 72
        assert ax.get_window_extent().y1 - y > radius_px
    finally:
        plt.close(fig)
