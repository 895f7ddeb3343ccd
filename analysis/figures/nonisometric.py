"""The beyond-isometric study's figure (``pennate study nonisometric``), in the style of the
paper's and of the muscle-mechanics literature.

(a) Work loops: force against the complex's length for the k = 10 profiles, one per level
(the loop's area is the net work; counter-clockwise, with length on x: net work done by the
muscle, -∮F dL > 0).
(b) The force in time at A0 = 1 (k = 10) under each contraction.
(c) r_s(force, p), the mean over the RoIs A-E, per profile and contraction.
(d) The smallest r_s(force, strain) over the RoIs and strains, per profile and contraction
(the paper's claim 4 is +1 everywhere).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.figures.style import FAMILY_COLOUR, new_figure, save

CONTRACTION_STYLE = {"isometric": "-", "shortening": "--", "lengthening": "-.", "work loop": ":"}


def nonisometric_figure(histories: dict, lengths: dict, rs: dict, stem: Path) -> list[Path]:
    """``histories[(contraction, profile)]``: a History; ``lengths[(contraction, profile)]``:
    the complex's length (cm) at its times; ``rs[(contraction, profile)]``: ``(mean r_s(force,
    p), min r_s(force, strain))``. Saved as ``stem`` .png and .pdf."""
    fig = new_figure(11.0, 8.0)
    ax = fig.subplots(2, 2)
    loops = sorted(k[1] for k in histories if k[0] == "work loop" and k[1].startswith("NL10"))
    for i, name in enumerate(loops):
        h = histories[("work loop", name)]
        ax[0, 0].plot(lengths[("work loop", name)][1:], h.force[1:],
                      color=FAMILY_COLOUR["NL10"], alpha=0.4 + 0.6 * (i + 1) / len(loops),
                      label=name)
    ax[0, 0].set(xlabel="muscle-tendon length (cm)", ylabel="force (N)",
                 title="(a) work loops, k = 10")
    ax[0, 0].legend(fontsize=8)
    top = max((k[1] for k in histories if k[1].startswith("NL10")), default=None,
              key=lambda n: float(n.split("_A")[1]))
    for c, style in CONTRACTION_STYLE.items():
        if (c, top) in histories:
            h = histories[(c, top)]
            ax[0, 1].plot(h.times, h.force, style, color="k", label=c)
    ax[0, 1].set(xlabel="t (s)", ylabel="force (N)", title=f"(b) {top}: force in time")
    ax[0, 1].legend(fontsize=8)
    order = {"L": 0, "NL5": 1, "NL10": 2}
    names = sorted({k[1] for k in rs}, key=lambda n: (order.get(n.split("_A")[0], 3),
                                                      float(n.split("_A")[1])))
    x = np.arange(len(names))
    width = 0.8 / len(CONTRACTION_STYLE)
    for j, c in enumerate(CONTRACTION_STYLE):
        for panel, idx, title in ((ax[1, 0], 0, "(c) mean r_s(force, p) over A-E"),
                                  (ax[1, 1], 1, "(d) smallest r_s(force, strain)")):
            vals = [rs.get((c, n), (np.nan, np.nan))[idx] for n in names]
            panel.bar(x + (j - 1.5) * width, vals, width, label=c,
                      color=["#4d4d4d", "#2166ac", "#b2182b", "#4daf4a"][j])
            panel.set(title=title, ylim=(-1.05, 1.05))
            panel.set_xticks(x, names, rotation=60, fontsize=7)
            panel.axhline(0.0, color="k", lw=0.5)
    ax[1, 0].legend(fontsize=7, ncol=2)
    return save(fig, stem)
