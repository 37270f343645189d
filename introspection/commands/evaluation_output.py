"""Writing what `introspect evaluate` and `crossval` produce: the JSON, the plots and the table."""
from __future__ import annotations

import json
from pathlib import Path

from atomic_io import write_text
from introspection.skills.training_skills import unmodelled_skills


def write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=1) + "\n", mkdir=True)


def skills_line(result: dict) -> str:
    """Each skill's identification accuracy and mean decision time, as table.md's cells."""
    cells = []
    for name, r in result["skills"].items():
        if r["accuracy"] is None:
            cells.append(f"{name} n/a")
            continue
        dt = r["decision_time_pct"]
        cells.append(f"{name} {100 * r['accuracy']:.1f} ({'n/a' if dt is None else f'{dt:.2f}'})")
    return "per skill, accuracy % (decision time, % of the skill): " + ", ".join(cells)


def flagged_line(alarms: dict, whose: str) -> str:
    """How many trials of each side the JSON's `alarms` flag at `whose` operating point."""
    counts = {side: f"{sum(v.values())} of {len(v)}" for side, v in alarms.items()}
    return f"flagged at {whose}: {counts['nominal']} nominal, {counts['anomalous']} anomalous trials"


def unscored_lines(unscored: dict[str, str], anomalous: set[str]) -> list[str]:
    """One line per side and reason naming the trials left out of the scores, the alarms and the AUC."""
    groups: dict[tuple[str, str], list[str]] = {}
    for name, why in sorted(unscored.items()):
        groups.setdefault(("anomalous" if name in anomalous else "nominal", why), []).append(name)
    return [f"not scored, {len(names)} {side} trial(s) ({why}): {', '.join(names)}"
            for (side, why), names in sorted(groups.items())]


def unmodelled_skills_notes(modelled, trials, whose: str = "the library") -> list[str]:
    """A note per set of skills that trials hold and `modelled` lacks (recorded recoveries aside):
    those segments are scored by nothing, so an anomaly in them goes unseen, and a trial of another
    task that shares some skill names with the library's would pass for a test of it."""
    return [f"note: {len(names)} trial(s) hold skills that {whose} has no model of, {', '.join(missing)} "
            f"(skills modelled: {', '.join(modelled)}): those segments are not scored and an anomaly in them "
            f"goes unseen ({', '.join(names[:4])}{', ...' if len(names) > 4 else ''})"
            for missing, names in unmodelled_skills(modelled, trials).items()]


def curve_panels(scored, expected: dict) -> dict:
    """``plot_loglik_curves`` input from ``expected[skill] = (ExpectedCurve, threshold)``: per skill
    the nominal and anomalous curves, mu and sigma, the threshold and each curve's frame scores."""
    from introspection.evaluation.metrics import anomaly_score_curve

    panels = {}
    for name, (exp, threshold) in expected.items():
        nominal, anomalous = scored.curves.get(name, []), scored.anomalous_curves.get(name, [])
        panels[name] = {"curves": nominal, "anomalous": anomalous, "mu": exp.mu, "sigma": exp.sigma,
                        "threshold": threshold,
                        "scores": [anomaly_score_curve(c, exp) for c in nominal],
                        "anomalous_scores": [anomaly_score_curve(c, exp) for c in anomalous]}
    return panels


def operating_point(alarms: dict) -> list[float] | None:
    """[false, true positive rate] of the trials the JSON's `alarms` flag, for the ROC."""
    nominal, anomalous = alarms.get("nominal", {}), alarms.get("anomalous", {})
    if not nominal or not anomalous:
        return None
    return [sum(nominal.values()) / len(nominal), sum(anomalous.values()) / len(anomalous)]


def curves_title(config: str, scored, whose: str = "") -> str:
    """Fig. 3's title: the configuration and which trials its curves are, so that one fold's
    (crossval's `whose`) are not read as every trial's."""
    return (f"{config}: {whose}{len(scored.nominal_scores)} nominal, {len(scored.anomalous_scores)} "
            "anomalous trials")


def write_plots(folder: Path, result: dict, panels: dict[str, dict], frame_rate_hz: float,
                titles: dict[str, str] | None = None) -> list[Path]:
    """Fig. 3 per configuration (``panels[config]``, from `curve_panels`; titled ``titles[config]``,
    else the configuration), Fig. 4 with every configuration that has an ROC, and table.md
    (Table I, beside the paper's rows where the skills are the paper's)."""
    from introspection.plots import PAPER_TABLE_I, plot_loglik_curves, plot_roc, results_table

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for config, skills in panels.items():
        title = (titles or {}).get(config, config)
        written.append(plot_loglik_curves(folder / f"loglik-{config}.png", skills, frame_rate_hz, title=title))
    configs = result["configs"] if "configs" in result else {"result": result}
    rocs = {c: {**r["anomaly"], "operating_point": operating_point(r.get("alarms", {}))}
            for c, r in configs.items() if r.get("anomaly")}
    if rocs:
        written.append(plot_roc(folder / "roc.png", rocs))
    table = folder / "table.md"
    # the paper's rows are of the snap assembly's skills: beside other skills they compare nothing
    ours = {skill for r in configs.values() for skill in r.get("skills", {})}
    paper = {skill for row in PAPER_TABLE_I.values() for skill in row["skills"]}
    write_text(table, results_table(result, reference=PAPER_TABLE_I if ours <= paper else None))
    written.append(table)
    return written
