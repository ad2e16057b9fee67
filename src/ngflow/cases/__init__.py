"""Flow cases: one module per flow, each a frozen dataclass implementing :class:`FlowCase`.

Every case registers itself in :data:`GEOMETRIES`; the CLI, the dataset reader and the plots read the
facts they need (interval, coordinate, labels, walls) from the case class, so adding a flow is one file.
"""

from .base import GEOMETRIES, Drive, FlowCase, FluidityBC, Kinematics, register_geometry
from .annular import AnnularShear
from .planar import PlanarShear
from .chute import VerticalChute
from .stress_field import StressField
from .incline import InclinedLayer

__all__ = ["FlowCase", "FluidityBC", "Drive", "Kinematics", "GEOMETRIES", "register_geometry",
           "AnnularShear", "PlanarShear", "VerticalChute", "StressField", "InclinedLayer"]
