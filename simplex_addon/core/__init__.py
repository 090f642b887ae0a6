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
