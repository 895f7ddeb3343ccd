"""The explorer's controls: the widgets that choose an activation history, and the pure
function that turns their values into a :class:`~fullfe.muscle.profiles.Profile`.

A history comes from one of four sources: a Table-4 preset, a what-if family of
:mod:`fullfe.muscle.families` with a slider per parameter, ``random:seed=N``, or a free-form table
of (t, a) points. The contraction is isometric unless a length history of
:mod:`fullfe.muscle.lengths` is typed (a family spec; files are for ``pennate fe`` and
``pennate query``). Every bad value is a :class:`ValueError` whose message the app shows next
to the control; nothing here raises anything else for user input.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from dash import dcc, html

from fullfe.muscle.families import FAMILIES, Param
from fullfe.muscle.lengths import LengthHistory, check_length, get_length
from fullfe.muscle.profiles import PROFILE_NAMES, Profile, get_profile

SOURCES = {"preset": "Table 4", "family": "what-if family", "random": "random",
           "free": "free-form (t, a)"}
"""The sources of a history, with their labels."""
SLIDER_FAMILIES = tuple(f for f in FAMILIES if f != "random")
"""The families set by sliders (``random`` has a seed instead)."""
DEFAULTS = {"source": "family", "preset": "NL10_A0.5", "family": "rhr", "A0": 0.6, "seed": 7}
DEFAULT_POINTS = ((0.0, 0.0), (0.2, 0.5), (0.5, 0.5), (0.7, 0.2), (1.0, 0.2))
"""The free-form table's first rows, as fractions of the duration T."""
MAX_POINTS = 24
LENGTH_EXAMPLES = ("isometric", "ramp:v=-0.1,onset=0.5", "ramp:v=0.5,onset=0.5",
                   "ramphold:dL=0.05", "sine:amp=0.05,f=2", "isotonic:load=0.5")
"""Length histories the contraction box offers (any family spec may be typed)."""


def family_spec(family: str, params: Mapping[str, float]) -> str:
    """The profile spec of a family and its parameters: ``step:A0=0.6,onset=0.3,...``."""
    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r}; allowed: {', '.join(FAMILIES)}")
    return f"{family}:" + ",".join(f"{k}={_number(v, k)!r}" for k, v in params.items()
                                   if k in FAMILIES[family])


def _number(value, what: str) -> float:
    """``value`` as a finite float, or a clear error (an empty cell is None)."""
    if value is None or (isinstance(value, str) and not value.strip()):
        raise ValueError(f"{what} is empty: enter a number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: {value!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{what}: {value!r} is not a finite number")
    return x


def points_profile(ts: Sequence, As: Sequence, duration: float) -> Profile:
    """The free-form profile of the table's columns ``ts`` (s) and ``As`` (activation),
    interpolated linearly; the table must cover [0, T] with strictly increasing times."""
    if len(ts) != len(As):
        raise ValueError(f"the table has {len(ts)} times but {len(As)} activations")
    t = [_number(v, f"row {i + 1}, t") for i, v in enumerate(ts)]
    a = [_number(v, f"row {i + 1}, a") for i, v in enumerate(As)]
    if not a:
        raise ValueError("the table is empty: add at least two rows (t, a)")
    for i, (ti, ai) in enumerate(zip(t, a, strict=True)):
        if not 0.0 <= ai <= 1.0:
            raise ValueError(f"row {i + 1}: activation {ai!r} at t = {ti!r} s is outside the "
                             f"allowed range [0, 1]")
    return Profile(name="free-form", family="csv", A0=max(a), duration=duration,
                   times=tuple(t), values=tuple(a))


def profile_from_controls(source: str, preset: str | None, family: str | None,
                          params: Mapping[str, Mapping[str, float]], seed, ts: Sequence,
                          As: Sequence, duration: float) -> Profile:
    """The profile the controls describe.

    Parameters
    ----------
    source
        One of :data:`SOURCES`.
    preset, family
        The chosen Table-4 name and what-if family.
    params
        Family -> parameter -> slider value.
    seed
        The seed of ``random``.
    ts, As
        The free-form table's columns.
    duration
        T of the reduced model (s).

    Raises
    ------
    ValueError
        For any value outside its range, with a message for the user.
    """
    if source == "preset":
        if preset not in PROFILE_NAMES:
            raise ValueError(f"choose one of the Table-4 profiles, got {preset!r}")
        return get_profile(preset, duration=duration)
    if source == "family":
        if family not in SLIDER_FAMILIES:
            raise ValueError(f"choose a family among {', '.join(SLIDER_FAMILIES)}")
        return get_profile(family_spec(family, params.get(family, {})), duration=duration)
    if source == "random":
        s = _number(seed, "seed")
        if not s.is_integer():
            raise ValueError(f"seed: {seed!r} must be a whole number")
        return get_profile(f"random:seed={int(s)}", duration=duration)
    if source == "free":
        if len(ts) > MAX_POINTS or len(As) > MAX_POINTS:
            raise ValueError(f"the table may have at most {MAX_POINTS} points, got "
                             f"{max(len(ts), len(As))}")
        return points_profile(ts, As, duration)
    raise ValueError(f"unknown source {source!r}; allowed: {', '.join(SOURCES)}")


def length_from_control(text: str | None, fom) -> LengthHistory:
    """The length history typed in the contraction box, checked against ``fom`` (its
    duration and ``[length] max_change``); empty: isometric. A file path is refused here:
    the page reads no files (``pennate fe --length FILE`` and ``pennate query`` take them)."""
    text = (text or "").strip() or "isometric"
    if text.lower().endswith(".csv"):
        raise ValueError(f"contraction: {text!r} is a file; the explorer takes the families "
                         f"({', '.join(LENGTH_EXAMPLES[1:])}); pennate fe --length and pennate "
                         f"query --length take a CSV of t,dL")
    duration = float(fom.cfg["time"]["duration"])
    try:
        length = get_length(text, duration)
        return check_length(length, fom.geometry, fom.cfg)
    except ValueError as err:
        raise ValueError(f"contraction: {err}") from None


def slider_step(family: str, key: str, p: Param) -> float:
    """The slider increment of a family parameter: whole numbers for counts, 0.01 else."""
    if family == "pulses" and key == "n":
        return 1.0
    return 0.01 if p.hi - p.lo <= 2 else 0.1


def param_slider(family: str, key: str, p: Param) -> html.Div:
    """A labelled slider of one parameter (default: its default, A0 0.6)."""
    value = default_params()[family][key]
    return html.Div([
        html.Label(key, className="param-label"),
        dcc.Slider(id={"type": "param", "family": family, "key": key}, min=p.lo, max=p.hi,
                   step=slider_step(family, key, p), value=value,
                   marks={p.lo: f"{p.lo:g}", p.hi: f"{p.hi:g}"},
                   tooltip={"placement": "bottom", "always_visible": False}),
    ], className="param")


def point_rows(rows: Sequence[tuple[float | None, float | None]]) -> list[html.Div]:
    """The free-form table's rows: two number inputs each (t in s, a)."""
    out = [html.Div([html.Span("t (s)"), html.Span("a")], className="pt-head")]
    for i, (t, a) in enumerate(rows):
        out.append(html.Div([
            dcc.Input(id={"type": "pt-t", "row": i}, type="number", value=t, debounce=True,
                      className="pt"),
            dcc.Input(id={"type": "pt-a", "row": i}, type="number", value=a, debounce=True,
                      className="pt"),
        ], className="pt-row"))
    return out


def controls_layout(duration: float) -> html.Div:
    """Every control, with the inline message box next to them (``profile-error``)."""
    fams = [html.Div([param_slider(f, k, p) for k, p in FAMILIES[f].items()],
                     id={"type": "family-box", "family": f}) for f in SLIDER_FAMILIES]
    rows = [(s * duration, a) for s, a in DEFAULT_POINTS]
    return html.Div([
        html.H4("Activation history"),
        dcc.RadioItems(id="source", options=[{"label": v, "value": k}
                                             for k, v in SOURCES.items()],
                       value=DEFAULTS["source"], inline=True),
        html.Div(dcc.Dropdown(id="preset", options=list(PROFILE_NAMES),
                              value=DEFAULTS["preset"], clearable=False), id="box-preset"),
        html.Div([dcc.Dropdown(id="family", options=list(SLIDER_FAMILIES),
                               value=DEFAULTS["family"], clearable=False), *fams],
                 id="box-family"),
        html.Div([html.Label("seed "), dcc.Input(id="seed", type="number", step=1,
                                                 value=DEFAULTS["seed"], debounce=True)],
                 id="box-random"),
        html.Div([html.Div(point_rows(rows), id="points"),
                  html.Button("+ row", id="add-row"), html.Button("− row", id="del-row")],
                 id="box-free"),
        html.H4("Contraction"),
        dcc.Input(id="length", type="text", value="isometric", debounce=True,
                  list="length-examples", className="length"),
        html.Datalist([html.Option(value=v) for v in LENGTH_EXAMPLES], id="length-examples"),
        html.Div("the top tendon end's ΔL(t), cm (+ lengthening); not isometric: the FE "
                 "answers (the reduced model is trained on isometric contractions)",
                 className="timing"),
        html.Div(id="profile-error", className="error", role="alert"),
    ], className="controls")


def visibility(source: str, family: str) -> tuple[list[dict], list[dict]]:
    """Display styles of the four source boxes and of each family's sliders."""
    show, hide = {}, {"display": "none"}
    boxes = [show if source == s else hide for s in SOURCES]
    return boxes, [show if family == f else hide for f in SLIDER_FAMILIES]


def edit_rows(ts: Sequence, As: Sequence, add: bool) -> list[tuple]:
    """The table's rows after adding one (midway between the last two, so the times still
    increase) or removing the last (two are kept)."""
    rows = list(zip(ts, As, strict=True))
    if add and len(rows) < MAX_POINTS:
        try:
            (t0, a0), (t1, a1) = [(float(t), float(a)) for t, a in rows[-2:]]
            rows.insert(len(rows) - 1, (round(0.5 * (t0 + t1), 6), round(0.5 * (a0 + a1), 6)))
        except (TypeError, ValueError):  # an empty or non-numeric cell among the last two
            rows.append((None, None))
    elif not add and len(rows) > 2:
        rows.pop()
    return rows


def default_params() -> dict[str, dict[str, float]]:
    """Family -> parameter -> the slider's first value."""
    return {f: {k: DEFAULTS["A0"] if p.default is None else p.default
                for k, p in FAMILIES[f].items()} for f in SLIDER_FAMILIES}


def default_profile(duration: float) -> Profile:
    """The history the page opens with (what the app warms the model on)."""
    rows = [(s * duration, a) for s, a in DEFAULT_POINTS]
    return profile_from_controls(DEFAULTS["source"], DEFAULTS["preset"], DEFAULTS["family"],
                                 default_params(), DEFAULTS["seed"], [t for t, _ in rows],
                                 [a for _, a in rows], duration)
