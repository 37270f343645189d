import matplotlib
import matplotlib.colors
import matplotlib.image
import matplotlib.pyplot
import numpy as np
import pytest

from introspection.datasets import Segment, Trial
from introspection.evaluation.metrics import expected_curve, roc_auc
from introspection.plots import (ONSET_COLOUR, SKILL_COLOURS, plot_loglik_curves, plot_roc, plot_trial,
                                 results_table)

PNG = b"\x89PNG\r\n\x1a\n"
K = 3


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions draw, kept open (the module closes each after saving)."""
    from introspection import plots
    kept, close = [], plots.plt.close
    monkeypatch.setattr(plots.plt, "close", kept.append)
    yield kept
    for fig in kept:
        close(fig)


def _x_extent(patch):
    """A band's (start, end) on the x axis, whether axvspan drew it as a Rectangle (matplotlib 3.9
    and later) or a Polygon (3.8)."""
    x = patch.get_patch_transform().transform(patch.get_path().vertices)[:, 0]
    return x.min(), x.max()


def _lines(ax):
    return [(np.asarray(l.get_xdata(), float), np.asarray(l.get_ydata(), float)) for l in ax.get_lines()]


def test_loglik_panels_draw_every_curve_the_expected_curve_and_its_threshold(tmp_path, figures):
    rng = np.random.default_rng(0)
    curves = [np.cumsum(rng.normal(-1, 0.2, 80 + i)) for i in range(5)]
    e = expected_curve(curves)
    panels = {"approach": {"curves": curves, "mu": e.mu, "sigma": e.sigma, "anomalous": [curves[0] * 2],
                           "threshold": K},
              "insert": {"curves": curves[:2], "mu": e.mu[:60], "sigma": e.sigma[:60], "threshold": 400.0}}
    path = plot_loglik_curves(tmp_path / "f" / "fig3.png", panels, rate_hz=200)
    assert path.read_bytes()[:8] == PNG
    (fig,) = figures
    assert [ax.get_title() for ax in fig.axes] == ["approach", "insert"]
    assert fig.axes[0].get_ylabel() == "cumulative log-likelihood (nats)"
    for ax, (name, d) in zip(fig.axes, panels.items()):
        lines = _lines(ax)
        drawn = d["curves"] + d.get("anomalous", [])
        assert len(lines) == len(drawn) + 2  # the curves, mu(t) and the threshold
        for (x, y), c in zip(lines, drawn):
            np.testing.assert_array_equal(y, c)
            np.testing.assert_allclose(x, np.arange(len(c)) / 200)  # seconds in the skill
        np.testing.assert_array_equal(lines[-2][1], d["mu"])
        np.testing.assert_allclose(lines[-1][1], d["mu"] - d["threshold"] * d["sigma"])
    assert matplotlib.colors.to_hex(fig.axes[0].get_lines()[5].get_color()) == matplotlib.colors.to_hex("tab:red")
    # the axes follow the curves, not a threshold far below them, and the legend says where it is
    low = min(c.min() for c in curves[:2])
    assert fig.axes[1].get_ylim()[0] > low - 0.1 * (max(c.max() for c in curves[:2]) - low)
    assert "mu - 400 sigma (below the panel)" in [t.get_text() for t in fig.axes[1].get_legend().get_texts()]


def test_the_expected_curve_is_drawn_as_far_as_the_curves_it_is_compared_with(tmp_path, figures):
    """A training skill four times longer than the held-out ones shown: the panel spans theirs."""
    mu, sigma = -np.arange(400, dtype=float), np.ones(400)
    curves = [mu[:100] + d for d in (-1.0, 1.0)]
    plot_loglik_curves(tmp_path / "fig3.png", {"mate": {"curves": curves, "mu": mu, "sigma": sigma,
                                                        "threshold": 3.0}}, rate_hz=100)
    (fig,) = figures
    (ax,) = fig.axes
    np.testing.assert_array_equal(_lines(ax)[-2][1], mu[:100])
    assert ax.get_xlim()[1] < 1.1 and ax.get_ylim()[0] > -120


def test_loglik_legend_says_when_the_threshold_line_leaves_the_panel_part_way(tmp_path, figures):
    """A calibrated threshold's line starts among the curves (sigma is small early in a skill) and
    falls below the panel later: the legend says so, as it does for a line below it throughout."""
    n = 100
    mu, sigma = -np.arange(n, dtype=float), np.linspace(1e-3, 1.0, n)
    curves = [mu + d for d in (-1.0, 0.0, 1.0)]
    panels = {"align": {"curves": curves, "mu": mu, "sigma": sigma, "threshold": 100.0},
              "mate": {"curves": curves, "mu": mu, "sigma": sigma, "threshold": 0.5}}
    plot_loglik_curves(tmp_path / "fig3.png", panels)
    (fig,) = figures
    legends = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes]
    assert "mu - 100 sigma (partly below the panel)" in legends[0]
    assert "mu - 0.5 sigma" in legends[1]


def test_loglik_panels_with_frame_scores_draw_them_against_the_threshold(tmp_path, figures):
    rng = np.random.default_rng(1)
    curves = [np.cumsum(rng.normal(-1, 0.2, 50)) for _ in range(3)]
    e = expected_curve(curves)
    scores = [(e.mu[:50] - c) / e.sigma[:50] for c in curves]
    panels = {"mate": {"curves": curves, "mu": e.mu, "sigma": e.sigma, "threshold": 12.5, "scores": scores,
                       "anomalous_scores": [scores[0] + 30]}}
    plot_loglik_curves(tmp_path / "fig3.png", panels)
    (fig,) = figures
    top, bottom = fig.axes
    lines = _lines(bottom)
    assert len(lines) == 5  # three nominal, one anomalous, the threshold
    for (_, y), z in zip(lines, scores + [scores[0] + 30]):
        np.testing.assert_array_equal(y, z)
    assert set(lines[-1][1]) == {12.5} and bottom.get_yscale() == "symlog"
    # the threshold line sits clear of the panel's top edge (and of the legend in its corner), not on it
    _, height = bottom.transAxes.inverted().transform(bottom.transData.transform((0, 12.5)))
    assert height < 0.8


def test_loglik_panels_tick_labels_stay_clear_of_the_neighbouring_panel(tmp_path, figures):
    # log-likelihoods of a long mate run to six digits: the panel's tick labels must not be
    # printed over the panel to its left
    rng = np.random.default_rng(2)
    panels = {}
    for name, scale in (("insert", 1.0), ("mate", 2000.0)):
        curves = [scale * np.cumsum(rng.normal(-1, 0.2, 80)) - 140000 * (scale > 1) for _ in range(3)]
        e = expected_curve(curves)
        panels[name] = {"curves": curves, "mu": e.mu, "sigma": e.sigma, "threshold": K,
                        "scores": [(e.mu - c) / e.sigma for c in curves]}
    plot_loglik_curves(tmp_path / "fig3.png", panels, rate_hz=50)
    (fig,) = figures
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    left_top, right_top, left_bottom, right_bottom = fig.axes[0], fig.axes[1], fig.axes[2], fig.axes[3]
    for left, right in ((left_top, right_top), (left_bottom, right_bottom)):
        edge = left.get_window_extent(renderer).x1
        labels = [t for t in right.get_yticklabels() if t.get_text() and t.get_visible()]
        assert labels
        assert min(t.get_window_extent(renderer).x0 for t in labels) >= edge, right.get_title()


def test_roc_plot_draws_each_configurations_points_and_names_its_auc(tmp_path, figures):
    rocs = {"a": roc_auc([0, 1], [2, 3]), "b": roc_auc([0, 2], [1, 3])}
    plot_roc(tmp_path / "roc.png", rocs)
    (ax,) = figures[0].axes
    lines = _lines(ax)
    assert len(lines) == 3  # two configurations and the chance diagonal
    for (x, y), d in zip(lines, rocs.values()):
        np.testing.assert_array_equal(np.c_[x, y], np.asarray(d["roc"], float))
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        f"a (AUC {rocs['a']['auc']:.3f})", f"b (AUC {rocs['b']['auc']:.3f})"]
    with pytest.raises(ValueError, match="roc"):
        plot_roc(tmp_path / "bad.png", {"a": {"roc": [1, 2, 3], "auc": 0.5}})



def test_roc_curves_that_share_a_stretch_stay_visible_under_each_other(tmp_path, figures):
    # with a few trials two configurations' steps often coincide (HIRO 2016: 7 nominal, 9
    # anomalous): the curve drawn first must still show where the next one runs over it
    same = roc_auc([0, 1], [2, 3])
    plot_roc(tmp_path / "roc.png", {"a": same, "b": dict(same)})
    (fig,) = figures
    fig.canvas.draw()
    (ax,) = fig.axes
    legend = ax.get_legend().get_window_extent(fig.canvas.get_renderer())
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255.0
    up = rgb.shape[0] - np.arange(rgb.shape[0])[:, None]   # pixel rows counted from the bottom
    across = np.arange(rgb.shape[1])[None, :]
    in_legend = (across >= legend.x0) & (across <= legend.x1) & (up >= legend.y0) & (up <= legend.y1)
    first = np.asarray(matplotlib.colors.to_rgb(ax.get_lines()[0].get_color()))
    shown = (np.abs(rgb - first).max(axis=-1) < 0.1) & ~in_legend
    assert shown.sum() > 100, shown.sum()

def test_the_roc_marks_where_the_library_operates(tmp_path, figures):
    # the curve sweeps every threshold; the reader also needs the one the library alarms at
    from introspection.commands.evaluation_output import write_plots
    result = {"configs": {"c": {"skills": {}, "overall_accuracy": 1.0, "anomaly": roc_auc([0, 1, 2, 5], [3, 4, 6]),
                                "alarms": {"nominal": {"n0": False, "n1": False, "n2": False, "n3": True},
                                           "anomalous": {"a0": False, "a1": True, "a2": True}}}}}
    write_plots(tmp_path, result, {}, 50.0)
    (ax,) = figures[0].axes
    (x, y), = [(x, y) for (x, y), line in zip(_lines(ax), ax.get_lines()) if line.get_marker() == "o"]
    np.testing.assert_allclose([x[0], y[0]], [0.25, 2 / 3])
    assert "flagged at its threshold: FPR 0.25, TPR 0.67" in [t.get_text() for t in ax.get_legend().get_texts()]


def _trial():
    rng = np.random.default_rng(0)
    n = 100
    return Trial("t", 200.0, np.arange(n) / 200, rng.normal(size=(n, 6)), np.zeros((n, 6)),
                 [Segment("approach", 0, 40), Segment("align", 40, 40), Segment("insert", 40, n)],
                 anomaly={"kind": "wedged", "onset_s": 0.3})


def test_trial_plot_draws_the_wrench_skill_bands_onset_and_alarms(tmp_path, figures):
    tr = _trial()
    plot_trial(tmp_path / "trial.png", tr, alarms_s=[0.35, 0.4])
    axf, axm = figures[0].axes
    for ax, cols in ((axf, range(3)), (axm, range(3, 6))):
        lines = _lines(ax)
        for (x, y), j in zip(lines, cols):
            np.testing.assert_array_equal(x, tr.t)
            np.testing.assert_array_equal(y, tr.wrench[:, j])
        # then the onset (red) and the two alarms (black, dashed), vertical at their times
        assert [x[0] for x, _ in lines[3:]] == [0.3, 0.35, 0.4]
        assert [l.get_linestyle() for l in ax.get_lines()[4:]] == ["--", "--"]
        # one band per non-empty skill: approach 0 .. 0.2 s, insert 0.2 .. 0.495 s
        bands = sorted(_x_extent(p) for p in ax.patches)
        np.testing.assert_allclose(bands, [(0.0, 0.2), (0.2, 0.495)])
    assert [t.get_text() for t in axf.texts] == ["approach", "insert"]


def test_trial_plot_gives_a_recovery_its_own_colour_and_the_axes_their_units(tmp_path, figures):
    """A recovery's band is grey wherever it comes in the trial (it took the colour cycle's next
    colour: red like the onset line after an insert, orange like the align after an approach), and
    a name of no known skill takes none of the skills' colours nor the onset's red."""
    rng = np.random.default_rng(0)
    n = 100
    plots = []
    for skills in ([Segment("approach", 0, 20), Segment("align", 20, 40), Segment("insert", 40, 60),
                    Segment("recovering", 60, 80), Segment("mate", 80, n)],
                   [Segment("approach", 0, 60), Segment("recovering", 60, n)],
                   [Segment("approach", 0, 20), Segment("align", 20, 40), Segment("insert", 40, 60),
                    Segment("regrasp", 60, n)]):
        tr = Trial("t", 200.0, np.arange(n) / 200, rng.normal(size=(n, 6)), np.zeros((n, 6)), skills,
                   anomaly={"kind": "wedged", "onset_s": 0.25})
        plot_trial(tmp_path / f"trial{len(plots)}.png", tr, alarms_s=[0.3])
        plots.append(tr)
    for fig, tr in zip(figures, plots):
        axf, axm = fig.axes
        assert (axf.get_ylabel(), axm.get_ylabel(), axm.get_xlabel()) == ("force (N)", "torque (N m)", "time (s)")
        bands = {tr.skills[i].name: matplotlib.colors.to_hex(p.get_facecolor(), keep_alpha=False)
                 for i, p in enumerate(axf.patches)}
        others = {matplotlib.colors.to_hex(c) for c in ("tab:blue", "tab:orange", "tab:green", "tab:purple",
                                                          "tab:red")}
        for name, colour in bands.items():
            if name == "recovering":
                assert colour == matplotlib.colors.to_hex("tab:gray")
            if name not in ("approach", "align", "insert", "mate"):
                assert colour not in others, name
        assert len(set(bands.values())) == len(bands)


def test_a_trial_on_another_clock_is_drawn_from_its_first_sample(tmp_path):
    """A logger's own clock (1000 s at the first sample): the onset and the alarms, in seconds from
    the first sample, fall where they do for the same trial timed from 0."""
    tr = _trial()
    later = Trial(**{**tr.__dict__, "t": tr.t + 1000.0})
    drawn = [matplotlib.image.imread(plot_trial(tmp_path / f"{i}.png", x, alarms_s=[0.3]))
             for i, x in enumerate((tr, later))]
    assert np.array_equal(*drawn)


def test_the_written_trial_image_shows_the_red_onset_line(tmp_path):
    """Pixel statistics of the saved file: the anomaly onset is the only tab:red in the figure."""
    tr = _trial()
    with_onset = matplotlib.image.imread(plot_trial(tmp_path / "a.png", tr))
    without = matplotlib.image.imread(plot_trial(tmp_path / "b.png", Trial(**{**tr.__dict__, "anomaly": None})))
    red = np.array(matplotlib.colors.to_rgb("tab:red"))

    def red_pixels(img):
        return int((np.abs(img[..., :3] - red).max(axis=2) < 0.03).sum())

    assert with_onset.shape[2] in (3, 4) and with_onset.shape[0] > 300
    assert red_pixels(without) == 0
    assert red_pixels(with_onset) > 2 * with_onset.shape[0] * 0.5  # two axes' worth of a vertical line
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.png", "b.png"]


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


def test_results_table_keeps_the_task_order_when_our_rows_lack_a_skill():
    # HIRO 2016 has no align (its one-sample aligns are dropped): the paper's align column goes
    # where the task has it, not after the mate
    from introspection.plots import PAPER_TABLE_I
    ours = {"skills": {s: {"accuracy": 1.0, "decision_time_pct": 1.0, "n": 5} for s in ("approach", "insert", "mate")},
            "overall_accuracy": 1.0}
    head = results_table({"configs": {"shdp-var2-wrench": ours}}, reference=PAPER_TABLE_I).split("\n")[0]
    assert [c.split(" acc")[0] for c in head.strip("| ").split(" | ")[1:5]] == ["approach", "align", "insert", "mate"]
    assert results_table({"configs": {"x": ours}}).split("\n")[2] == "| x | 100.0 (1.00) | 100.0 (1.00) | 100.0 (1.00) | 100.00 | n/a |"


def test_paper_reference_rows():
    from introspection.plots import PAPER_TABLE_I
    table = results_table({"configs": {}}, reference=PAPER_TABLE_I)
    row = [l for l in table.split("\n") if l.startswith("| paper: shdp-var2-wrench-pose ")][0]
    assert row == "| paper: shdp-var2-wrench-pose | 100.0 (1.42) | 100.0 (1.20) | 95.0 (10.64) | 100.0 (1.53) | 98.75 | n/a |"


@pytest.mark.parametrize("slope", [1.0, -1.0])
def test_loglik_legends_leave_the_curves_visible(tmp_path, figures, slope):
    # rising curves (the simulated world's +15 to +80 nats a frame) pass through the lower left,
    # falling ones (HIRO's) through the upper left: no fixed corner suits both
    rng = np.random.default_rng(4)
    curves = [np.cumsum(rng.normal(slope, 0.1, 200)) for _ in range(4)]
    e = expected_curve(curves)
    panels = {"mate": {"curves": curves, "mu": e.mu, "sigma": e.sigma, "threshold": K,
                       "scores": [(e.mu - c) / e.sigma for c in curves]}}
    plot_loglik_curves(tmp_path / "fig3.png", panels)
    (fig,) = figures
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        box = ax.get_legend().get_window_extent(renderer)
        points = np.vstack([ax.transData.transform(np.column_stack(xy)) for xy in _lines(ax)])
        covered = np.mean((points[:, 0] > box.x0) & (points[:, 0] < box.x1)
                          & (points[:, 1] > box.y0) & (points[:, 1] < box.y1))
        assert covered < 0.02, (slope, ax.get_ylabel(), covered)


def test_trial_plot_legends_stand_beside_the_axes_not_over_the_wrench(tmp_path, figures):
    """Inside the axes a legend in a corner hid the peaks of the contact forces (the mate's, at
    the end of every trial): each legend is drawn right of its axes, clear of the data."""
    plot_trial(tmp_path / "trial.png", _trial(), alarms_s=[0.35])
    (fig,) = figures
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        legend = ax.get_legend()
        assert legend is not None
        assert legend.get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1
    labels = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes]
    assert labels == [["fx", "fy", "fz", "anomaly: wedged", "alarm"], ["mx", "my", "mz"]]


def test_trial_plot_draws_the_wrench_in_colours_no_skill_band_or_onset_takes(tmp_path, figures):
    plot_trial(tmp_path / "trial.png", _trial())
    (fig,) = figures
    taken = {matplotlib.colors.to_hex(c) for c in (*SKILL_COLOURS.values(), ONSET_COLOUR)}
    for ax in fig.axes:
        wrench = [line for line in ax.get_lines() if line.get_label() in ("fx", "fy", "fz", "mx", "my", "mz")]
        assert len(wrench) == 3
        colours = {matplotlib.colors.to_hex(line.get_color()) for line in wrench}
        assert len(colours) == 3 and not colours & taken


def test_the_frame_score_axis_ends_near_the_lowest_score_not_a_decade_below(tmp_path, figures):
    """Scores from about -1 to a few hundred (an anomalous approach on HIRO 2016): the symlog axis
    took autoscaling's linear margin, 5 % of the span, which reached -11, a decade of empty axis."""
    x = np.linspace(0, 1, 100)
    curves = [np.cumsum(np.full(100, -1.0)) + 0.1 * i for i in range(3)]
    e = expected_curve(curves)
    panels = {"approach": {"curves": curves, "mu": e.mu, "sigma": e.sigma, "threshold": 50.0,
                           "scores": [-1.3 + 0.1 * np.sin(9 * x)], "anomalous_scores": [200.0 * x]}}
    plot_loglik_curves(tmp_path / "fig3.png", panels)
    (fig,) = figures
    bottom = fig.axes[1]
    assert bottom.get_yscale() == "symlog"
    assert -3.0 < bottom.get_ylim()[0] < -1.4
