"""The reproduction as one static HTML page: Table I beside the paper's, the statistics,
the learning curves, the saliency strips and GIFs, and each run's config.

    python -m vacm_analysis report --results results/table1 --out report/
        [--runs results/runs] [--saliency results/saliency]

The page and its pictures are copied into ``--out`` (``index.html`` and ``figures/``), so
the folder opens anywhere, offline: no server, no font or script from the network. The
only script is inline: once the page has loaded it marks each picture with whether it
loaded (``data-loaded``), for the test that opens the page in a headless browser. Every
number in the tables carries its unrounded value in ``data-value``.
"""

from __future__ import annotations

import html
import json
import shutil
import tomllib
from datetime import UTC, datetime
from pathlib import Path

from vacm_analysis.table1 import MODEL_NAMES, MODELS, SCENARIO_NAMES, SCENARIOS, notes

# The paper's Table I (mean +- std over 10 seeds), as docs/design.md transcribes it. VACM's base
# std is printed as 0.14 in the paper, which cannot be right for a mean of 0.980 between
# stds of 0.004-0.006; it is shown as printed.
PAPER_TABLE1 = {
    "sac": {
        "base": (0.989, 0.005),
        "object_change": (0.780, 0.124),
        "env_dynamics": (0.698, 0.126),
    },
    "vision": {
        "base": (0.988, 0.004),
        "object_change": (0.817, 0.149),
        "env_dynamics": (0.843, 0.082),
    },
    "cognition": {
        "base": (0.981, 0.006),
        "object_change": (0.898, 0.141),
        "env_dynamics": (0.794, 0.128),
    },
    "vacm": {
        "base": (0.980, 0.14),
        "object_change": (0.855, 0.112),
        "env_dynamics": (0.851, 0.045),
    },
}

STYLE = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #f3f3f3; }
td.paper { color: #666; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.9em; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
.note { color: #555; font-size: 0.9em; }
"""

# Marks every picture once the page (and so every picture) has loaded.
SCRIPT = """
window.addEventListener('load', function () {
  var images = document.querySelectorAll('img');
  var loaded = 0;
  images.forEach(function (image) {
    var ok = image.complete && image.naturalWidth > 0;
    image.setAttribute('data-loaded', ok ? '1' : '0');
    if (ok) { loaded += 1; }
  });
  document.body.setAttribute('data-images', images.length + ' ' + loaded);
});
"""


def _number(value: float | str | None, digits: int = 3) -> str:
    """A table cell: the rounded number shown, the exact one in data-value (n/a for NaN and
    for the JSON's null)."""
    value = float("nan") if value is None else float(value)
    if value != value:  # NaN
        return '<td data-value="nan">n/a</td>'
    return f'<td data-value="{value!r}">{value:.{digits}f}</td>'


def _read_table(results: Path) -> dict:
    """``table1.json``, as the table1 step wrote it (:func:`vacm_analysis.table1.summary`)."""
    path = results / "table1.json"
    if not path.is_file():
        raise ValueError(f"{results} has no table1.json (run `vacm reproduce` first)")
    return json.loads(path.read_text())


def _rows(table: dict) -> list[dict]:
    """The table's rows, scenario by scenario, as ``table1.csv`` orders them (null as NaN)."""
    return [
        {"model": model, "scenario": scenario}
        | {key: float("nan") if value is None else value for key, value in numbers.items()}
        for scenario in SCENARIOS
        for model, entry in table["models"].items()
        if (numbers := entry["scenarios"].get(scenario)) is not None
    ]


def _table_one(rows: list[dict]) -> str:
    by = {(r["model"], r["scenario"]): r for r in rows}
    models = [m for m in MODELS if any((m, s) in by for s in SCENARIOS)]
    head = "".join(f"<th colspan=2>{SCENARIO_NAMES[s]}</th>" for s in SCENARIOS)
    sub = "".join("<th>ours</th><th>paper</th>" for _ in SCENARIOS)
    lines = [
        '<table id="table1"><thead>',
        f"<tr><th rowspan=2>model</th><th rowspan=2>seeds</th>{head}</tr><tr>{sub}</tr>",
        "</thead><tbody>",
    ]
    for model in models:
        seeds = max(int(by[(model, s)]["seeds"]) for s in SCENARIOS if (model, s) in by)
        cells = []
        for scenario in SCENARIOS:
            row = by.get((model, scenario))
            if row is None:
                cells.append("<td>-</td>")
            else:
                mean, std = float(row["mean"]), float(row["std"])
                spread = "" if std != std else f" &plusmn; {std:.3f}"
                cells.append(
                    f'<td data-model="{model}" data-scenario="{scenario}" '
                    f'data-value="{mean!r}">{mean:.3f}{spread}</td>'
                )
            paper = PAPER_TABLE1[model].get(scenario)
            cells.append(
                '<td class="paper">-</td>'  # a column the paper does not have
                if paper is None
                else f'<td class="paper">{paper[0]:.3f} &plusmn; {paper[1]:.3f}</td>'
            )
        lines.append(f"<tr><td>{MODEL_NAMES[model]}</td><td>{seeds}</td>{''.join(cells)}</tr>")
    lines.append("</tbody></table>")
    return "\n".join(lines)


def _interval(low: float, high: float, digits: int) -> str:
    """A table cell "[low, high]", or n/a where the interval was not computed (NaN)."""
    low, high = float(low), float(high)
    if low != low:  # NaN
        return "<td>n/a</td>"
    return f"<td>[{low:.{digits}f}, {high:.{digits}f}]</td>"


def _statistics(rows: list[dict]) -> str:
    lines = [
        '<table id="statistics"><thead><tr><th>model</th><th>scenario</th><th>IQM</th>'
        "<th>95% CI</th><th>P(VACM &gt; model)</th><th>95% CI</th>"
        "<th>Welch p (VACM vs model)</th></tr></thead><tbody>"
    ]
    for row in rows:
        lines.append(
            f"<tr><td>{MODEL_NAMES.get(row['model'], row['model'])}</td>"
            f"<td>{SCENARIO_NAMES.get(row['scenario'], row['scenario'])}</td>"
            + _number(row["iqm"])
            + _interval(row["iqm_ci_low"], row["iqm_ci_high"], 3)
            + _number(row["p_vacm_better"], 2)
            + _interval(row["p_vacm_better_ci_low"], row["p_vacm_better_ci_high"], 2)
            + _number(row["welch_p_vacm"], 3)
            + "</tr>"
        )
    lines.append("</tbody></table>")
    return "\n".join(lines)


def _paired(pairs: list[dict]) -> str:
    """``table1.json``'s paired comparisons (:mod:`vacm_analysis.paired`), one row each."""
    lines = [
        '<table id="paired"><thead><tr><th>measure</th><th>scenario</th><th>pair</th>'
        "<th>n</th><th>median difference</th><th>p</th><th>Holm p</th>"
        "<th>smallest Holm p</th><th>Welch p</th></tr></thead><tbody>"
    ]
    for row in pairs:
        smallest = f"{row['min_p_holm']:.3f}"
        if not row["can_be_significant"]:
            smallest += " (cannot reach 0.05)"
        pair = (
            f"{MODEL_NAMES.get(row['first'], row['first'])} &minus; "
            f"{MODEL_NAMES.get(row['second'], row['second'])}"
        )
        lines.append(
            f"<tr><td>{html.escape(row['measure'])}</td>"
            f"<td>{SCENARIO_NAMES.get(row['scenario'], row['scenario'])}</td>"
            f"<td>{pair}</td><td>{row['nonzero']}</td>"
            + _number(row["median_difference"], 3)
            + _number(row["p"], 3)
            + _number(row["p_holm"], 3)
            + f"<td>{smallest}</td>"
            + _number(row["welch_p"], 3)
            + "</tr>"
        )
    lines.append("</tbody></table>")
    return "\n".join(lines)


def _figure(source: Path, figures: Path, caption: str) -> str:
    figures.mkdir(parents=True, exist_ok=True)
    target = figures / source.name
    shutil.copyfile(source, target)
    return (
        f'<figure><img src="figures/{html.escape(target.name)}" alt="{html.escape(caption)}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _saliency(folder: Path, figures: Path) -> list[str]:
    parts = []
    for data_path in sorted(folder.glob("*.json")):
        data = json.loads(data_path.read_text())
        shows = {"spatial_attention": "attention mask", "perturbation": "perturbation"}
        rows = ", ".join(
            f"{run['model']} ({shows.get(run['kind'], run['kind'])})"
            for run in data.get("runs", [])
        )
        what = (
            f"{data.get('scenario', '?')} scene, episode seed {data.get('episode_seed', '?')}: "
            f"rows top to bottom {rows}; steps {data.get('strip_steps', [])}"
        )
        for suffix, kind in ((".png", "strip"), (".gif", "whole episode")):
            picture = data_path.with_suffix(suffix)
            if picture.is_file():
                parts.append(_figure(picture, figures, f"Saliency, {kind}: {what}"))
    return parts


# Figs. 4 and 6's claims, which the measured masses stand beside.
SALIENCY_CLAIMS = {
    "sac": "the marker",
    "vision": "the object (valve)",
    "cognition": "the operation points (fingertips)",
    "vacm": "object and operation points together",
}


def _saliency_parts(parts_json: Path, figures: Path) -> list[str]:
    """The measured saliency (``vacm_analysis saliency-parts``): per scenario a table of
    each model's mass on each part [95% CI over runs], the part's area beside it."""
    data = json.loads(parts_json.read_text())
    cells = data["cells"]
    body = [
        "<h2>Saliency measured: each model's map on each part of the scene</h2>",
        "<p class='note'>The share of a step's map (upsampled as drawn, less its minimum, "
        "normalised to sum 1) on each part the env names, mean over runs with a 95% "
        "bootstrap CI over runs (none below 2 runs); <em>area</em> is the part's share of "
        "the pixels, what a map blind to the image would give. The paper's claims (figs. 4, "
        "6): " + "; ".join(f"{m} looks at {c}" for m, c in SALIENCY_CLAIMS.items()) + ".</p>",
    ]
    scenarios = list(dict.fromkeys(c["scenario"] for c in cells))
    models = list(dict.fromkeys(c["model"] for c in cells))
    for scenario in scenarios:
        here = [c for c in cells if c["scenario"] == scenario]
        runs = {c["model"]: (c["runs"], c["episodes"]) for c in here}
        head = "".join(
            f"<th>{html.escape(m)} ({runs[m][0]} runs, {runs[m][1]} episodes)</th>"
            for m in models
            if m in runs
        )
        lines = [
            f"<h3>{html.escape(SCENARIO_NAMES.get(scenario, scenario))}</h3>",
            f'<table class="parts"><thead><tr><th>part</th><th>area</th>{head}</tr></thead><tbody>',
        ]
        for part in data["parts"]:
            row = {c["model"]: c for c in here if c["part"] == part}
            if not row or max(c["area"] for c in row.values()) == 0:
                continue  # a part no frame showed
            area = next(iter(row.values()))["area"]
            tds = []
            for model in models:
                if model not in row:
                    continue
                cell = row[model]
                low, high = cell["mass_ci_low"], cell["mass_ci_high"]
                interval = "" if low is None else f" [{low:.2f}, {high:.2f}]"
                tds.append(
                    f'<td data-part="{html.escape(part)}" data-of="{html.escape(model)}" '
                    f'data-scenario="{html.escape(scenario)}" data-value="{cell["mass"]:.4f}">'
                    f"{cell['mass']:.3f}{interval}</td>"
                )
            lines.append(f"<tr><td>{html.escape(part)}</td><td>{area:.3f}</td>{''.join(tds)}</tr>")
        lines.append("</tbody></table>")
        body.append("\n".join(lines))
    chart = parts_json.with_suffix(".png")
    if chart.is_file():
        body.append(_figure(chart, figures, "Saliency mass per part, by scenario and model"))
    return body


def _runs(runs: Path) -> str:
    lines = [
        '<table id="runs"><thead><tr><th>run</th><th>model</th><th>seed</th>'
        "<th>env steps</th>"
        + "".join(f"<th>{SCENARIO_NAMES[s]}</th>" for s in SCENARIOS)
        + "</tr></thead><tbody>"
    ]
    configs = []
    for run in sorted(p for p in runs.iterdir() if (p / "config.toml").is_file()):
        config_text = (run / "config.toml").read_text()
        config = tomllib.loads(config_text)
        summary_path, evaluation_path = run / "summary.json", run / "eval" / "best.json"
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
        scenarios = (
            json.loads(evaluation_path.read_text())["scenarios"]
            if evaluation_path.is_file()
            else {}
        )
        cells = "".join(
            _number(scenarios[s]["success_mean"]) if s in scenarios else "<td>-</td>"
            for s in SCENARIOS
        )
        lines.append(
            f"<tr><td>{html.escape(run.name)}</td><td>{config['model']['kind']}</td>"
            f"<td>{config['run']['seed']}</td><td>{summary.get('env_steps', '-')}</td>{cells}</tr>"
        )
        configs.append(
            f"<details><summary>{html.escape(run.name)}: config.toml</summary>"
            f"<pre>{html.escape(config_text)}</pre></details>"
        )
    lines.append("</tbody></table>")
    return "\n".join(lines + configs)


def report(
    results: Path, out: Path, runs: Path | None = None, saliency: Path | None = None
) -> Path:
    """Writes ``out/index.html`` and ``out/figures/``; returns the page's path."""
    table = _read_table(results)
    rows = _rows(table)
    figures = out / "figures"
    if figures.exists():
        shutil.rmtree(figures)
    # What the table rests on: seeds, episodes, steps, versions, and whether configs agree.
    footer = " ".join(notes(table))
    body = [
        "<h1>VACM: the paper's Table I, reproduced</h1>",
        f'<p class="note">Generated {datetime.now(UTC):%Y-%m-%d %H:%M} UTC from '
        f"{html.escape(str(results))}. {html.escape(footer)}</p>",
        "<h2>Table I: success rate (eqs. 6-8), mean &plusmn; std over seeds</h2>",
        "<p class='note'>Ours on held-out evaluation seeds (<code>vacm eval</code>, the kept "
        "<code>best/</code> policy), beside the paper's numbers (10 seeds each; VACM's base "
        "std as printed).</p>",
        _table_one(rows),
        "<h2>Statistics for few seeds</h2>",
        "<p class='note'>Interquartile mean with a 95% stratified-bootstrap interval, the "
        "probability that VACM improves on each model (Agarwal et al. 2021, rliable; n/a "
        "where a model has fewer than 5 seeds), and Welch's t-test of VACM against each "
        "model, as the paper reports.</p>",
        _statistics(rows),
    ]
    if table.get("paired"):
        body += [
            "<h2>Paired comparisons over seeds</h2>",
            "<p class='note'>Every pair of models on the seeds both have: the exact two-sided "
            "Wilcoxon signed-rank test of the per-seed differences (first minus second), "
            "Holm-corrected over a scenario's pairs, on the success and on the drop from base "
            "(base minus the changed scenario). With n nonzero differences the test's "
            "smallest p is 2 / 2^n: the column beside Holm's p says what the seeds allow.</p>",
            _paired(table["paired"]),
        ]
    for name, caption in (
        ("table1.png", "Table I by scenario"),
        (
            "curves.png",
            "Learning curves: deterministic base-scene success, mean and range over seeds",
        ),
    ):
        if (results / name).is_file():
            body.append(_figure(results / name, figures, caption))
    if saliency is not None and saliency.is_dir():
        parts = _saliency(saliency, figures)
        if parts:
            body.append("<h2>Saliency (figs. 4 and 6)</h2>")
            body.append(
                "<p class='note'>Warm is focus. SAC and the Cognition Model: perturbation "
                "saliency (Greydanus et al. 2018); the Vision Model and VACM: their own spatial "
                "attention mask. A row's maps share one colour scale, its episode's range (strips"
                " drawn before 2026-12-19 normalised each frame to its own); bars under a "
                "memory model's frames: its contextual attention over the 20-step window, "
                "oldest left.</p>"
            )
            body.extend(parts)
        parts_json = saliency / "parts" / "parts.json"
        if parts_json.is_file():
            body.extend(_saliency_parts(parts_json, figures))
    if runs is not None and runs.is_dir():
        body += ["<h2>Runs</h2>", _runs(runs)]
    page = (
        "<!doctype html>\n<html lang=en><head><meta charset=utf-8>"
        "<title>VACM: Table I reproduced</title>"
        f"<style>{STYLE}</style></head>\n<body>\n"
        + "\n".join(body)
        + f"\n<script>{SCRIPT}</script>\n</body></html>\n"
    )
    out.mkdir(parents=True, exist_ok=True)
    index = out / "index.html"
    index.write_text(page)
    print(f"wrote {index}")
    return index


def add_parser(commands) -> None:
    parser = commands.add_parser("report", help="Table I, figures and runs as one HTML page")
    parser.add_argument("--results", type=Path, default=Path("results/table1"))
    parser.add_argument("--runs", type=Path, default=Path("results/runs"))
    parser.add_argument("--saliency", type=Path, default=Path("results/saliency"))
    parser.add_argument("--out", type=Path, default=Path("report"))
    parser.set_defaults(
        handler=lambda args: report(args.results, args.out, args.runs, args.saliency)
    )
