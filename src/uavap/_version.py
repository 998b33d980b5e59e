"""The version of uavap (read by pyproject.toml; no importlib.metadata at start-up)."""

__version__ = "0.1.0"
