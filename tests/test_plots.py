import numpy as np
import pytest

from introspection.datasets import Segment, Trial
from introspection.evaluation.metrics import expected_curve, roc_auc
from introspection.plots import plot_loglik_curves, plot_roc, plot_trial, results_table

PNG = b"\x89PNG\r\n\x1a\n"


def test_figures_written_as_png(tmp_path):
    rng = np.random.default_rng(0)
    curves = [np.cumsum(rng.normal(-1, 0.2, 80 + i)) for i in range(5)]
    e = expected_curve(curves)
    p1 = plot_loglik_curves(tmp_path / "f" / "fig3.png",
                            {"approach": {"curves": curves, "mu": e.mu, "sigma": e.sigma,
                                          "anomalous": [curves[0] * 2]}}, k=3, rate_hz=200)
    p2 = plot_roc(tmp_path / "roc.png", {"a": roc_auc([0, 1], [2, 3]), "b": roc_auc([0, 2], [1, 3])})
    n = 100
    tr = Trial("t", 200.0, np.arange(n) / 200, rng.normal(size=(n, 6)), np.zeros((n, 6)),
               [Segment("approach", 0, 40), Segment("align", 40, 41), Segment("insert", 41, n)],
               anomaly={"kind": "wedged", "onset_s": 0.3})
    p3 = plot_trial(tmp_path / "trial.png", tr, alarms_s=[0.35])
    for p in (p1, p2, p3):
        assert p.read_bytes()[:8] == PNG
    assert sorted(x.name for x in tmp_path.rglob("*") if x.is_file()) == ["fig3.png", "roc.png", "trial.png"]
    with pytest.raises(ValueError, match="roc"):
        plot_roc(tmp_path / "bad.png", {"a": {"roc": [1, 2, 3], "auc": 0.5}})


def test_results_table_from_crossval_json():
    res = {"configs": {
        "shdp-var2-wrench-pose": {"skills": {"approach": {"accuracy": 1.0, "decision_time_pct": 1.42, "n": 20},
                                             "insert": {"accuracy": 0.95, "decision_time_pct": 10.6, "n": 20}},
                                  "overall_accuracy": 0.975,
                                  "anomaly": {"auc": 0.9312, "roc": [], "n_nominal": 7, "n_anomalous": 10}},
        "hmm-wrench": {"skills": {"approach": {"accuracy": 0.8, "decision_time_pct": None, "n": 20}},
                       "overall_accuracy": 0.8}}}
    lines = results_table(res).strip().split("\n")
    assert lines[0].startswith("| configuration | approach acc % (decision %) | insert acc % (decision %)")
    assert lines[2] == "| shdp-var2-wrench-pose | 100.0 (1.42) | 95.0 (10.60) | 97.50 | 0.931 |"
    assert lines[3] == "| hmm-wrench | 80.0 (n/a) | n/a | 80.00 | n/a |"
    one = results_table(res["configs"]["hmm-wrench"]).strip().split("\n")
    assert len(one) == 3 and one[2].startswith("| result | 80.0")


def test_paper_reference_rows():
    from introspection.plots import PAPER_TABLE_I
    table = results_table({"configs": {}}, reference=PAPER_TABLE_I)
    row = [l for l in table.split("\n") if l.startswith("| paper: shdp-var2-wrench-pose ")][0]
    assert row == "| paper: shdp-var2-wrench-pose | 100.0 (1.42) | 100.0 (1.20) | 95.0 (10.64) | 100.0 (1.53) | 98.75 | n/a |"
