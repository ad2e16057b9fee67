"""Input and output: atomic writes, the dataset format (CSV + TOML sidecar) and its readers."""

from .atomic import current_umask, write_atomic, write_files

__all__ = ["write_atomic", "write_files", "current_umask"]
