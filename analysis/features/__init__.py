"""Features of a step (section 2 of the paper): the trajectory shape context, the VFH
baseline and the trajectory-only ablation, as scikit-learn transformers over StepSample."""

from knotlog.analysis.features.normals import estimate_normals
from knotlog.analysis.features.samples import StepSample, Trajectory
from knotlog.analysis.features.shape_context import (
    ShapeContextBins,
    point_densities,
    shape_contexts,
)
from knotlog.analysis.features.transformers import (
    TrajectoryOnly,
    TrajectoryShapeContext,
    VFHBaseline,
)
from knotlog.analysis.features.vfh import N_VFH, vfh

__all__ = [
    "N_VFH",
    "ShapeContextBins",
    "StepSample",
    "Trajectory",
    "TrajectoryOnly",
    "TrajectoryShapeContext",
    "VFHBaseline",
    "estimate_normals",
    "point_densities",
    "shape_contexts",
    "vfh",
]
