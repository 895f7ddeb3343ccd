"""The model configuration: one TOML file holds every constant and [choice] of the model."""

from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

DEFAULT_CONFIG = "default.toml"
UNHASHED = ("rom", "length")
"""Tables that change no result of the full model (left out of its hash)."""


def default_config() -> dict[str, Any]:
    """The shipped default configuration (``fullfe/data/default.toml``)."""
    text = resources.files("fullfe.data").joinpath(DEFAULT_CONFIG).read_text()
    return tomllib.loads(text)


def merge(base: dict[str, Any], override: dict[str, Any], path: str = "") -> dict[str, Any]:
    """Deep-merge ``override`` into a copy of ``base``; unknown keys are an error."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        where = f"{path}.{key}" if path else key
        if key not in out:
            raise ValueError(f"unknown configuration key '{where}'; allowed: {sorted(out)}")
        if isinstance(out[key], dict):
            if not isinstance(value, dict):
                raise ValueError(f"configuration '{where}' must be a table, got {value!r}")
            out[key] = merge(out[key], value, where)
        else:
            out[key] = value
    return out


def load_config(path: str | Path | None = None, **overrides: Any) -> dict[str, Any]:
    """Load the default configuration, then a user's TOML file over it, then keyword overrides.

    A user file need only name what it changes: ``[fibre]\\nsigma_max = 25.0``.
    """
    cfg = default_config()
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"configuration file '{path}' does not exist")
        try:
            user = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"configuration file '{path}' is not valid TOML: {err}") from err
        cfg = merge(cfg, user)
    if overrides:
        cfg = merge(cfg, overrides)
    return cfg


def config_hash(cfg: dict[str, Any]) -> str:
    """A short stable hash of a configuration (sorted JSON), recorded with every output.

    The ``rom`` table configures the reduced model only, not the full one, and the ``length``
    table only bounds what a length history may ask, so both are left out: changing them
    changes no result of the full model.
    """
    cfg = {k: v for k, v in cfg.items() if k not in UNHASHED}
    blob = json.dumps(cfg, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def require(table: dict[str, Any], key: str, where: str) -> Any:
    """``table[key]`` or a clear error naming the missing constant."""
    if key not in table:
        raise ValueError(f"missing constant '{where}.{key}' in the configuration")
    return table[key]
