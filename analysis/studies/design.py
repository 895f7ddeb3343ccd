"""The variants of a robustness study: ``--vary KEY=V1,V2,...`` and a design over them.

A variant is the base configuration with some scalar keys changed (``geometry.fibre_length``,
``fibre.sigma_max``, ``roi.radius``, ...). Two designs:

- ``oat``: one at a time. The base configuration, then one variant per listed value of each
  key, with every other key at its base value (a value equal to the base is skipped).
- ``lhs:N``: a Latin hypercube of ``N`` variants over the ranges ``KEY=LOW,HIGH``
  (:class:`scipy.stats.qmc.LatinHypercube`, seeded, so the design is reproducible), plus the
  base configuration as the reference.

Every key and value is checked here and every variant's model is built before anything runs
(:func:`check_variants`), so that a typo is one clear error, not a failed study.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from typing import Any

from fullfe.base.config import config_hash, merge

DEFAULT_VARY = ("geometry.fibre_length=2.5,3.5", "geometry.aponeurosis_length=5.0,7.0",
                "geometry.strip_width=0.2,0.4", "geometry.tendon_length=1.5,2.5",
                "fibre.sigma_max=25.0,35.0")
"""The default study: the geometry [choice]s and sigma_max, each a little below and above."""
NOT_VARIED = {"rom": "configures the reduced model, not the FE results",
              "mesh": "is a discretisation, not a model choice (see the mesh convergence study)",
              "time": "is a discretisation, not a model choice"}


@dataclass(frozen=True)
class Variant:
    """One configuration of the study: ``settings`` (key -> value) over the base."""

    settings: dict[str, Any]
    cfg: dict[str, Any]

    @property
    def hash(self) -> str:
        return config_hash(self.cfg)

    @property
    def label(self) -> str:
        """``'default'`` or ``'key=value, ...'``."""
        return ", ".join(f"{k}={_show(v)}" for k, v in self.settings.items()) or "default"


def _show(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def parse_vary(specs: list[str] | tuple[str, ...]) -> dict[str, list]:
    """``['KEY=V1,V2', ...]`` -> ``{KEY: [V1, V2]}``; values are TOML literals (numbers,
    ``true``/``false``)."""
    vary: dict[str, list] = {}
    for spec in specs:
        key, sep, text = spec.partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise ValueError(f"--vary expects KEY=V1,V2,..., got {spec!r}")
        if key in vary:
            raise ValueError(f"--vary names '{key}' twice")
        try:
            values = tomllib.loads(f"v = [{text}]")["v"]
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"--vary {spec!r}: the values must be numbers or true/false, "
                             f"separated by commas ({err})") from err
        vary[key] = values
    return vary


def base_value(base: dict[str, Any], key: str):
    """The base configuration's value of ``'table.name'``; a clear error for a key that
    does not exist or is not a scalar this study can vary."""
    table, dot, name = key.partition(".")
    if not dot or table not in base or not isinstance(base[table], dict):
        raise ValueError(f"--vary: unknown configuration key '{key}': give 'table.name', "
                         f"tables: {', '.join(sorted(base))}")
    if table in NOT_VARIED:
        raise ValueError(f"--vary: '{key}' cannot be varied: [{table}] {NOT_VARIED[table]}")
    if name not in base[table]:
        raise ValueError(f"--vary: unknown configuration key '{key}'; in [{table}]: "
                         f"{', '.join(sorted(base[table]))}")
    value = base[table][name]
    if isinstance(value, list | dict):
        raise ValueError(f"--vary: '{key}' is a {type(value).__name__}, not a number: vary "
                         "scalar keys only")
    return value


def coerce(key: str, value, like):
    """``value`` with the type of the base value ``like`` (an int key takes whole numbers)."""
    if isinstance(like, bool) or isinstance(value, bool):
        if not (isinstance(like, bool) and isinstance(value, bool)):
            raise ValueError(f"--vary: '{key}' takes {type(like).__name__} values, got {value!r}")
        return value
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"--vary: '{key}' takes finite numbers, got {value!r}")
    if isinstance(like, int):
        if value != int(value):
            raise ValueError(f"--vary: '{key}' takes whole numbers, got {value!r}")
        return int(value)
    return float(value)


def variant(base: dict[str, Any], settings: dict[str, Any]) -> Variant:
    """The base configuration with ``settings`` (``'table.name'`` -> value) applied."""
    override: dict[str, dict] = {}
    for key, value in settings.items():
        table, _, name = key.partition(".")
        override.setdefault(table, {})[name] = value
    return Variant(dict(settings), merge(base, override))


def oat_design(base: dict[str, Any], vary: dict[str, list]) -> list[Variant]:
    """The base configuration, then each value of each key alone."""
    out = [variant(base, {})]
    for key, values in vary.items():
        like = base_value(base, key)
        for v in dict.fromkeys(coerce(key, x, like) for x in values):
            if v != like:
                out.append(variant(base, {key: v}))
    return out


def lhs_design(base: dict[str, Any], vary: dict[str, list], n: int, seed: int = 0
               ) -> list[Variant]:
    """The base configuration and ``n`` Latin-hypercube samples of the ranges in ``vary``
    (each key ``LOW,HIGH``)."""
    from scipy.stats import qmc

    lows, highs, likes = [], [], []
    for key, values in vary.items():
        like = base_value(base, key)
        if isinstance(like, bool) or len(values) != 2:
            raise ValueError(f"--design lhs: give each key a numeric range KEY=LOW,HIGH, got "
                             f"{key}={','.join(map(str, values))}")
        lo, hi = (coerce(key, v, like) for v in values)
        if not lo < hi:
            raise ValueError(f"--design lhs: '{key}' needs LOW < HIGH, got {lo}, {hi}")
        lows.append(lo)
        highs.append(hi)
        likes.append(like)
    sample = qmc.scale(qmc.LatinHypercube(d=len(vary), seed=seed).random(n), lows, highs)
    out = [variant(base, {})]
    for row in sample:
        out.append(variant(base, {k: (round(float(x)) if isinstance(like, int) else float(x))
                                  for k, x, like in zip(vary, row, likes, strict=True)}))
    return out


def design(base: dict[str, Any], vary: dict[str, list], spec: str = "oat", seed: int = 0
           ) -> list[Variant]:
    """The variants of ``spec`` (``'oat'`` or ``'lhs:N'``), duplicates removed."""
    if not vary:
        raise ValueError("--vary: give at least one KEY=V1,V2,...")
    for key in vary:
        base_value(base, key)
    kind, _, n = spec.partition(":")
    if kind == "oat" and not n:
        variants = oat_design(base, vary)
    elif kind == "lhs" and n.isdigit() and int(n) >= 1:
        variants = lhs_design(base, vary, int(n), seed)
    else:
        raise ValueError(f"--design must be 'oat' or 'lhs:N' (N >= 1), got {spec!r}")
    return list({v.hash: v for v in variants}.values())


def check_variants(variants: list[Variant]) -> None:
    """Build every variant's model: a value the model refuses is an error that names the
    variant, before any profile runs."""
    from fullfe.muscle.model import build_model

    for v in variants:
        try:
            build_model(v.cfg)
        except ValueError as err:
            raise ValueError(f"--vary {v.label}: {err}") from err
