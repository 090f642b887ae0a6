"""Pure core of the simplex mesh add-on: numpy, scipy and trimesh only, never bpy.

The public names, by task (each group's module holds the details):

- **structure** (:mod:`.mesh`, :mod:`.errors`): the mesh and the errors every call raises;
- **conversion** (:mod:`.convert`, :mod:`.repair`): triangles to simplex meshes and back;
- **geometry** (:mod:`.geometry`): each node's parameters, areas and volumes;
- **deformation** (:mod:`.solver`, :mod:`.shape_memory`): the explicit scheme, its targets and rest shapes;
- **fitting** (:mod:`.fitting`): data forces, targets, schedules;
- **topology** (:mod:`.topology`, :mod:`.transform`): T1-T6, recorded transformations, adaptation;
- **contours** (:mod:`.contours`): closed curves of nodes, their forces and boundary conditions;
- **metamorphosis** (:mod:`.morph`; across structures :mod:`.metamorphosis`) and **joints** (:mod:`.joints`).

The mathematics, with the section numbers the code cites, is in ``docs/MATH.md``.
"""

from .contours import (
    Contour,
    ContourError,
    ContourParams,
    TangentConstraint,
    contour_extra_force,
    contour_force,
    contour_from_control_points,
    contour_from_level,
    contour_from_loop,
    contour_from_nodes,
    contour_from_plane,
    curvature_constraint,
    curve_targets,
    enclosed_face,
    end_contour_specs,
    face_band_boundaries,
    install_contours,
    interpolate_closed_curve,
    isoperimetric_ratio,
    limb_direction,
    mark_enclosed_end,
    newell_normal,
    order_loop,
    relax_contour,
    remap_contours,
    rigid_motion,
    ring_curvature_target,
    rotation_matrix,
    tangent_angles,
    tangent_constraint,
    validate_contour,
    validate_contours,
)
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
from .errors import (
    DivergenceError,
    InsideOutError,
    MeshInputError,
    ParameterError,
    PlanError,
    SimplexError,
    TopologyError,
)
from .fitting import (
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
from .geometry import (
    LocalGeometry,
    component_volumes,
    curvature_colors,
    height_from_angle,
    local_geometry,
    mesh_area,
    mesh_volume,
)
from .intersect import SelfIntersections, mesh_self_intersections, triangle_self_intersections
from .joints import (
    Joint,
    JointRegions,
    JointRig,
    articulation_angle,
    axis_vertices_along,
    joint_bone,
    joint_regions,
    pose_joints,
    propose_axis_vertices,
)
from .mesh import MeshCounts, SimplexMesh
from .metamorphosis import MorphPlan, plan_morph, surface_distances
from .morph import HOLDS, Morph, MorphResult, morph, shape_distance, similarity_deviation
from .repair import RepairReport, repair_triangles
from .solver import (
    RestShape,
    RunResult,
    Solver,
    SolverParams,
    StepInfo,
    averaging_matrix,
    capture_rest_shape,
    relax,
)
from .topology import IdMap, MeshEditor, Operation, Transformation, apply_transformation, fill_created
from .transform import adapt, adapt_resolution, refinement_criterion

#: The public names, grouped by task.
__all__ = [
    # structure
    "SimplexMesh",
    "MeshCounts",
    "SimplexError",
    "MeshInputError",
    "ParameterError",
    "TopologyError",
    "DivergenceError",
    "InsideOutError",
    "PlanError",
    # conversion
    "from_triangles",
    "from_polygons",
    "to_triangles",
    "to_triangulation",
    "to_polygons",
    "to_polygon_edges",
    "triangulate_polygons",
    "face_centers",
    "DualInfo",
    "CENTER_METHODS",
    "PLACEMENTS",
    "repair_triangles",
    "RepairReport",
    # geometry
    "local_geometry",
    "LocalGeometry",
    "height_from_angle",
    "mesh_area",
    "mesh_volume",
    "component_volumes",
    "curvature_colors",
    # deformation
    "Solver",
    "SolverParams",
    "StepInfo",
    "RunResult",
    "relax",
    "RestShape",
    "capture_rest_shape",
    "averaging_matrix",
    # fitting
    "fit",
    "FitResult",
    "FitStage",
    "DataForce",
    "MeshTarget",
    "PointCloudTarget",
    "initial_mesh",
    "transfer_to_finer",
    "load_points",
    "load_range_scans",
    "load_target_mesh",
    "closest_points_on_triangles",
    # topology
    "MeshEditor",
    "Operation",
    "IdMap",
    "Transformation",
    "apply_transformation",
    "adapt",
    "adapt_resolution",
    "refinement_criterion",
    "fill_created",
    # contours
    "Contour",
    "ContourError",
    "ContourParams",
    "TangentConstraint",
    "contour_from_nodes",
    "contour_from_loop",
    "contour_from_plane",
    "contour_from_control_points",
    "contour_from_level",
    "face_band_boundaries",
    "limb_direction",
    "validate_contour",
    "validate_contours",
    "contour_force",
    "contour_extra_force",
    "relax_contour",
    "curve_targets",
    "curvature_constraint",
    "tangent_constraint",
    "ring_curvature_target",
    "end_contour_specs",
    "install_contours",
    "enclosed_face",
    "mark_enclosed_end",
    "interpolate_closed_curve",
    "isoperimetric_ratio",
    "rigid_motion",
    "rotation_matrix",
    "order_loop",
    "newell_normal",
    "tangent_angles",
    "remap_contours",
    # metamorphosis
    "morph",
    "Morph",
    "MorphResult",
    "HOLDS",
    "shape_distance",
    "similarity_deviation",
    "plan_morph",
    "MorphPlan",
    "surface_distances",
    "mesh_self_intersections",
    "triangle_self_intersections",
    "SelfIntersections",
    # joints
    "Joint",
    "JointRegions",
    "pose_joints",
    "joint_regions",
    "joint_bone",
    "JointRig",
    "articulation_angle",
    "propose_axis_vertices",
    "axis_vertices_along",
]
