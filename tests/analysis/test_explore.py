"""`pennate explore`: the callbacks as plain functions, the FE verification in the background,
the server surviving bad input, and the page served without a network."""

import json
import logging
import os
import threading
import time
import urllib.request

import numpy as np
import pytest

try:
    import dash  # noqa: F401
except ImportError:
    if os.environ.get("CI", "").lower() == "true":
        raise  # under CI the explorer's extra is installed: a missing Dash is a failure
    pytest.skip("pennate explore needs Dash: pip install -e '.[explore]'",
                allow_module_level=True)

from analysis.explore.app import (
    MAIN_OUTPUTS,
    build_app,
    download,
    pin,
    serve_in_thread,
    update_map,
    update_views,
    verify_step,
)
from analysis.explore.controls import SLIDER_FAMILIES, default_params, profile_from_controls
from analysis.explore.session import Session
from analysis.explore.views import correlation_rows
from analysis.findings.correlations import result_rows
from analysis.findings.results import Result
from fullfe.muscle.families import FAMILIES
from fullfe.muscle.history import COLUMNS, ROI_NAMES
from fullfe.muscle.profiles import get_profile

PARAM_IDS = [{"type": "param", "family": f, "key": k} for f in SLIDER_FAMILIES
             for k in FAMILIES[f]]
POINTS = ([0.0, 0.3, 1.0], [0.0, 0.5, 0.4])


@pytest.fixture(scope="module")
def session(e2e):
    s = Session.from_file(e2e[0])
    yield s
    s.close()


def controls(source="family", family="step", ts=POINTS[0], As=POINTS[1], quantity="p",
             **params):
    """The main callback's arguments (after the session) for one state of the page."""
    p = default_params()
    p[family].update(params)
    values = [p[i["family"]][i["key"]] for i in PARAM_IDS]
    return (source, "NL10_A0.5", family, PARAM_IDS, values, 7, list(ts), list(As), quantity,
            list(ROI_NAMES))


def test_controls_give_profiles_and_clear_errors():
    T = 1.0
    p = profile_from_controls("family", None, "step", {"step": {"A0": 0.6, "onset": 0.3,
                                                                "rise": 0.05}}, None, [], [], T)
    assert p == get_profile("step:A0=0.6,onset=0.3,rise=0.05")
    assert profile_from_controls("preset", "L_A0.3", None, {}, None, [], [], T).name == "L_A0.3"
    assert profile_from_controls("random", None, None, {}, 7.0, [], [], T).name == "random_7"
    free = profile_from_controls("free", None, None, {}, None, *POINTS, T)
    assert free.family == "csv" and free(0.3) == 0.5 and free.A0 == 0.5
    bad = [(("free", None, None, {}, None, [0, 0.5, 1], [0, 1.2, 0.5]), "outside the allowed"),
           (("free", None, None, {}, None, [0, 0.5, 0.4, 1], [0, 0.1, 0.2, 0]),
            "strictly increasing"),
           (("free", None, None, {}, None, [0, None, 1], [0, 0.1, 0]), "row 2, t is empty"),
           (("free", None, None, {}, None, [0, 0.5], [0, 0.1]), "does not cover"),
           (("random", None, None, {}, 1.5, [], []), "whole number"),
           (("family", None, "rhr", {"rhr": {"A0": 0.5, "ramp": 0.5, "hold": 0.5,
                                             "release": 0.5}}, None, [], []), "must be <= 1")]
    for args, match in bad:
        with pytest.raises(ValueError, match=match):
            profile_from_controls(*args, T)


def test_views_of_a_profile(session):
    out = update_views(session, *controls(A0=0.5, onset=0.3))
    # every view but the polling switch (only a length history's FE starts it)
    assert set(out) == set(MAIN_OUTPUTS) - {"poll"} and out["error"] == ""
    sol = session.solve(get_profile("step:A0=0.5,onset=0.3,rise=0.1")).solution
    force = next(t for t in out["time_fig"]["data"] if t["name"] == "force")
    assert np.allclose(force["y"], sol.history.force) and len(force["x"]) == sol.history.times.size
    roi = out["roi_fig"]["data"]
    assert [t["name"] for t in roi] == list(ROI_NAMES)
    assert np.allclose(roi[3]["y"], sol.history["D_p"])
    rows = out["table"].children[1].children  # tbody rows, one per RoI
    assert len(rows) == 5 and rows[0].children[0].children == "A"
    report = {(r.roi, r.pair): r.r_s for r in result_rows(Result("x", "rom", sol.history))}
    for row in correlation_rows(sol.history, get_profile("NL10_A0.1")):  # as in the report
        assert all(row[q] == report[(row["roi"], f"force~{q}")] for q in ("p", "e1", "gmax",
                                                                             "evol"))
        assert row["paper_p"] == ("weak, ≈ 0 or negative" if row["roi"] in "ABC" else "strong")
    badge, est = str(out["badge"]), sol.estimate
    if est is None:
        assert "no estimate" in badge
    else:  # the verdict, the indicators and every reason not to trust it
        assert ("'trusted'" if est.trusted else "'not trusted'") in badge
        assert all(f"{k} {v:.3g}" in badge for k, v in est.indicators.items())
        assert all(r in badge for r in est.reasons)
    entry = session.entry(out["current"]["key"])
    assert all(f"outside the training envelope: {w}" in badge for w in entry.warnings)
    assert all(r["paper_p"] == r["paper_strain"] == "—"  # a what-if family: not in the paper
               for r in correlation_rows(sol.history, entry.profile))
    assert "reduced solve" in out["timing"]
    # a pinned history and the FE's (of the same key) are drawn beside it
    pinned = pin(session, out["current"])
    fe = {**pinned, "key": out["current"]["key"]}
    again = update_views(session, *controls(A0=0.5, onset=0.3), pinned, fe)
    kinds = [t["meta"] for t in again["time_fig"]["data"]]
    assert kinds.count("pinned") == 2 and kinds.count("fe") == 2
    assert "cached" in again["timing"]
    other = update_views(session, *controls(A0=0.7), pinned, fe)  # FE of another history: off
    assert [t["meta"] for t in other["time_fig"]["data"]].count("fe") == 0


def test_trust_badge():
    from analysis.explore.views import badge
    from rom.estimate.trust import ErrorEstimate

    t, ok = np.linspace(0, 1, 5), np.ones(5, bool)
    assert "no estimate" in str(badge(ok, t, None, []))
    good = ErrorEstimate.judge({"residual": 1e-3}, {"force": 0.001, "strain": 0.002, "p": 0.01},
                               {"force": 0.003, "strain": 0.004, "p": 0.02}, True)
    text = str(badge(ok, t, good, ["peak activation 0.9 exceeds the training maximum"]))
    assert "trusted" in text and "residual 0.001" in text and "p 1.00% (≤ 2.00%)" in text
    assert "outside the training envelope" in text
    bad = ErrorEstimate.judge({}, {"p": 0.04}, {"p": 0.08}, True)
    assert "not trusted" in str(badge(ok, t, bad, [])) and "> target 5%" in str(badge(ok, t, bad,
                                                                                      []))
    failed = str(badge(np.array([1, 1, 0, 0, 0], bool), t, None, []))
    assert "did not converge" in failed and "t = 0.5 s" in failed


def test_bad_input_is_a_message_and_keeps_the_views(session):
    out = update_views(session, *controls(source="free", ts=[0, 0.6, 0.5, 1],
                                          As=[0, 0.2, 0.3, 0]))
    assert set(out) == {"error"} and "strictly increasing" in out["error"]
    out = update_views(session, *controls(source="free", As=[0, 1.5, 0.2]))
    assert "outside the allowed range [0, 1]" in out["error"]


def test_belly_map_computed_once_per_history(session, tmp_path):
    current = update_views(session, *controls(family="risefall", A0=0.4))["current"]
    assert update_map(session, current, 0.5, "p", []) is None  # hidden: nothing computed
    n = session.field_solves
    fig = update_map(session, current, 0.5, "p", ["show"])
    fig2 = update_map(session, current, 1.0, "e1", ["show"], 3)
    assert session.field_solves == n + 1
    filled = [t for t in fig["data"] if t.get("fill") == "toself"]
    assert len(filled) >= 2 and "t = 0.50 s" in fig["layout"]["title"]["text"]
    assert "×3" in fig2["layout"]["title"]["text"]
    entry = session.entry(current["key"])
    assert np.all(np.isfinite(entry.fields["p"][:, session.fom.mesh.subdomains["belly"]]))
    csv = download(session, current)
    assert csv["filename"].endswith(".csv") and csv["content"].splitlines()[0].split(",") == \
        list(COLUMNS)
    path = tmp_path / "h.csv"
    path.write_text(csv["content"])
    from fullfe.muscle.history import History

    h = History.from_csv(path)
    assert np.allclose(h["C_e1"], entry.solution.history["C_e1"], rtol=1e-9)


def test_verify_with_the_fe_in_the_background(session, e2e):
    from fullfe.muscle.history import History

    current = update_views(session, *controls(source="preset"))["current"]  # NL10_A0.5
    polling, status, fe = verify_step(session, True, current)
    assert polling is False and fe is None and "FE of NL10_A0.5" in str(status)
    assert "verify-bar" in str(status)  # the progress bar
    t0 = time.time()
    while True:
        disabled, status, fe = verify_step(session, False, current)
        if disabled or time.time() - t0 > 240:
            break
        assert "verify-bar" in str(status)
        time.sleep(0.5)
    assert disabled and fe is not None, str(status)
    # the overlay is the FE's own history: the one `pennate reproduce` wrote for this profile
    ref = History.from_csv(e2e[0] / "fe" / "NL10_A0.5" / "timeseries.csv")
    assert fe["key"] == current["key"] and len(fe["columns"]["force"]) == ref.times.size
    for c in ("force", "D_p", "C_e1"):
        assert np.allclose(fe["columns"][c], ref[c], rtol=1e-8, atol=1e-12), c
    text = str(status)
    assert "measured against the FE" in text
    from rom.estimate.errors import output_errors, summary

    rom_h = session.entry(current["key"]).solution.history
    measured = summary(output_errors(rom_h, ref))  # the errors shown are the FE's vs the ROM's
    assert all(f"{q} {measured[q]:.2%}" in text for q in ("force", "p", "e1", "gmax", "evol"))
    out = update_views(session, *controls(source="preset"), None, fe)
    assert [t["meta"] for t in out["time_fig"]["data"]].count("fe") == 2
    assert session.job is None  # finished: its process and folder are gone


def test_solves_under_a_lock_once_per_history(session):
    profile = get_profile("step:A0=0.45,onset=0.2", duration=session.duration)
    n, barrier, got = len(session.cache), threading.Barrier(3), []

    def solve():
        barrier.wait()
        got.append(session.solve(profile))

    threads = [threading.Thread(target=solve) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert len(got) == 3 and got[0] is got[1] is got[2]  # one solve, the others its answer
    assert len(session.cache) == n + 1


def _post(url: str, body: dict) -> dict:
    req = urllib.request.Request(url + "_dash-update-component", json.dumps(body).encode(),
                                 {"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        assert r.status == 200
        return json.loads(r.read())


def _main_body(app, ts, As, source="free") -> dict:
    """The request the page sends when the free-form table changes (``source`` "family":
    the page's first history, the rhr family at its sliders' first values)."""
    key = next(k for k in app.callback_map if "profile-error.children" in k)
    p = default_params()
    values = lambda ids, prop="value": [{"id": i, "property": prop, "value": v}  # noqa: E731
                                        for i, v in ids]
    inputs = [{"id": "source", "property": "value", "value": source},
              {"id": "preset", "property": "value", "value": "NL10_A0.5"},
              {"id": "family", "property": "value", "value": "rhr"},
              values([(i, p[i["family"]][i["key"]]) for i in PARAM_IDS]),
              {"id": "seed", "property": "value", "value": 7},
              values([({"type": "pt-t", "row": r}, t) for r, t in enumerate(ts)]),
              values([({"type": "pt-a", "row": r}, a) for r, a in enumerate(As)]),
              {"id": "quantity", "property": "value", "value": "p"},
              {"id": "rois", "property": "value", "value": list(ROI_NAMES)},
              {"id": "pinned", "property": "data", "value": None},
              {"id": "fe", "property": "data", "value": None},
              {"id": "length", "property": "value", "value": "isometric"}]
    # the callback's outputs as the page names them (a duplicate output carries a suffix)
    outputs = [dict(zip(("id", "property"), o.rsplit(".", 1), strict=True))
               for o in key.strip(".").split("...")]
    return {"output": key, "outputs": outputs, "inputs": inputs,
            "state": [values([(i, i) for i in PARAM_IDS], "id")],
            "changedPropIds": ['{"row":1,"type":"pt-a"}.value']}


def test_server_answers_after_bad_input_and_serves_locally(session):
    app = build_app(session)
    server = serve_in_thread(app)
    url = f"http://127.0.0.1:{server.port}/"
    try:
        bad = _post(url, _main_body(app, [0, 0.5, 1], [0, 2.0, 0]))
        assert "outside the allowed range" in bad["response"]["profile-error"]["children"]
        assert "time-graph" not in bad["response"]  # the last good plot stays
        with urllib.request.urlopen(url, timeout=30) as r:
            page = r.read().decode()
        assert r.status == 200
        good = _post(url, _main_body(app, [0, 0.5, 1], [0, 0.4, 0.1]))
        assert good["response"]["profile-error"]["children"] == ""
        assert good["response"]["time-graph"]["figure"]["data"]
    finally:
        server.shutdown()
    scripts = [s.split('"')[0] for s in page.split('<script src="')[1:]]
    assert scripts and all(s.startswith("/_dash-component-suites/") for s in scripts), scripts
    assert "https://" not in page and "cdn" not in page.lower()


def test_explore_warms_the_model_before_it_says_ready(e2e, session, caplog):
    from analysis.explore.app import explore

    servers, result = [], []
    caplog.set_level(logging.INFO, logger="analysis")
    thread = threading.Thread(target=lambda: result.append(
        explore(e2e[0], port=0, on_ready=servers.append)), daemon=True)
    thread.start()
    t0 = time.time()
    while not servers and thread.is_alive() and time.time() - t0 < 120:
        time.sleep(0.05)
    assert servers, "pennate explore did not get ready"
    url = f"http://127.0.0.1:{servers[0].port}/"
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            assert r.status == 200 and "pennate explore" in r.read().decode()
        first = _post(url, _main_body(build_app(session), [], [], source="family"))
        assert "cached" in first["response"]["timing"]["children"]  # solved while warming
    finally:
        servers[0].shutdown()
        thread.join(30)
    assert result == [0]
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith("explore:")]
    ready = next(i for i, m in enumerate(said) if m.startswith("explore: ready after"))
    assert any("belly fields" in m for m in said[:ready])  # the map's replay warmed too
    assert any("reduced model loaded" in m for m in said[:ready])


def test_cli_says_how_to_make_a_model(tmp_path, capsys):
    from analysis.cli import main

    assert main(["explore", "--rom", str(tmp_path / "none.npz")]) == 2
    err = capsys.readouterr().err
    assert "pennate rom train --from OUT" in err and "pennate explore --rom" in err


def _request(url, body=None, host=None, timeout=30):
    """Status and body of a GET (or a POST of ``body`` bytes) with the Host header ``host``."""
    import urllib.error

    req = urllib.request.Request(url, body, {"Content-Type": "application/json"})
    if host is not None:
        req.add_unredirected_header("Host", host)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as err:
        return err.code, err.read()


def test_only_loopback_hosts_and_bounded_requests_are_answered(session):
    """DNS rebinding: a page of another site whose name resolves to 127.0.0.1 sends its own
    Host; the explorer answers only its loopback names with its port. A body over 1 MiB is
    refused (413), and the table's point limit holds on the server too."""
    from analysis.explore.app import MAX_BODY
    from analysis.explore.controls import MAX_POINTS

    app = build_app(session)
    server = serve_in_thread(app)
    url = f"http://127.0.0.1:{server.port}/"
    try:
        for host in (f"evil.example:{server.port}", "127.0.0.1:1", "localhost"):
            status, text = _request(url, host=host)
            assert status == 403 and b"is not this explorer's address" in text, host
        for host in (f"127.0.0.1:{server.port}", f"localhost:{server.port}"):
            assert _request(url, host=host)[0] == 200, host
        status, _ = _request(url + "_dash-update-component", b"{" + b" " * MAX_BODY + b"}")
        assert status == 413
        n = MAX_POINTS + 6
        ts = list(np.linspace(0, session.duration, n))
        many = _post(url, _main_body(app, ts, [0.1] * n))
        assert (f"at most {MAX_POINTS} points, got {n}"
                in many["response"]["profile-error"]["children"])
    finally:
        server.shutdown()


def test_concurrent_verifications_leave_no_process_or_folder(session, monkeypatch, tmp_path):
    """Two "verify" requests at once: the first FE is stopped when the second starts (one at
    a time, under a lock), and a failed one is cleaned up: no process, no folder left."""
    import analysis.explore.app as explore_mod

    current = update_views(session, *controls(source="preset"))["current"]
    started = []

    class Job:
        def __init__(self, n):
            self.folder = tmp_path / f"verify-{n}"
            self.folder.mkdir()
            self.alive, self.profile, self.key, self.length = True, None, None, None

        def stop(self):
            self.alive = False
            import shutil

            shutil.rmtree(self.folder)

        def status(self):
            return {"state": "failed", "error": "stopped here"}

    def slow_start(cfg, profile, key, length=None):
        time.sleep(0.3)  # spawning takes a while: two requests overlap
        job = Job(len(started))
        job.profile, job.key = profile, key
        started.append(job)
        return job

    monkeypatch.setattr(explore_mod, "start_verify", slow_start)
    session.close()
    threads = [threading.Thread(target=verify_step, args=(session, True, current))
               for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert len(started) == 2 and [j.alive for j in started] == [False, True]
    assert session.job is started[1] and not started[0].folder.exists()
    disabled, status, fe = verify_step(session, False, current)  # it failed: cleaned up
    assert disabled and fe is None and "FE failed" in str(status)
    assert session.job is None and not started[1].alive and not started[1].folder.exists()


def _fe_answer(session, current: dict) -> dict:
    """Poll the background FE of a contraction (``current``) until it is done (240 s at
    most); its overlay data, checked to be that contraction's."""
    t0 = time.time()
    while True:
        disabled, status, fe = verify_step(session, False, current)
        if disabled or time.time() - t0 > 240:
            break
        time.sleep(0.5)
    assert disabled and fe is not None and fe["key"] == current["key"], str(status)
    return fe


def test_an_untrusted_reduced_length_answer_gives_way_to_the_fes(session, monkeypatch):
    """A reduced model of length histories whose answer is not trusted: the FE runs in the
    background, and once it is done its answer is kept as the contraction's answer (the
    untrusted one was once "verified" instead, and the next poll started the FE again, for
    ever)."""
    import dataclasses

    import analysis.explore.app as app
    from fullfe.muscle.lengths import get_length

    args, spec = controls(source="preset"), "sine:amp=0.03,f=1"
    out = update_views(session, *args, None, None, spec)
    current = out["current"]
    assert "the FE is running" in str(out["badge"]) and session.job.key == current["key"]
    iso = session.solve(get_profile("NL10_A0.5"))  # stands in for the untrusted answer
    session.cache[current["key"]] = dataclasses.replace(
        iso, key=current["key"], length=get_length(spec, session.duration))
    monkeypatch.setattr(app, "distrust", lambda sol: "outside its envelope (this test)")
    fe = _fe_answer(session, current)
    assert session.fe_answer(current["key"]) is not None and session.job is None
    again = update_views(session, *args, None, fe, spec)
    assert "FE answer" in str(again["badge"]) and session.job is None  # not started again


def test_a_length_history_is_answered_by_the_fe_with_its_work_loop(session):
    """The Contraction box: without a reduced model of length histories beside the main one
    a length history has no reduced answer, so the FE runs in the background (the
    verification's job) and its answer is drawn, with the work loop; the same force as the
    FE run in this process under the same history; bad boxes are messages."""
    from fullfe.muscle.lengths import get_length
    from fullfe.runs.run import run_profile

    args, spec = controls(source="preset"), "sine:amp=0.05,f=2"  # NL10_A0.5, a work loop
    iso = update_views(session, *args, None, None, "isometric")
    assert iso["loop_fig"]["data"] == [] and "isometric" in iso["loop_fig"]["layout"][
        "title"]["text"]
    out = update_views(session, *args, None, None, spec)
    assert out["error"] == "" and out["poll"] is False and "time_fig" not in out
    assert "the FE is running" in str(out["badge"])
    current = out["current"]
    fe = _fe_answer(session, current)
    out = update_views(session, *args, None, fe, spec)
    assert "FE answer" in str(out["badge"]) and "no reduced model of length histories" in str(
        out["badge"])
    loop = out["loop_fig"]["data"][0]
    L, F = np.array(loop["x"]), np.array(loop["y"])
    assert abs((L.max() - L.min()) - 0.1) < 1e-9  # 2 x 0.05 cm
    rec = {}
    run_profile(session.fom, get_profile("NL10_A0.5"), recorder=rec,
                length=get_length(spec, session.duration))
    # through the job's timeseries.csv: 10 significant digits
    np.testing.assert_allclose(F, rec["history"].force, rtol=1e-9, atol=1e-12)
    assert np.ptp(F) > 0 and [t["meta"] for t in out["time_fig"]["data"]].count("fe") == 0
    assert download(session, current)["content"].startswith("t,")
    assert pin(session, current)["name"].endswith("+" + get_length(spec).name)
    assert verify_step(session, True, current)[1] == "this contraction's answer is the FE's own"
    for bad, says in (("sine:amp=5,f=2", "contraction"), ("mine.csv", "is a file"),
                      ("sine:amp=x", "contraction")):
        err = update_views(session, *args, None, None, bad)
        assert list(err) == ["error"] and says in err["error"], err
