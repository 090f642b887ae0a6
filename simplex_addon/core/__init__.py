"""Pure core of the simplex mesh add-on: numpy, scipy and trimesh only, never bpy."""

from .convert import (
    CENTER_METHODS,
    PLACEMENTS,
    DualInfo,
    face_centers,
    from_polygons,
    from_triangles,
    to_polygon_edges,
    to_polygons,
    to_triangles,
    to_triangulation,
    triangulate_polygons,
)
from .errors import MeshInputError, ParameterError, SimplexError, TopologyError
from .geometry import (
    LocalGeometry,
    component_volumes,
    height_from_angle,
    local_geometry,
    mesh_area,
    mesh_volume,
)
from .mesh import MeshCounts, SimplexMesh

__all__ = [
    "CENTER_METHODS",
    "PLACEMENTS",
    "DualInfo",
    "LocalGeometry",
    "MeshCounts",
    "MeshInputError",
    "ParameterError",
    "SimplexError",
    "SimplexMesh",
    "TopologyError",
    "component_volumes",
    "face_centers",
    "from_polygons",
    "from_triangles",
    "height_from_angle",
    "local_geometry",
    "mesh_area",
    "mesh_volume",
    "to_polygon_edges",
    "to_polygons",
    "to_triangles",
    "to_triangulation",
    "triangulate_polygons",
]

from .repair import RepairReport, repair_triangles  # noqa: E402

__all__ += ["RepairReport", "repair_triangles"]
from .solver import RestShape, RunResult, Solver, SolverParams, StepInfo, averaging_matrix, capture_rest_shape, relax  # noqa: E402
from .fitting import (  # noqa: E402
    DataForce,
    FitResult,
    FitStage,
    MeshTarget,
    PointCloudTarget,
    closest_points_on_triangles,
    fit,
    initial_mesh,
    load_points,
    load_range_scans,
    load_target_mesh,
    transfer_to_finer,
)

__all__ += ["RestShape", "RunResult", "Solver", "SolverParams", "StepInfo", "averaging_matrix", "capture_rest_shape", "relax"]
__all__ += ["DataForce", "FitResult", "FitStage", "MeshTarget", "PointCloudTarget", "closest_points_on_triangles", "fit",
            "initial_mesh", "load_points", "load_range_scans", "load_target_mesh", "transfer_to_finer"]
# topology operators, recorded transformations, contours (issue 4)
from .topology import IdMap, MeshEditor, Operation  # noqa: E402
from .transform import Transformation, adapt, adapt_resolution, apply_transformation, refinement_criterion  # noqa: E402
from .contours import (  # noqa: E402
    Contour,
    ContourError,
    ContourParams,
    TangentConstraint,
    contour_extra_force,
    contour_force,
    end_contour_specs,
    install_contours,
    contour_from_control_points,
    contour_from_loop,
    contour_from_nodes,
    contour_from_plane,
    curvature_constraint,
    ring_curvature_target,
    curve_targets,
    enclosed_face,
    interpolate_closed_curve,
    isoperimetric_ratio,
    mark_enclosed_end,
    relax_contour,
    rigid_motion,
    rotation_matrix,
    tangent_constraint,
    validate_contour,
    validate_contours,
)

__all__ += ["IdMap", "MeshEditor", "Operation", "Transformation", "adapt", "adapt_resolution", "apply_transformation",
            "refinement_criterion", "Contour", "ContourError", "ContourParams", "TangentConstraint",
            "contour_extra_force", "contour_force", "end_contour_specs", "install_contours", "contour_from_control_points", "contour_from_loop",
            "contour_from_nodes", "contour_from_plane", "curvature_constraint", "ring_curvature_target", "curve_targets", "enclosed_face",
            "interpolate_closed_curve", "isoperimetric_ratio", "mark_enclosed_end", "relax_contour", "rigid_motion",
            "rotation_matrix", "tangent_constraint", "validate_contour", "validate_contours"]
from .morph import HOLDS, Morph, MorphResult, morph, shape_distance, similarity_deviation  # noqa: E402

__all__ += ["HOLDS", "Morph", "MorphResult", "morph", "shape_distance", "similarity_deviation"]
from .joints import Joint, JointRegions, joint_bone, joint_regions, pose_joints  # noqa: E402

__all__ += ["Joint", "JointRegions", "joint_bone", "joint_regions", "pose_joints"]
