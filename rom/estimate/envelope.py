r"""The training envelope: the activation histories a reduced model has seen, measured.

Three measures of an activation history on its time grid (:math:`\bar t = t/T`):

- ``A0``: its largest level;
- ``rate``: its largest :math:`|da/d\bar t|`;
- ``turns``: its frequency content, the number of reversals of its direction (a rise
  followed by a fall or the reverse), counted with a hysteresis of :data:`TURN` so that
  round-off and plateaus do not count. A history of ``n`` pulses turns ``2n - 1`` times; a
  sinusoid of ``f`` cycles over T about ``2f`` times.

The envelope of a trained model is the largest of each over its training histories. An
answer to a history beyond any of them is extrapolation, which no calibration covers: it
is never trusted (:meth:`beyond` gives the reasons, :class:`rom.estimate.trust.ErrorEstimate`
records them), and goes to the FE, or is marked untrusted.
"""

from __future__ import annotations

import numpy as np

TURN = 0.01
"""The hysteresis of a reversal: the activation must move back by this much (of its full
range [0, 1]) from its last extreme for the reversal to count."""
SLACK = 1e-9
"""Relative slack of the comparisons (a training history itself is inside)."""
MEASURES = ("A0", "rate", "turns")


def grid_rate(activation: np.ndarray, times: np.ndarray) -> float:
    """The largest |da/dt̄| of activation samples on a time grid (t̄ = t/T)."""
    s = (times - times[0]) / (times[-1] - times[0])
    return float(np.max(np.abs(np.diff(activation) / np.diff(s)), initial=0.0))


def turns(activation: np.ndarray, hysteresis: float = TURN) -> int:
    """The reversals of direction of ``activation`` (samples), each counted once the history
    has moved back by ``hysteresis`` from its last extreme."""
    a = np.asarray(activation, dtype=float)
    if a.size < 2:
        return 0
    n, d, ext = 0, 0, a[0]  # d: the direction since the last extreme ext (0: none yet)
    for x in a[1:]:
        if d == 0 and abs(x - ext) > hysteresis:
            d, ext = (1 if x > ext else -1), x
        elif d != 0 and d * (x - ext) > 0:
            ext = x
        elif d != 0 and d * (ext - x) > hysteresis:
            n, d, ext = n + 1, -d, x
    return n


def measure(activation: np.ndarray, times: np.ndarray) -> dict[str, float]:
    """``{"A0", "rate", "turns"}`` of one history on its grid."""
    a = np.asarray(activation, dtype=float)
    return {"A0": float(np.max(a)), "rate": grid_rate(a, times), "turns": float(turns(a))}


def envelope(histories) -> dict[str, float]:
    """The envelope of ``histories``, pairs ``(activation, times)``: the largest of each
    measure."""
    ms = [measure(a, t) for a, t in histories]
    return {k: max(m[k] for m in ms) for k in MEASURES}


def beyond(activation: np.ndarray, times: np.ndarray, env: dict) -> list[str]:
    """Why the history lies outside the envelope ``env``, one line per measure it exceeds;
    a measure ``env`` does not record (a model trained before it was measured) is a reason
    too, since nothing then bounds it."""
    m = measure(activation, times)
    out = []
    for k, what in (("A0", "peak activation"), ("rate", "activation rate (per unit t/T)"),
                    ("turns", "reversals of the activation")):
        if k not in env:
            out.append(f"the model records no training maximum of the {what}: retrain it")
        elif m[k] > env[k] * (1 + SLACK) + SLACK:
            out.append(f"{what} {m[k]:.3g} exceeds the training maximum {env[k]:.3g}")
    return out


LENGTH_TURN = 1e-3
"""cm: the hysteresis of a reversal of the grip's motion (far below any length history's
amplitude, far above round-off)."""
LENGTH_MEASURES = ("dL_min", "dL_max", "dL_rate", "dL_turns")
ISOMETRIC_ONLY = ("outside the training: a length history (the model is trained on isometric "
                  "contractions)")
"""The reason a model whose envelope records no length history gives for every answer to one."""


def length_measure(dL: np.ndarray, times: np.ndarray) -> dict[str, float]:
    """``{"dL_min", "dL_max", "dL_rate", "dL_turns"}`` of one length history (ΔL in cm on
    its grid): its extremes, its largest speed |dΔL/dt| (cm/s) and its reversals."""
    x = np.asarray(dL, dtype=float)
    rate = float(np.max(np.abs(np.diff(x) / np.diff(times)), initial=0.0))
    return {"dL_min": float(np.min(x)), "dL_max": float(np.max(x)), "dL_rate": rate,
            "dL_turns": float(turns(x, LENGTH_TURN))}


def length_envelope(histories) -> dict[str, float]:
    """The envelope of length histories, pairs ``(ΔL, times)`` (an isometric one is zeros):
    the smallest ΔL, the largest, the largest speed and the most reversals."""
    ms = [length_measure(x, t) for x, t in histories]
    return {k: (min if k == "dL_min" else max)(m[k] for m in ms) for k in LENGTH_MEASURES}


PASSIVE = ("a passive length history (the activation stays at zero): the model of length "
           "histories is trained and calibrated on active contractions only")
"""The reason such a model gives for a length history without activation: passively
stretched, or (shortening) in compression where a real tendon goes slack, it is never
trained or calibrated on (:func:`rom.training.greedy._score`)."""


def length_beyond(dL, times: np.ndarray, env: dict, activation=None) -> list[str]:
    """Why the length history ``dL`` (None: isometric) lies outside the envelope ``env``:
    :data:`ISOMETRIC_ONLY` for a model trained on none, else one line per measure it
    exceeds, and :data:`PASSIVE` where it moves the grip under an ``activation`` that stays
    at zero."""
    if dL is None:
        return []
    m = length_measure(dL, times)
    moves = not (m["dL_rate"] == 0.0 and m["dL_max"] == m["dL_min"] == 0.0)
    if "dL_rate" not in env:
        return [ISOMETRIC_ONLY] if moves else []
    out = []
    if moves and activation is not None and not np.any(np.asarray(activation) > 0):
        out.append(PASSIVE)
    if m["dL_min"] < env["dL_min"] * (1 + SLACK) - SLACK:
        out.append(f"shortening to ΔL = {m['dL_min']:.3g} cm, beyond the training's "
                   f"{env['dL_min']:.3g} cm")
    if m["dL_max"] > env["dL_max"] * (1 + SLACK) + SLACK:
        out.append(f"lengthening to ΔL = {m['dL_max']:.3g} cm, beyond the training's "
                   f"{env['dL_max']:.3g} cm")
    for k, what in (("dL_rate", "speed of the grip (cm/s)"),
                    ("dL_turns", "reversals of the grip")):
        if m[k] > env[k] * (1 + SLACK) + SLACK:
            out.append(f"{what} {m[k]:.3g} exceeds the training maximum {env[k]:.3g}")
    return out
