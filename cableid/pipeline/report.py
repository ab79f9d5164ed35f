"""Batch and run reports: Markdown, HTML, JSON and PNG.

Layout of a batch output directory::

    out/
      report.md  report.html  batch.json      # the batch: table of every run, gates, plots
      plots/anchor_error.png  plots/validation.png
      runs/<run>/report.md  report.html       # one run: anchors before/after, std, friction,
      runs/<run>/{convergence,residuals,workspace,validation}.png, calibrated.toml, log.mcap
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import orjson

from cableid.errors import PipelineError
from cableid.io.files import atomic_output
from cableid.pipeline.results import BatchResult, RunResult
from cableid.pipeline.spec import slugify
from cableid.plotting import pipeline as plots

PLOT_TITLES = {
    "workspace": "Workspace: anchors before/after and paths",
    "convergence": "Convergence of the estimates",
    "residuals": "Identification residuals",
    "validation": "Closed-loop validation (nominal vs calibrated model)",
}

# (column title, metric, format) of the batch table
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("anchor err nominal [m]", "anchor_error_nominal", ".3g"),
    ("anchor err calibrated [m]", "anchor_error_calibrated", ".3g"),
    ("anchor std max [m]", "anchor_std_max", ".2g"),
    ("offset err [m]", "length_offset_error", ".2g"),
    ("kinematic RMS [m]", "residual_rms.kinematic", ".3g"),
    ("force RMS [N]", "residual_rms.force", ".3g"),
    ("residual RMS", "residual_rms", ".3g"),
    ("friction err max", "friction_error_max", ".3g"),
    ("e_l nominal [m]", "nominal.max_error_last_5s", ".3g"),
    ("e_l calibrated [m]", "calibrated.max_error_last_5s", ".3g"),
    ("L2 nominal", "nominal.l2_error", ".4g"),
    ("L2 calibrated", "calibrated.l2_error", ".4g"),
)


def _fmt(value: Any, spec: str = ".4g") -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return format(value, spec)
    return str(value)


def _columns(runs: Sequence[RunResult], gated: Sequence[str] = ()) -> list[tuple[str, str, str]]:
    """The standard columns that at least one run has, then the other gated metrics."""
    cols = [c for c in COLUMNS if any(c[1] in r.metrics for r in runs)]
    known = {c[1] for c in cols}
    for m in dict.fromkeys(gated):
        if m not in known and any(m in r.metrics for r in runs):
            cols.append((m, m, ".4g"))
            known.add(m)
    return cols


def _gate_cell(batch: BatchResult, run: str) -> str:
    failed = [g.gate for g in batch.gates if g.run == run and not g.passed]
    return "pass" if not failed else "FAIL: " + ", ".join(failed)


def batch_table(batch: BatchResult) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the batch table (one row per run), as text cells."""
    cols = _columns(batch.runs, [g.gate_metric for g in batch.gates if g.gate_metric])
    header = ["run", "status", *[c[0] for c in cols], "gates"]
    rows = []
    for r in batch.runs:
        status = "ok" if r.ok else f"error in {r.failed_step}"
        rows.append([r.name, status, *[_fmt(r.metrics.get(m), f) for _, m, f in cols],
                     _gate_cell(batch, r.name)])
    return header, rows


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    def esc(s: str) -> str:
        return s.replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(esc(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _vec(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, list):
        return "(" + ", ".join(_fmt(float(x), ".5g") for x in v) + ")"
    return _fmt(float(v), ".5g")


def _run_details(r: RunResult) -> list[tuple[str, list[str], list[list[str]]]]:
    """Detail tables of one run: (title, header, rows)."""
    out = []
    ident = r.info.get("identification")
    if ident:
        header = ["cable", "anchor nominal", "anchor calibrated", "anchor std"]
        has_truth = "anchors_truth" in ident
        if has_truth:
            header.append("anchor truth")
        header += ["offset calibrated", "offset std"]
        if has_truth:
            header.append("offset truth")
        rows = []
        for k, name in enumerate(ident["cables"]):
            row = [name, _vec(ident["anchors_nominal"][k]), _vec(ident["anchors_calibrated"][k]),
                   _vec(ident["anchor_std"][k])]
            if has_truth:
                row.append(_vec(ident["anchors_truth"][k]))
            row += [_vec(ident["length_offsets_calibrated"][k]),
                    _vec(ident["length_offset_std"][k])]
            if has_truth:
                row.append(_vec(ident["length_offsets_truth"][k]))
            rows.append(row)
        out.append(("Anchors and length offsets [m]", header, rows))
        fric = ident.get("friction_calibrated")
        if fric:
            keys = list(next(iter(fric.values())).keys())
            truth = ident.get("friction_truth", {})
            rows = []
            for name, vals in fric.items():
                rows.append([name, "calibrated", *[_fmt(vals[k], ".4g") for k in keys]])
                if name in truth:
                    rows.append([name, "truth", *[_fmt(truth[name][k], ".4g") for k in keys]])
            out.append(("Friction (stribeck) [N, N s/m]", ["cable", "", *keys], rows))
    val = r.info.get("validation")
    if val:
        sums = val["summaries"]
        keys = [k for k, v in sums.get("nominal", {}).items()
                if isinstance(v, int | float) and not isinstance(v, bool)
                and k not in ("duration", "dt")]
        rows = [[k, _fmt(sums["nominal"].get(k)), _fmt(sums["calibrated"].get(k)),
                 _fmt(r.metrics.get(f"ratio.{k}"), ".3g")] for k in keys]
        out.append((f"Validation: {val['controller']} controller, estimator "
                    f"{val['estimator']}, {val['duration_s']:g} s on the truth plant",
                    ["metric", "nominal model", "calibrated model", "ratio"], rows))
    return out


def _rel(path: str, base: Path, out: Path) -> str:
    """``path`` (relative to the batch dir ``out``) made relative to the directory ``base``."""
    target = (out / path).resolve()
    try:
        return target.relative_to(base.resolve()).as_posix()
    except ValueError:
        import os

        return Path(os.path.relpath(target, base.resolve())).as_posix()


def run_markdown(r: RunResult, batch: BatchResult, base: Path) -> str:
    """Markdown section of one run; image links relative to the directory ``base``."""
    lines = [f"## {r.name}", ""]
    if not r.ok:
        lines += [f"**Failed** in step `{r.failed_step}`: {r.error}", ""]
    lines.append(f"seed {r.seed}; " + ", ".join(
        f"{k} {v:.2f} s" for k, v in r.elapsed.items()))
    lines.append("")
    gates = [g for g in batch.gates if g.run == r.name and g.gate != "completed"]
    if gates:
        lines += ["Gates:", ""]
        lines += [f"- {'✅' if g.status == 'pass' else ('–' if g.status == 'n/a' else '❌')} "
                  f"`{g.gate}`: {g.condition}, value {_fmt(g.value, '.4g')}" for g in gates]
        lines.append("")
    for title, header, rows in _run_details(r):
        lines += [f"### {title}", "", _md_table(header, rows), ""]
    statement = (r.info.get("validation") or {}).get("statement")
    if statement:
        lines += [f"Confidence over the calibration's uncertainty: {statement}", ""]
    for kind, title in PLOT_TITLES.items():
        if kind in r.artifacts:
            lines += [f"![{title}]({_rel(r.artifacts[kind], base, _out(batch))})", ""]
    files = [k for k in r.artifacts if k not in PLOT_TITLES]
    if files:
        lines += ["Files: " + ", ".join(
            f"[{k}]({_rel(r.artifacts[k], base, _out(batch))})" for k in files), ""]
    warnings = r.info.get("warnings")
    if warnings:
        lines += ["Warnings: " + "; ".join(map(str, warnings)), ""]
    return "\n".join(lines)


def batch_markdown(batch: BatchResult, plots: dict[str, Path]) -> str:
    """The batch report (Markdown)."""
    n_ok = sum(1 for r in batch.runs if r.ok)
    verdict = "PASSED" if batch.passed else "FAILED"
    lines = [f"# cableid batch `{batch.name}`: {verdict}", "",
             f"{len(batch.runs)} runs ({n_ok} completed), executor `{batch.executor}`, "
             f"{batch.elapsed:.1f} s; pipeline `{batch.pipeline.name}`.", ""]
    if batch.failures:
        lines += ["## Failures", ""] + [f"- {g.message}" for g in batch.failures] + [""]
    header, rows = batch_table(batch)
    lines += ["## Runs", "", _md_table(header, rows), ""]
    if any(h.startswith(("e_l", "anchor err")) for h in header):
        lines += ["Anchor errors: largest anchor distance to the truth robot; e_l: largest "
                  "position error in the last 5 s of the closed-loop validation; L2: the "
                  "contract's `l2_error` of that run.", ""]
    for kind, path in plots.items():
        lines += [f"![{kind}]({path.relative_to(_out(batch)).as_posix()})", ""]
    for r in batch.runs:
        lines += [run_markdown(r, batch, _out(batch)), ""]
    return "\n".join(lines)


_CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
td:first-child,th:first-child{text-align:left}
.fail{color:#b00;font-weight:bold}.pass{color:#070}img{max-width:100%}"""


def _html_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    def cell(c: str) -> str:
        cls = ' class="fail"' if c.startswith(("FAIL", "error")) else (
            ' class="pass"' if c == "pass" else "")
        return f"<td{cls}>{html.escape(c)}</td>"

    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(cell(c) for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def batch_html(batch: BatchResult, plots: dict[str, Path]) -> str:
    """The batch report (self-contained HTML page, images linked relative to it)."""
    e = html.escape
    verdict = "PASSED" if batch.passed else "FAILED"
    cls = "pass" if batch.passed else "fail"
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>cableid batch "
             f"{e(batch.name)}</title><style>{_CSS}</style></head><body>",
             f"<h1>cableid batch <code>{e(batch.name)}</code>: "
             f"<span class='{cls}'>{verdict}</span></h1>",
             f"<p>{len(batch.runs)} runs, executor <code>{e(batch.executor)}</code>, "
             f"{batch.elapsed:.1f} s.</p>"]
    if batch.failures:
        parts.append("<h2>Failures</h2><ul>" + "".join(
            f"<li class='fail'>{e(g.message)}</li>" for g in batch.failures) + "</ul>")
    header, rows = batch_table(batch)
    parts += ["<h2>Runs</h2>", _html_table(header, rows)]
    for kind, path in plots.items():
        parts.append(f"<img alt='{e(kind)}' src='{e(path.relative_to(_out(batch)).as_posix())}'>")
    for r in batch.runs:
        parts += _run_html(r, batch, _out(batch))
    parts.append("</body></html>")
    return "\n".join(parts)


def _run_html(r: RunResult, batch: BatchResult, base: Path) -> list[str]:
    e = html.escape
    parts = [f"<h2 id='{e(r.name)}'>{e(r.name)}</h2>"]
    if not r.ok:
        parts.append(f"<p class='fail'>Failed in step {e(str(r.failed_step))}: "
                     f"{e(str(r.error))}</p>")
    gates = [g for g in batch.gates if g.run == r.name and g.gate != "completed"]
    if gates:
        parts.append(_html_table(["gate", "condition", "value", "status"],
                                 [[g.gate, g.condition, _fmt(g.value, ".4g"),
                                   "pass" if g.status == "pass" else
                                   ("n/a" if g.status == "n/a" else "FAIL")] for g in gates]))
    for title, h, rws in _run_details(r):
        parts += [f"<h3>{e(title)}</h3>", _html_table(h, rws)]
    for kind, title in PLOT_TITLES.items():
        if kind in r.artifacts:
            src = _rel(r.artifacts[kind], base, _out(batch))
            parts.append(f"<figure><img alt='{e(title)}' src='{e(src)}'>"
                         f"<figcaption>{e(title)}</figcaption></figure>")
    return parts


def run_html(r: RunResult, batch: BatchResult, base: Path) -> str:
    """The report of one run (HTML page; images relative to the directory ``base``)."""
    return "\n".join([f"<!doctype html><html><head><meta charset='utf-8'><title>cableid run "
                      f"{html.escape(r.name)}</title><style>{_CSS}</style></head><body>",
                      *_run_html(r, batch, base), "</body></html>"])


PlotMap = Callable[[Callable[..., Any], Sequence[dict[str, Any]]], list[Any]]
"""``plot_map(fn, kwargs)`` -> ``[fn(**kw) for kw in kwargs]``, possibly on worker processes."""


def batch_plots(batch: BatchResult, plot_map: PlotMap | None = None) -> dict[str, Path]:
    """Batch-level PNGs: anchor error and validation error, nominal vs calibrated, per run.

    ``plot_map`` draws them (for example in parallel on the batch's workers, which have
    matplotlib loaded already); if it fails they are drawn here.
    """
    out = _out(batch)
    kinds: list[str] = []
    jobs: list[dict[str, Any]] = []
    pairs = (
        ("anchor_error", "anchor_error_nominal", "anchor_error_calibrated",
         "largest anchor error [m]", "Anchor error before and after calibration"),
        ("validation", "nominal.max_error_last_5s", "calibrated.max_error_last_5s",
         "max error, last 5 s [m]", "Closed-loop error with the nominal vs calibrated model"),
    )
    for kind, before, after, ylabel, title in pairs:
        runs = [r for r in batch.runs if before in r.metrics and after in r.metrics]
        if not runs:
            continue
        kinds.append(kind)
        jobs.append({"path": out / "plots" / f"{kind}.png",
                     "runs": [r.name for r in runs],
                     "before": [max(r.metrics[before], 1e-9) for r in runs],
                     "after": [max(r.metrics[after], 1e-9) for r in runs],
                     "ylabel": ylabel, "title": title})
    paths: list[Any] | None = None
    if plot_map is not None and jobs:
        try:
            paths = plot_map(plots.batch_plot, jobs)
        except Exception:  # noqa: BLE001 - e.g. the workers are gone: draw them here
            paths = None
    if paths is None:
        paths = [plots.batch_plot(**job) for job in jobs]
    return {kind: Path(path) for kind, path in zip(kinds, paths, strict=True)}


def _write_text(path: Path, text: str) -> Path:
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def write_reports(batch: BatchResult, *, html_report: bool = True,
                  plots: bool = True, plot_map: PlotMap | None = None) -> dict[str, Path]:
    """Write the batch's reports into ``batch.out``.

    ``plot_map`` draws the batch plots (see :func:`batch_plots`).

    Returns
    -------
    dict of str to Path
        ``json``, ``markdown``, ``html`` and the batch plots, keyed by kind.
    """
    out = _out(batch)
    out.mkdir(parents=True, exist_ok=True)
    pngs = batch_plots(batch, plot_map) if plots else {}
    written: dict[str, Path] = {f"plot_{k}": v for k, v in pngs.items()}
    for r in batch.runs:
        run_dir = out / "runs" / slugify(r.name)
        if run_dir.is_dir():
            _write_text(run_dir / "report.md", run_markdown(r, batch, run_dir))
            if html_report:
                _write_text(run_dir / "report.html", run_html(r, batch, run_dir))
    written["markdown"] = _write_text(out / "report.md", batch_markdown(batch, pngs))
    if html_report:
        written["html"] = _write_text(out / "report.html", batch_html(batch, pngs))
    written["json"] = out / "batch.json"
    data = batch.to_dict()
    data["reports"] = {k: v.relative_to(out).as_posix() for k, v in written.items()}
    with atomic_output(out / "batch.json") as tmp:
        tmp.write_bytes(orjson.dumps(data, option=orjson.OPT_INDENT_2
                                     | orjson.OPT_SERIALIZE_NUMPY))
    return written


def _out(batch: BatchResult) -> Path:
    if batch.out is None:
        raise PipelineError(f"batch {batch.name!r} has no output directory to write reports to")
    return batch.out


__all__ = ["batch_html", "batch_markdown", "batch_table", "run_html", "run_markdown",
           "write_reports"]
