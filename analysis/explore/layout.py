"""The explorer's page: where the views and the actions sit, and its style sheet.

The ids here are what the callbacks of :mod:`analysis.explore.app` read and write.
"""

from __future__ import annotations

from dash import dcc, html

from analysis.explore.controls import controls_layout
from analysis.explore.session import MAP_QUANTITIES
from analysis.explore.views import QUANTITY_LABELS
from fullfe.muscle.history import ROI_NAMES

CSS = """
body { font-family: system-ui, sans-serif; margin: 0; background: #fafafa; }
.page { display: flex; gap: 16px; padding: 12px; }
.side { width: 340px; flex: none; } .main { flex: 1; min-width: 0; }
.error { color: #b00020; min-height: 1.2em; margin-top: 6px; font-size: 0.9em; }
.param-label { font-size: 0.85em; } .param { margin-bottom: 4px; }
.pt-row, .pt-head { display: flex; gap: 6px; } .pt-head span { width: 90px; }
.pt { width: 90px; } .badge { color: white; padding: 3px 8px; border-radius: 4px; }
.badge-line, .timing { font-size: 0.85em; color: #444; margin-top: 4px; }
.rs-table { border-collapse: collapse; font-size: 0.9em; }
.rs-table td, .rs-table th { border-bottom: 1px solid #ddd; padding: 3px 8px; }
.ok { color: #198754; margin-right: 10px; } .bad { color: #b00020; margin-right: 10px; }
button { margin: 4px 4px 0 0; }
.row { display: flex; gap: 16px; flex-wrap: wrap; } .rs { flex: none; width: 560px; }
.map { flex: 1; min-width: 360px; }
"""


def views_layout(duration: float, steps: int) -> html.Div:
    """The graphs, the r_s table and the belly map with their options."""
    map_opts = html.Div([
        dcc.Checklist(id="map-show", options=[{"label": " show the belly map",
                                               "value": "show"}], value=["show"], inline=True),
        dcc.RadioItems(id="map-q", options=[{"label": QUANTITY_LABELS[q], "value": q}
                                            for q in MAP_QUANTITIES], value="p", inline=True),
        dcc.RadioItems(id="map-mag", options=[{"label": f"×{m}", "value": m}
                                              for m in (1, 3, 10)], value=1, inline=True),
        dcc.Slider(id="map-t", min=0.0, max=duration, step=duration / steps,
                   value=0.5 * duration,
                   marks={0: "0", duration: f"{duration:g} s"}),
    ])
    return html.Div([
        dcc.Graph(id="time-graph", config={"displaylogo": False}),
        html.Div([dcc.RadioItems(id="quantity", options=[{"label": v, "value": k} for k, v in
                                                         QUANTITY_LABELS.items()],
                                 value="p", inline=True),
                  dcc.Checklist(id="rois", options=list(ROI_NAMES), value=list(ROI_NAMES),
                                inline=True)]),
        dcc.Graph(id="roi-graph", config={"displaylogo": False}),
        dcc.Graph(id="loop-graph", config={"displaylogo": False}),
        html.Div([
            html.Div([html.H4("r_s(force, ·) per RoI, and the paper's reading"),
                      html.Div(id="rs-table")], className="rs"),
            html.Div([html.H4("Belly map"), map_opts,
                      dcc.Graph(id="map-graph", config={"displayModeBar": False})],
                     className="map"),
        ], className="row"),
    ], className="main")


def actions_layout() -> html.Div:
    """Pin, download, verify, the trust badge and the timing line."""
    return html.Div([
        html.Button("Pin", id="pin"), html.Button("Unpin", id="unpin"),
        html.Button("Download CSV", id="download-btn"), dcc.Download(id="download"),
        html.Button("Verify with the FE", id="verify"),
        html.Div(id="verify-status"),
        dcc.Interval(id="verify-poll", interval=500, disabled=True),
        html.H4("Trust"), html.Div(id="badge"), html.Div(id="timing", className="timing"),
        dcc.Store(id="current"), dcc.Store(id="pinned"), dcc.Store(id="fe"),
    ])


def page_layout(duration: float, steps: int) -> html.Div:
    """The whole page: controls and actions on the side, the views beside them."""
    side = html.Div([controls_layout(duration), actions_layout()], className="side")
    return html.Div([side, views_layout(duration, steps)], className="page")
