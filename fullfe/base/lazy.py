"""A package's public names, imported on first use (PEP 562): one helper for every package
that exports names from its modules without importing them (so that ``pennate --help`` and a
query do not import JAX or the training)."""

from __future__ import annotations

from importlib import import_module


def lazy_exports(package: dict, where: dict[str, str]):
    """``(__getattr__, __dir__)`` for the package whose ``globals()`` are ``package``: each
    name of ``where`` is looked up in the module ``where[name]`` (absolute) on first use and
    kept."""
    name = package["__name__"]

    def __getattr__(attr: str):
        if attr not in where:
            raise AttributeError(f"module {name!r} has no attribute {attr!r}")
        value = getattr(import_module(where[attr]), attr)
        package[attr] = value
        return value

    def __dir__():
        return sorted(set(package) | set(where))

    return __getattr__, __dir__
