"""The explorer's views of one history: pure functions of a
:class:`~fullfe.muscle.history.History` (and what to overlay) that return plotly figures as plain
dicts, the r_s table beside the paper's reading, the trust badge and the CSV text.

A figure dict (``{"data": [...], "layout": {...}}``) is what ``dcc.Graph`` takes; building it
by hand skips plotly's validation, which would cost more than the drawing.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence

import numpy as np
from dash import html

from analysis.findings.claims import LOW_A0
from analysis.findings.correlations import after_start, spearman
from fullfe.muscle.history import COLUMNS, ROI_NAMES, History
from fullfe.muscle.profiles import Profile

QUANTITY_LABELS = {"p": "p (N/cm²)", "e1": "ε1 (-)", "gmax": "γmax (-)", "evol": "εvol (-)"}
"""The RoI quantities a user can plot, with their axis labels."""
ROI_COLOURS = dict(zip(ROI_NAMES, ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"),
                       strict=True))
OVERLAYS = {"current": {}, "pinned": {"dash": "dash", "width": 1.5},
            "fe": {"dash": "dot", "width": 2.5}}
"""Line styles: the current history solid, a pinned one dashed, the FE's dotted."""
BASE_LAYOUT = {"margin": {"l": 60, "r": 20, "t": 40, "b": 45}, "template": "plotly_white",
               "legend": {"orientation": "h", "y": -0.18}, "uirevision": "keep"}


def _values(x) -> list:
    """A JSON-ready list (NaN and inf as None: a gap in the curve)."""
    a = np.asarray(x, dtype=float)
    return [float(v) if np.isfinite(v) else None for v in a]


def _line(x, y, name: str, kind: str, colour: str, **extra) -> dict:
    return {"type": "scatter", "mode": "lines", "x": _values(x), "y": _values(y),
            "name": name, "line": {"color": colour, **OVERLAYS[kind]}, "meta": kind, **extra}


def _overlays(pinned: Mapping | None, fe: Mapping | None) -> tuple[list, str]:
    """The overlay layers ``(kind, columns)`` and a title note naming them."""
    layers = [(k, d["columns"]) for k, d in (("pinned", pinned), ("fe", fe)) if d]
    note = [f"{'dashed: pinned' if k == 'pinned' else 'dotted: FE'} {d['name']}"
            for k, d in (("pinned", pinned), ("fe", fe)) if d]
    return layers, ("<br><sup>" + " · ".join(note) + "</sup>") if note else ""


def time_figure(h: History, name: str, pinned: Mapping | None = None,
                fe: Mapping | None = None) -> dict:
    """Activation (top) and force (bottom) against time; ``pinned`` and ``fe`` overlays are
    ``{"name": ..., "columns": {column: values}}`` (see :func:`history_data`)."""
    overlays, note = _overlays(pinned, fe)
    data = []
    for kind, cols in [("current", h), *overlays]:
        tag = "" if kind == "current" else f", {'FE' if kind == 'fe' else 'pinned'}"
        data.append(_line(cols["t"], cols["activation"], "activation" + tag, kind, "#555",
                          yaxis="y2", showlegend=False))
        data.append(_line(cols["t"], cols["force"], "force" + tag, kind, "#000"))
    layout = {**BASE_LAYOUT, "title": {"text": f"{name}: activation and force" + note},
              "xaxis": {"title": {"text": "time t (s)"}},
              "yaxis": {"title": {"text": "force (N)"}, "domain": [0.0, 0.6],
                        "rangemode": "tozero"},
              "yaxis2": {"title": {"text": "activation a"}, "domain": [0.68, 1.0],
                         "range": [0, 1.05]}, "height": 420, "showlegend": bool(overlays)}
    return {"data": data, "layout": layout}


def roi_figure(h: History, name: str, quantity: str, rois: Sequence[str],
               pinned: Mapping | None = None, fe: Mapping | None = None) -> dict:
    """``quantity`` at the chosen RoIs against time, with the same overlays."""
    if quantity not in QUANTITY_LABELS:
        raise ValueError(f"quantity must be one of {', '.join(QUANTITY_LABELS)}, got "
                         f"{quantity!r}")
    overlays, note = _overlays(pinned, fe)
    data = []
    for kind, cols in [("current", h), *overlays]:
        for r in (r for r in ROI_NAMES if r in rois):
            tag = "" if kind == "current" else f", {'FE' if kind == 'fe' else 'pinned'}"
            data.append(_line(cols["t"], cols[f"{r}_{quantity}"], r + tag, kind,
                              ROI_COLOURS[r], legendgroup=r, showlegend=kind == "current"))
    title = f"{name}: {QUANTITY_LABELS[quantity]} at the RoIs" + note
    layout = {**BASE_LAYOUT, "title": {"text": title},
              "xaxis": {"title": {"text": "time t (s)"}},
              "yaxis": {"title": {"text": QUANTITY_LABELS[quantity]}}, "height": 380}
    return {"data": data, "layout": layout}


def loop_figure(length: Mapping | None, h: History | None, name: str) -> dict:
    """The work loop: force against the complex's length (``length``: ``length.csv``'s
    columns, None for an isometric contraction, where the length does not move and the
    figure says so)."""
    layout = {**BASE_LAYOUT, "height": 360,
              "xaxis": {"title": {"text": "muscle-tendon length L (cm)"}},
              "yaxis": {"title": {"text": "force (N)"}}}
    if length is None or h is None:
        return {"data": [], "layout": {**layout, "height": 120, "title": {
            "text": "work loop: isometric, the length does not move (type a length history "
                    "under Contraction)"}}}
    L, F = np.asarray(length["mtc_length"]), np.asarray(h.force)
    work = float(np.sum(0.5 * (F[1:] + F[:-1]) * -np.diff(L)))  # N cm, done by the muscle
    data = [_line(L, F, "force", "current", "#000"),
            {"type": "scatter", "mode": "markers", "x": _values(L[:1]), "y": _values(F[:1]),
             "name": "start", "marker": {"color": "#198754", "size": 9}}]
    return {"data": data, "layout": {**layout, "title": {
        "text": f"{name}: work loop (net work done by the muscle {10 * work:+.3g} mJ)"}}}


def fe_badge(length_name: str, took_s: float | None = None, why: str | None = None
             ) -> html.Div:
    """The badge of an FE answer to a length history, or of one still running (``took_s``
    None): ``why`` the reduced answer was not trusted (None: there is no reduced model of
    length histories)."""
    if took_s is None:
        head, colour = "the FE is running", "#6c757d"
        line = "the curves appear when it is done (progress below the Verify button)"
    else:
        head, colour = "FE answer", "#0d6efd"
        line = f"the full model, {took_s:.1f} s"
    reason = (f"contraction {length_name}: no reduced model of length histories (pennate rom "
              f"train --lengths)" if why is None else
              f"contraction {length_name}: the reduced answer is not trusted ({why})")
    return html.Div([html.Span(head, className="badge", style={"background": colour}),
                     html.Div(reason, className="badge-line"),
                     html.Div(line, className="badge-line")], id="trust")


def history_data(h: History, name: str) -> dict:
    """A history as JSON data (what the page keeps for a pinned history or the FE's)."""
    return {"name": name, "columns": {c: _values(h[c]) for c in COLUMNS}}


def paper_reading(profile: Profile, roi: str) -> tuple[str, str]:
    """What the paper found for r_s(force, p) and r_s(force, strain) at ``roi`` for profiles
    like ``profile`` (analysis/FINDINGS.md "Results", :mod:`analysis.findings.claims`, claim 5)."""
    strain = "≈ +1"
    if profile.family == "linear":
        return "≈ +1", strain
    if profile.family != "nonlinear":  # a what-if, random or free-form history: not studied
        return "—", "—"
    low = profile.A0 <= max(LOW_A0) + 1e-9
    if profile.k >= 7.5:  # the k = 10 family
        if not low:
            return "weaker as A0 → 1", strain
        return ("weak, ≈ 0 or negative" if roi in "ABC" else "strong"), strain
    return ("strong" if low else "weaker as A0 → 1"), strain


def correlation_rows(h: History, profile: Profile) -> list[dict]:
    """Per RoI: r_s(force, p | e1 | gmax | evol) of ``h`` and the paper's reading. The r_s
    are :func:`analysis.findings.correlations.spearman`'s over the samples t > 0, as in the report
    (None where undefined, e.g. a constant series), for the force pairs only."""
    keep = after_start(h.times)
    rows = []
    for r in ROI_NAMES:
        row = {"roi": r, **{q: spearman(h.force[keep], h[f"{r}_{q}"][keep])[0]
                            for q in QUANTITY_LABELS}}
        row["paper_p"], row["paper_strain"] = paper_reading(profile, r)
        rows.append(row)
    return rows


def correlation_table(rows: Sequence[Mapping]) -> html.Table:
    """The r_s rows as an HTML table."""
    def cell(v):
        return html.Td("—" if v is None else f"{v:+.2f}")

    head = ["RoI", "r_s(F, p)", "r_s(F, ε1)", "r_s(F, γmax)", "r_s(F, εvol)", "paper: p",
            "paper: strains"]
    body = [html.Tr([html.Td(r["roi"]), *[cell(r.get(q)) for q in QUANTITY_LABELS],
                     html.Td(r["paper_p"]), html.Td(r["paper_strain"])]) for r in rows]
    return html.Table([html.Thead(html.Tr([html.Th(x) for x in head])), html.Tbody(body),
                       html.Caption("samples t > 0; paper: its findings for Table 4's "
                                    "profiles (— for other histories)",
                                    style={"captionSide": "bottom", "fontSize": "0.8em"})],
                      className="rs-table")


def badge(converged: np.ndarray, times: np.ndarray, estimate, warnings: Sequence[str]
          ) -> html.Div:
    """The trust badge: convergence, the error estimate (or "no estimate") and the training
    envelope's warnings."""
    lines, colour = [], "#6c757d"
    if estimate is None:
        head = "no estimate"
    elif estimate.trusted:
        head, colour = "trusted", "#198754"
    else:
        head, colour = "not trusted", "#c77700"
    if estimate is not None:
        lines.append("indicators: " + ", ".join(f"{k} {v:.3g}"
                                                for k, v in estimate.indicators.items()))
        if estimate.estimated:
            lines.append("estimated error (bound): " + ", ".join(
                f"{g} {v:.2%} (≤ {estimate.upper.get(g, float('nan')):.2%})"
                for g, v in estimate.estimated.items()))
        lines += list(estimate.reasons)
    if not np.all(converged):
        k = int(np.argmin(converged))
        head, colour = "did not converge", "#dc3545"
        lines.append(f"the reduced solve failed at t = {times[k]:.3g} s: the curves stop there")
    lines += [f"outside the training envelope: {w}" for w in warnings]
    return html.Div([html.Span(head, className="badge", style={"background": colour}),
                     *[html.Div(x, className="badge-line") for x in lines]], id="trust")


def errors_view(errors: Mapping[str, float], targets: Mapping[str, float]) -> html.Div:
    """The measured ROM-vs-FE errors (worst over the RoIs) against their targets."""
    items = [html.Span(f"{q} {e:.2%} {'≤' if e <= targets[q] else '>'} {targets[q]:.0%}",
                       className="ok" if e <= targets[q] else "bad")
             for q, e in errors.items() if q in targets]
    return html.Div(["measured against the FE: ", *items], className="errors")


def history_csv(h: History) -> str:
    """The history as ``timeseries.csv`` text (the FE's columns, 10 significant digits)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for row in np.column_stack([h[c] for c in COLUMNS]):
        w.writerow([f"{float(v) + 0.0:.10g}" for v in row])
    return buf.getvalue()
