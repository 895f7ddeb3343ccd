"""The package's version, read once from its installed metadata (the one place:
``pyproject.toml``). Its own module, imported on first use of ``fullfe.__version__``, since
reading the metadata costs a query's process tens of milliseconds."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("pennate")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"
