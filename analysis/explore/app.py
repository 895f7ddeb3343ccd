"""``pennate explore``: a what-if explorer of the reduced model in the browser (Dash).

The app keeps one reduced model warm (:class:`~analysis.explore.session.Session`). Any change
of the activation history re-solves it and redraws: activation and force, the RoIs' p, ε1,
γmax, εvol, the r_s table beside the paper's reading, the trust badge and a map of the
belly. A history can be pinned to compare with the next, downloaded as CSV, and verified with
the FE in a background process. A contraction with a length history (the Contraction box) is
answered as ``pennate query --length`` answers it: by the reduced model of length histories
where one lies beside the main model and trusts its answer, else by the FE in that process;
it is drawn with its work loop (force against length).

The callbacks are plain functions of the session and the controls' values (``update_views``,
``update_map``, ``pin``, ``download``, ``verify_step``): :func:`build_app` only wires them to
the page. Dash and plotly serve their JavaScript from this process (``serve_locally``): the
page needs no network.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import dash
import numpy as np
from dash import ALL, Dash, Input, Output, State, html, no_update

from analysis.explore.controls import (
    SOURCES,
    default_profile,
    edit_rows,
    length_from_control,
    point_rows,
    profile_from_controls,
    visibility,
)
from analysis.explore.fieldmap import belly_map, colour_range
from analysis.explore.layout import CSS, page_layout
from analysis.explore.session import MAP_QUANTITIES, Entry, FEAnswer, Session
from analysis.explore.verify import start_verify
from analysis.explore.views import (
    badge,
    correlation_rows,
    correlation_table,
    errors_view,
    fe_badge,
    history_csv,
    history_data,
    loop_figure,
    roi_figure,
    time_figure,
)
from fullfe.base import layout
from fullfe.runs.run import run_name
from rom.estimate.errors import TARGETS, output_errors, summary
from rom.reduced.model import distrust

log = logging.getLogger(__name__)
MAIN_OUTPUTS = ("error", "time_fig", "roi_fig", "table", "badge", "timing", "current",
                "loop_fig", "poll")


def _params(ids: Sequence[dict], values: Sequence) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for i, v in zip(ids, values, strict=True):
        out.setdefault(i["family"], {})[i["key"]] = v
    return out


def update_views(session: Session, source: str, preset: str, family: str,
                 param_ids: Sequence[dict], param_values: Sequence, seed, ts: Sequence,
                 As: Sequence, quantity: str, rois: Sequence[str], pinned: dict | None = None,
                 fe: dict | None = None, length: str | None = None) -> dict:
    """The main callback: controls in, every view of the history out (keys
    :data:`MAIN_OUTPUTS`). Bad input: only ``error`` (the views keep the last good one).
    ``length``: the contraction box (empty or 'isometric': the reduced model answers; a
    length history: the FE, :func:`length_views`)."""
    t0 = time.perf_counter()
    try:
        profile = profile_from_controls(source, preset, family, _params(param_ids, param_values),
                                        seed, ts, As, session.duration)
        moving = length_from_control(length, session.fom)
        if not moving.isometric:
            return length_views(session, profile, moving, quantity, rois, pinned, fe)
        cached = session.entry(session.key(profile)) is not None
        entry = session.solve(profile)
    except ValueError as err:
        log.info(f"explore: bad input: {err}")
        return {"error": str(err)}
    t1 = time.perf_counter()
    out = history_views(entry, quantity, rois, pinned, fe)
    views_ms, solve = 1e3 * (time.perf_counter() - t1), "cached"
    if not cached:
        solve = f"{1e3 * (t1 - t0):.0f} ms (of which the ROM {1e3 * entry.solution.wall_s:.0f})"
    out["timing"] = f"{profile.name}: reduced solve {solve}, views {views_ms:.0f} ms"
    out["loop_fig"] = loop_figure(None, None, profile.name)
    log.info(f"explore: {out['timing']}")
    return out


def length_views(session: Session, profile, length, quantity: str, rois: Sequence[str],
                 pinned: dict | None, fe: dict | None = None) -> dict:
    """The views of a contraction with a length history: the reduced model of length
    histories' answer where the session has that model and it trusts its answer; else the
    FE's once it ran, started until then in the background (the verification's job) while
    the page polls it."""
    key, name = session.length_key(profile, length), run_name(profile, length)
    current = {"key": key, "name": name}
    t0 = time.perf_counter()
    entry = session.solve_length(profile, length)
    why = None if entry is None else distrust(entry.solution)
    if entry is not None and why is None:
        out = history_views(entry, quantity, rois, pinned, fe)
        out["current"] = current
        out["loop_fig"] = loop_figure(entry.length_columns(session.fom),
                                      entry.solution.history, name)
        out["timing"] = (f"{name}: the reduced model of length histories, "
                         f"{1e3 * (time.perf_counter() - t0):.0f} ms")
        return out
    answer = session.fe_answer(key)
    if answer is None:
        with session.verify_lock:
            job = session.job
            if job is None or job.key != key:
                session.close()  # one FE at a time
                session.job = start_verify(session.fom.cfg, profile, key, length)
        return {"error": "", "current": current, "badge": fe_badge(length.name, why=why),
                "timing": f"{name}: the FE is running", "poll": False}
    h = answer.history
    return {"error": "", "current": current, "time_fig": time_figure(h, name, pinned),
            "roi_fig": roi_figure(h, name, quantity, rois or [], pinned),
            "table": correlation_table(correlation_rows(h, profile)),
            "badge": fe_badge(length.name, answer.took_s, why),
            "timing": f"{name}: the FE's answer",
            "loop_fig": loop_figure(answer.length_columns, h, name)}


def history_views(entry: Entry, quantity: str, rois: Sequence[str], pinned: dict | None,
                  fe: dict | None) -> dict:
    """The views of one solved history (an FE overlay only if it is of this history)."""
    h, sol, name = entry.solution.history, entry.solution, entry.profile.name
    fe = fe if fe and fe.get("key") == entry.key else None
    return {"error": "", "current": {"key": entry.key, "name": name},
            "time_fig": time_figure(h, name, pinned, fe),
            "roi_fig": roi_figure(h, name, quantity, rois or [], pinned, fe),
            "table": correlation_table(correlation_rows(h, entry.profile)),
            "badge": badge(sol.converged, h.times, sol.estimate, entry.warnings)}


def update_map(session: Session, current: dict | None, time_s: float, quantity: str,
               show: Sequence[str], magnify: float = 1.0):
    """The belly map at the output time nearest ``time_s`` (None when hidden: nothing is
    computed)."""
    entry = session.entry((current or {}).get("key"))
    if not show or entry is None or quantity not in MAP_QUANTITIES:
        return None
    u, fields = session.fields(entry)
    times = entry.solution.history.times
    k = int(np.argmin(np.abs(times - float(time_s))))
    values = fields[quantity]
    return belly_map(session.fom, u[k], values[k], quantity, float(times[k]),
                     colour_range(values, quantity), float(magnify or 1.0))


def pin(session: Session, current: dict | None) -> dict | None:
    """The current history (reduced or FE) as JSON data, to draw beside the next ones."""
    h = session.history((current or {}).get("key"))
    return None if h is None else history_data(h, current["name"])


def download(session: Session, current: dict | None) -> dict | None:
    """``dcc.Download`` data of the current history's CSV (reduced or FE)."""
    h = session.history((current or {}).get("key"))
    if h is None:
        return None
    return {"content": history_csv(h), "filename": f"{current['name']}.csv",
            "type": "text/csv"}


def verify_step(session: Session, start: bool, current: dict | None) -> tuple:
    """Start (``start``) or poll the FE verification: ``(polling disabled, status view, FE
    overlay data or None)``. One at a time (concurrent requests wait their turn): starting one
    stops the last, and a finished or failed one leaves no process and no folder."""
    with session.verify_lock:
        return _verify_step(session, start, current)


def _verify_step(session: Session, start: bool, current: dict | None) -> tuple:
    if start:
        key = (current or {}).get("key")
        if session.fe_answer(key) is not None:
            return True, "this contraction's answer is the FE's own", None
        if session.job is not None and session.job.key == key and session.job.length:
            return False, "this contraction's answer is the FE's own: it is running", None
        entry = session.entry(key)
        if entry is None:
            return True, "no history to verify yet", None
        session.close()  # one FE at a time: a second request stops the first
        session.job = start_verify(session.fom.cfg, entry.profile, entry.key, entry.length)
        return False, _progress(0, 1, entry.profile.name, "starting the FE"), None
    job = session.job
    if job is None:
        return True, no_update, no_update
    st = job.status()
    if st["state"] in ("starting", "running"):
        return False, _progress(st.get("step", 0), st.get("steps", 1), job.profile.name,
                                st["state"]), no_update
    if st["state"] == "failed":
        session.close()  # its process and folder too
        return True, html.Div(f"FE failed: {st.get('error')}", className="error"), None
    fe = job.history()
    reduced = session.entry(job.key)  # a trusted reduced answer to a length history is
    # verified; else (none, or one not trusted: the FE was started to answer) the FE's is the
    # answer, kept (an untrusted one verified instead started the FE again at the next poll)
    if job.length is not None and (reduced is None or distrust(reduced.solution) is not None):
        took = time.perf_counter() - job.started
        session.keep_fe_answer(FEAnswer(job.key, job.profile, job.length, fe,
                                        job.length_columns(), took))
        session.close()
        name = run_name(job.profile, job.length)
        return True, html.Div(f"FE of {name}: {took:.1f} s", className="timing"), {
            **history_data(fe, name), "key": job.key}
    rom_h = (reduced or session.solve(job.profile)).solution.history
    errors = summary(output_errors(rom_h, fe))
    took = time.perf_counter() - job.started
    session.close()
    name = run_name(job.profile, job.length)
    view = html.Div([errors_view(errors, TARGETS),
                     html.Div(f"FE of {name}: {took:.1f} s", className="timing")])
    return True, view, {**history_data(fe, name), "key": job.key}


def _progress(k: int, n: int, name: str, state: str) -> html.Div:
    return html.Div([html.Progress(value=str(k), max=str(max(n, 1)), id="verify-bar"),
                     html.Span(f" FE of {name}: {state} {k}/{n}", className="timing")])


MAX_BODY = 1 << 20
"""The largest request body the explorer reads (bytes; the page's requests are a few KiB)."""


def build_app(session: Session) -> Dash:
    """The Dash app of ``session``: the layout and the callbacks wired to it. It answers
    only requests whose Host header is the loopback address it listens on (against DNS
    rebinding, as ``jupyter server`` does; :func:`listen` sets the port) and refuses bodies
    over :data:`MAX_BODY` (413)."""
    from flask import request

    app = Dash(__name__, title="pennate explore", update_title=None, serve_locally=True)
    app.index_string = app.index_string.replace("{%css%}", "{%css%}<style>" + CSS + "</style>")
    app.layout = page_layout(session.duration, int(session.rom.times.size - 1))
    app.server.config["MAX_CONTENT_LENGTH"] = MAX_BODY
    hosts = app.server.config.setdefault("PENNATE_HOSTS", set())

    @app.server.before_request
    def _loopback_only():
        if request.host not in hosts:
            return f"Host {request.host!r} is not this explorer's address", 403
        return None

    _wire_views(app, session)
    _wire_actions(app, session)
    return app


def listen(app: Dash, port: int = 0):
    """A threaded WSGI server of ``app`` bound to 127.0.0.1:``port`` (0: a free one), whose
    loopback names with that port are the only Host headers the app answers."""
    from werkzeug.serving import make_server

    server = make_server("127.0.0.1", port, app.server, threaded=True)
    app.server.config["PENNATE_HOSTS"].update(
        f"{h}:{server.port}" for h in ("127.0.0.1", "localhost", "[::1]"))
    return server


PARAM = {"type": "param", "family": ALL, "key": ALL}
MAIN_TARGETS = {"error": ("profile-error", "children"), "time_fig": ("time-graph", "figure"),
                "roi_fig": ("roi-graph", "figure"), "table": ("rs-table", "children"),
                "badge": ("badge", "children"), "timing": ("timing", "children"),
                "current": ("current", "data"), "loop_fig": ("loop-graph", "figure"),
                "poll": ("verify-poll", "disabled")}


def _wire_views(app: Dash, session: Session) -> None:
    @app.callback([Output(*MAIN_TARGETS[k], allow_duplicate=k == "poll")
                   for k in MAIN_OUTPUTS],
                  [Input("source", "value"), Input("preset", "value"), Input("family", "value"),
                   Input(PARAM, "value"), Input("seed", "value"),
                   Input({"type": "pt-t", "row": ALL}, "value"),
                   Input({"type": "pt-a", "row": ALL}, "value"), Input("quantity", "value"),
                   Input("rois", "value"), Input("pinned", "data"), Input("fe", "data"),
                   Input("length", "value")],
                  [State(PARAM, "id")], prevent_initial_call="initial_duplicate")
    def _main(source, preset, family, values, seed, ts, As, quantity, rois, pinned, fe,
              length, ids):
        out = update_views(session, source, preset, family, ids, values, seed, ts, As,
                           quantity, rois, pinned, fe, length)
        return tuple(out.get(k, no_update) for k in MAIN_OUTPUTS)

    @app.callback([Output(f"box-{s}", "style") for s in SOURCES]
                  + [Output({"type": "family-box", "family": ALL}, "style")],
                  [Input("source", "value"), Input("family", "value")])
    def _visible(source, family):
        boxes, fams = visibility(source, family)
        return (*boxes, fams)

    @app.callback(Output("points", "children"),
                  [Input("add-row", "n_clicks"), Input("del-row", "n_clicks")],
                  [State({"type": "pt-t", "row": ALL}, "value"),
                   State({"type": "pt-a", "row": ALL}, "value")], prevent_initial_call=True)
    def _rows(_add, _del, ts, As):
        return point_rows(edit_rows(ts, As, add=dash.ctx.triggered_id == "add-row"))

    @app.callback(Output("map-graph", "figure"),
                  [Input("current", "data"), Input("map-t", "value"), Input("map-q", "value"),
                   Input("map-show", "value"), Input("map-mag", "value")])
    def _map(current, t, q, show, mag):
        fig = update_map(session, current, t, q, show, mag)
        return fig or {"data": [], "layout": {"height": 60, "xaxis": {"visible": False},
                                              "yaxis": {"visible": False}}}


def _wire_actions(app: Dash, session: Session) -> None:
    @app.callback(Output("pinned", "data"), [Input("pin", "n_clicks"),
                                             Input("unpin", "n_clicks")],
                  [State("current", "data")], prevent_initial_call=True)
    def _pin(_pin, _unpin, current):
        return None if dash.ctx.triggered_id == "unpin" else pin(session, current)

    @app.callback(Output("download", "data"), Input("download-btn", "n_clicks"),
                  State("current", "data"), prevent_initial_call=True)
    def _download(_n, current):
        return download(session, current) or no_update

    @app.callback([Output("verify-poll", "disabled"), Output("verify-status", "children"),
                   Output("fe", "data")],
                  [Input("verify", "n_clicks"), Input("verify-poll", "n_intervals")],
                  [State("current", "data")], prevent_initial_call=True)
    def _verify(_n, _k, current):
        return verify_step(session, dash.ctx.triggered_id == "verify", current)


def warm(session: Session) -> float:
    """Solve the page's first history and draw its views once (JIT compilation, or its load
    from the disk cache): the first page answers at full speed. Returns the seconds taken."""
    t0 = time.perf_counter()
    profile = default_profile(session.duration)
    entry = session.solve(profile)
    current = {"key": entry.key, "name": profile.name}
    update_map(session, current, session.duration, "p", ["show"])
    correlation_rows(entry.solution.history, profile)
    return time.perf_counter() - t0


def serve_in_thread(app: Dash, port: int = 0):
    """A threaded WSGI server of ``app`` on 127.0.0.1 (``port`` 0: a free one), serving in a
    daemon thread: ``server.port``, ``server.shutdown()``."""
    server = listen(app, port)
    threading.Thread(target=server.serve_forever, daemon=True, name="explore-server").start()
    return server


def explore(rom_file: str | Path, port: int = 8050, on_ready=None) -> int:
    """Load and warm the reduced model, then serve the app on 127.0.0.1:``port`` until
    interrupted (or ``server.shutdown()``). ``on_ready(server)``, if given, is called once the
    server listens (``server.port``: the port, a free one for ``port`` 0)."""
    path = Path(rom_file)
    if not (path.is_file() or layout.rom_file(path).is_file()):
        raise ValueError(f"no reduced model at '{path}': make one with `pennate fe --out OUT` "
                         f"and `pennate rom train --from OUT` (or `pennate reproduce --out "
                         f"OUT`), then `pennate explore --rom OUT/rom/rom.npz`")
    session = Session.from_file(path)
    log.info(f"explore: {session.rom.n_modes}-mode reduced model loaded from {path}; warming "
             f"it (JIT compilation, cached on disk for the next start)...")
    took = warm(session)
    app = build_app(session)
    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # not a line per request
    server = listen(app, port)
    log.info(f"explore: ready after {took:.1f} s at http://127.0.0.1:{server.port}/ "
             f"(Ctrl-C stops)")
    if on_ready is not None:
        on_ready(server)
    main = threading.current_thread() is threading.main_thread()
    if main:  # `kill` stops it as Ctrl-C does: the FE verification's process ends with it
        previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)
        session.close()
        server.server_close()
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt
