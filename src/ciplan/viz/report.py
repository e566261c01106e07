"""One self-contained HTML report of a plan: stage and verifier tables, figures, 3D viewer.

The page has no external references: figures are inline SVG images (``data:`` URIs) and the
viewer carries plotly.js inline, so the file can be mailed around and opened offline.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import math
from pathlib import Path

from ciplan import __version__
from ciplan._atomic import write_text_atomic

# stage statistics: (column title, accepted keys in order of preference)
STAGE_COLUMNS = (
    ("stage", ("name", "stage")),
    ("status", ("status", "return_status", "solver_status")),
    ("iterations", ("iterations", "iter_count", "iter", "n_iterations")),
    ("wall time [s]", ("wall_time", "wall_time_s", "time_s", "seconds")),
    ("objective", ("objective", "cost", "f")),
    ("worst violation", ("worst_violation", "max_violation", "constraint_violation",
                         "violation", "inf_pr")),
)
# per-constraint-group details, shown in a second, narrower table when present
STAGE_DETAILS = ("violations", "costs")

_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 1.5em auto;
       max-width: 1250px; color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; margin-top: 1.6em;
     border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.pass { color: #11772d; font-weight: bold; } .fail { color: #b00020; font-weight: bold; }
.muted { color: #666; } pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; }
figure { margin: 1em 0; } figure img { max-width: 100%; height: auto; }
figcaption { color: #444; font-size: 0.9em; }
"""


def _format(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)) and len(value) <= 6:
        return ", ".join(_format(v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{k}: {_format(v)}" for k, v in value.items())
    return str(value)


def _cell(value, numeric: bool | None = None) -> str:
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool) \
        if numeric is None else numeric
    cls = ' class="num"' if numeric else ""
    return f"<td{cls}>{html.escape(_format(value))}</td>"


def _table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(f"<tr>{''.join(row)}</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _stage_value(stage: dict, keys: tuple[str, ...]):
    value = next((stage[key] for key in keys if key in stage), None)
    if value is None and keys is STAGE_COLUMNS[3][1]:
        parts = [stage[key] for key in ("build_time", "solve_time")
                 if isinstance(stage.get(key), (int, float))]
        value = float(sum(parts)) if parts else None  # build + solve when no total is stored
    if keys is STAGE_COLUMNS[5][1] and isinstance(stage.get("violations"), dict):
        worst = _worst_violation(stage["violations"])
        if worst is not None:
            value = f"{_format(value if value is not None else worst[1])} ({worst[0]}" + (
                f", {worst[2]})" if worst[2] else ")")
    return value


def _worst_violation(violations: dict):
    """(group, value, where) of the largest violation in a {group: {value, where}} dict."""
    best = None
    for group, entry in violations.items():
        value = entry.get("value") if isinstance(entry, dict) else entry
        if isinstance(value, (int, float)) and (best is None or value > best[1]):
            where = entry.get("where", "") if isinstance(entry, dict) else ""
            best = (str(group), float(value), str(where))
    return best


def _details(value) -> str:
    """A nested dict as 'key: value' lines ({value, where} entries as 'value (where)')."""
    if not isinstance(value, dict):
        return html.escape(_format(value))
    lines = []
    for key, item in value.items():
        if isinstance(item, dict) and "value" in item:
            text = _format(item.get("value")) + (f" ({item['where']})" if item.get("where") else "")
        else:
            text = _format(item)
        lines.append(f"{html.escape(str(key))}: {html.escape(text)}")
    return "<br>".join(lines)


def stages_table(stages: list) -> str:
    """HTML table of per-stage statistics; missing keys show as '—', extra keys get columns.

    Nested per-group statistics (``violations``, ``costs``) go to a second table.
    """
    stages = [stage for stage in (stages or []) if isinstance(stage, dict)]
    if not stages:
        return '<p class="muted">The plan records no stage statistics.</p>'
    used = set(STAGE_DETAILS)
    for _, keys in STAGE_COLUMNS:
        used.update(keys)
    extra = []
    for stage in stages:
        for key in stage:
            if key not in used and key not in extra and not isinstance(stage[key], dict):
                extra.append(key)
    header = [title for title, _ in STAGE_COLUMNS] + extra
    rows, detail_rows = [], []
    for index, stage in enumerate(stages):
        name = _stage_value(stage, STAGE_COLUMNS[0][1]) or f"stage {index + 1}"
        row = [_cell(name)] + [_cell(_stage_value(stage, keys)) for _, keys in STAGE_COLUMNS[1:]]
        row += [_cell(stage.get(key)) for key in extra]
        rows.append(row)
        nested = {key: value for key, value in stage.items()
                  if isinstance(value, dict) and key not in ("name", "stage")}
        if nested:
            detail_rows.append([_cell(name)] + [
                f"<td>{_details(nested.get(key, {}))}</td>" for key in STAGE_DETAILS] + [
                "<td>" + "<br>".join(f"<b>{html.escape(k)}</b>: {_details(v)}"
                                     for k, v in nested.items() if k not in STAGE_DETAILS)
                + "</td>"])
    out = _table(header, rows)
    if detail_rows:
        columns = ["stage", "constraint violations (value, where)", "objective terms", "other"]
        if all(row[-1] == "<td></td>" for row in detail_rows):
            columns, detail_rows = columns[:-1], [row[:-1] for row in detail_rows]
        out += "<h3>Per-stage details</h3>" + _table(columns, detail_rows)
    return out


def attempts_section(plan) -> str:
    """Every attempt of the retry policy: verdict and failed checks, then the stages of each
    attempt that did not make the plan (the plan's own stages are the table above)."""
    attempts = [a for a in (getattr(plan, "attempts", None) or []) if isinstance(a, dict)]
    if len(attempts) < 2:
        return ""
    rows = []
    for record in attempts:
        failed = "; ".join(f"{c.get('name')} {_format(c.get('value'))} {c.get('unit', '')} at "
                           f"{c.get('where', '')}" for c in record.get("failed_checks") or [])
        status = str(record.get("status"))
        verdict = "pass" if status == "verified" else "fail"
        rows.append([_cell(int(record.get("attempt", 0)) + 1), _cell(record.get("start")),
                     _cell(record.get("seed")),
                     f'<td class="{verdict}">{html.escape(status)}</td>',
                     _cell(failed.strip("; ") or "—"), _cell(record.get("wall_time"), True)])
    parts = ["<h2>Attempts</h2>", '<p class="muted">The retry policy planned again after a '
             "failed verification (docs/plan-format.md, <code>attempts</code>).</p>",
             _table(["attempt", "start", "seed", "status", "failed checks", "wall time [s]"],
                    rows)]
    for record in attempts[:-1]:
        parts.append(f"<h3>Stages of attempt {int(record.get('attempt', 0)) + 1}</h3>"
                     + stages_table(record.get("stages")))
    return "".join(parts)


def _verification_section(plan) -> tuple[str, str]:
    """(summary HTML, checks HTML) of the verifier's report: the plan's own (the planner
    verified it) or, for a plan without one, a fresh verification; a failure to run is shown,
    not raised."""
    try:
        from ciplan.verify import verify

        report = plan.verification or verify(plan).to_dict()
    except Exception as error:  # the report must still be written for a broken plan
        message = f"the verifier could not run on this plan: {type(error).__name__}: {error}"
        return (f'<span class="fail">{html.escape(message)}</span>', "")
    passed = bool(report.get("passed"))
    summary = html.escape(str(report.get("summary", "PASS" if passed else "FAIL")))
    summary_html = f'<span class="{"pass" if passed else "fail"}">{summary}</span>'
    rows = []
    for check in report.get("checks", []):
        ok = bool(check.get("passed"))
        rows.append([
            _cell(check.get("name")), _cell(check.get("value"), True),
            _cell(check.get("tolerance"), True), _cell(check.get("unit")),
            f'<td class="{"pass" if ok else "fail"}">{"pass" if ok else "FAIL"}</td>',
            _cell(check.get("where")),
        ])
    parts = [_table(["check", "worst", "tolerance", "unit", "result", "where"], rows)]
    gait = report.get("gait") or {}
    if gait.get("diagram"):
        parts.append("<h3>Gait (contact from forces)</h3>"
                     f"<pre>{html.escape(str(gait['diagram']))}</pre>")
    if gait.get("diagram_from_modes"):
        parts.append("<h3>Gait (contact modes)</h3>"
                     f"<pre>{html.escape(str(gait['diagram_from_modes']))}</pre>")
    info = {k: v for k, v in (report.get("info") or {}).items() if not isinstance(v, (dict, list))}
    if info:
        parts.append("<h3>Informative values (not judged)</h3>" + _table(
            ["quantity", "value"], [[_cell(k), _cell(v, False)] for k, v in info.items()]))
    return summary_html, "".join(parts)


def _svg_data_uri(figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="svg")
    return "data:image/svg+xml;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _figures_section(plan) -> str:
    from ciplan.viz.figures import FIGURES

    parts = []
    for name, draw in FIGURES.items():
        try:
            figure = draw(plan)
        except Exception as error:  # one broken figure should not cost the whole report
            parts.append(f'<p class="fail">figure {html.escape(name)} could not be drawn: '
                         f"{html.escape(f'{type(error).__name__}: {error}')}</p>")
            continue
        caption = (draw.__doc__ or name).strip().splitlines()[0]
        parts.append(f'<figure id="figure-{name}"><img alt="{html.escape(name)}" '
                     f'src="{_svg_data_uri(figure)}"><figcaption>{html.escape(caption)}'
                     "</figcaption></figure>")
    return "".join(parts)


def _overview(plan) -> str:
    robot = plan.robot or {}
    goal = plan.goal or {}
    rows = [
        ("robot", robot.get("name", "—")),
        ("mass [kg]", robot.get("mass")),
        ("friction coefficient μ", robot.get("mu")),
        ("status", plan.status),
        ("intervals N", plan.n_intervals),
        ("horizon [s]", float(plan.t[-1] - plan.t[0])),
        ("integrator", plan.integrator),
        ("terrain", plan.terrain),
        ("goal", {k: goal.get(k) for k in ("x", "y", "yaw", "position_tolerance",
                                          "yaw_tolerance") if k in goal} or None),
        ("discovery solution stored", bool(plan.discovery)),
        ("software version", plan.software_version),
    ]
    body = "".join(f"<tr><th>{html.escape(k)}</th>{_cell(v, False)}</tr>" for k, v in rows)
    return f"<table><tbody>{body}</tbody></table>"


def report_html(plan, title: str | None = None) -> str:
    """The full report page as a string."""
    from ciplan.viz.viewer import viewer_html_fragment

    title = title or f"ciplan plan report — {(plan.robot or {}).get('name', 'robot')}"
    summary, checks = _verification_section(plan)
    created = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title><style>{_CSS}</style></head>
<body>
<h1>{html.escape(title)}</h1>
<p class="muted">written {html.escape(created)} by ciplan {html.escape(__version__)}</p>
<p>Verifier: {summary}</p>
<h2>Plan</h2>{_overview(plan)}
<h2>Stages</h2>{stages_table(plan.stages)}
{attempts_section(plan)}
<h2>Verification</h2>{checks}
<h2>3D view</h2>
<p class="muted">Drag to rotate, scroll to zoom; ▶ Play animates, the slider picks a time.
Red lines are contact forces. The line under the title says how the robot is drawn.</p>
{viewer_html_fragment(plan)}
<h2>Figures</h2>{_figures_section(plan)}
</body></html>
"""


def write_report(plan, path: str | Path, title: str | None = None) -> Path:
    """Write the self-contained HTML report to ``path`` (atomically); returns the path."""
    path = Path(path)
    write_text_atomic(path, report_html(plan, title))
    return path
