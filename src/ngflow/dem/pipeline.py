"""From a DEM case's dumps to its datasets: the coarse-graining and the dataset writer each geometry needs.

Strips across the flow for the planar cells and the chute (:mod:`ngflow.dem.coarse`), rings or cylindrical
shells for the annulus (:mod:`ngflow.dem.polar`); ``ngflow dem run`` calls these two.
"""

from __future__ import annotations

from .coarse import Profiles, coarse_grain, write_slab_datasets
from .polar import coarse_grain_polar, write_annular_datasets

__all__ = ["coarse_grain_case", "write_profile_datasets"]


def coarse_grain_case(case, frames) -> Profiles:
    """The profiles of a case's dumps with its averaging settings: strips across the flow
    (:func:`ngflow.dem.coarse.coarse_grain`) or, for the annulus, rings or cylindrical shells
    (:func:`ngflow.dem.polar.coarse_grain_polar`)."""
    options = {"bin_width": case.bin_width, "blocks": case.average_blocks, "pressure_unit": case.wall_pressure}
    if case.geometry == "annular":
        return coarse_grain_polar(frames, dimension=case.dimension, **options)
    return coarse_grain(frames, case.flow_axis, dimension=case.dimension, **options)


def write_profile_datasets(profiles: Profiles, case, folder, provenance: dict, *, exclude_walls: float = 2.0) -> list:
    """Write the datasets of a case's profiles into ``folder`` (which must exist); return the TOML paths:
    :func:`ngflow.dem.coarse.write_slab_datasets` (planar cells, chute) or
    :func:`ngflow.dem.polar.write_annular_datasets` (annulus), which say what each writes."""
    writer = write_annular_datasets if case.geometry == "annular" else write_slab_datasets
    return writer(profiles, case, folder, provenance, exclude_walls=exclude_walls)
