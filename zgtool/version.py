"""The package version, apart from the package face so low floors can name it without a cycle."""

__version__ = "0.1.0"
