"""The package version, written once: ``terl.__version__`` re-exports it and
``pyproject.toml`` reads it (``[tool.setuptools.dynamic]``)."""

__version__ = "0.1.0"
