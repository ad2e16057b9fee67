"""Reproductions of published results: the figures of Kamrin & Koval (2012)."""

from .paper import compute_paper

__all__ = ["compute_paper"]
