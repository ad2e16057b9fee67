"""Flow cases: one module per flow, each a frozen dataclass implementing :class:`FlowCase`.

Every case registers itself in :data:`GEOMETRIES`; the CLI, the dataset reader, the sweeps and the plots read
the facts they need (interval, coordinate, labels, walls) from the case class. Every module of this folder is
imported here, so adding a flow is one file: its class registers itself and appears everywhere.
"""

import importlib as _importlib
import os as _os

from .base import GEOMETRIES, Drive, FlowCase, FluidityBC, Kinematics, register_geometry
from .annular import AnnularShear
from .planar import PlanarShear
from .chute import VerticalChute
from .stress_field import StressField
from .incline import InclinedLayer

__all__ = ["FlowCase", "FluidityBC", "Drive", "Kinematics", "GEOMETRIES", "register_geometry",
           "AnnularShear", "PlanarShear", "VerticalChute", "StressField", "InclinedLayer"]

# any other flow module dropped into this folder registers itself on import (listed with os, not pkgutil,
# which would import inspect: ~10 ms of `ngflow --help`)
for _name in sorted(_os.listdir(_os.path.dirname(__file__))):
    if _name.endswith(".py") and not _name.startswith("_"):
        _importlib.import_module(f".{_name[:-3]}", __name__)
