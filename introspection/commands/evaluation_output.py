"""Writing what `introspect evaluate` and `crossval` produce: the JSON, the plots and the table."""
from __future__ import annotations

import json
from pathlib import Path

from atomic_io import write_text


def write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=1) + "\n", mkdir=True)


def curve_panels(scored, expected: dict) -> dict:
    """``plot_loglik_curves`` input: per skill the nominal and anomalous curves and (mu, sigma)."""
    return {name: {"curves": scored.curves.get(name, []), "anomalous": scored.anomalous_curves.get(name, []),
                   "mu": mu, "sigma": sigma} for name, (mu, sigma) in expected.items()}


def write_plots(folder: Path, result: dict, panels: dict[str, dict], k: float, frame_rate_hz: float) -> list[Path]:
    """Fig. 3 per configuration (``panels[config]``), Fig. 4 with every configuration that has an
    ROC, and table.md (Table I beside the paper's rows)."""
    from introspection.plots import PAPER_TABLE_I, plot_loglik_curves, plot_roc, results_table

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for config, skills in panels.items():
        written.append(plot_loglik_curves(folder / f"loglik-{config}.png", skills, k, frame_rate_hz,
                                          title=config))
    configs = result["configs"] if "configs" in result else {"result": result}
    rocs = {c: r["anomaly"] for c, r in configs.items() if r.get("anomaly")}
    if rocs:
        written.append(plot_roc(folder / "roc.png", rocs))
    table = folder / "table.md"
    write_text(table, results_table(result, reference=PAPER_TABLE_I))
    written.append(table)
    return written
