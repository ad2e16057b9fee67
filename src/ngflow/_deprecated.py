"""Old module paths kept importable: each re-exports its new home and warns once on import."""

from __future__ import annotations

import warnings


def moved(old: str, new: str) -> None:
    """Warn that module ``old`` now lives at ``new``."""
    warnings.warn(f"{old} has moved to {new}; import it from there (or from ngflow)", DeprecationWarning,
                  stacklevel=3)
