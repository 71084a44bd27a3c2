"""The package version, the one place (read by ``pyproject.toml`` and ``bimanual.__version__``)."""

__version__ = "0.1.0"
