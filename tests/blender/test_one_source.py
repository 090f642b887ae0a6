"""One source for each fact in the Blender half: the stored names, the solver settings, the error report."""

from __future__ import annotations

import dataclasses

import bpy
import pytest
from blender_helpers import add_mesh_object, icosphere, simplex_ball

import simplex_addon.core as core
from simplex_addon import operators
from simplex_addon.operators import store
from simplex_addon.operators.base import SimplexOperator
from simplex_addon.operators.props import settings as settings_props
from simplex_addon.operators.props import solver as solver_props


# ------------------------------------------------------------------------------ store
def test_every_stored_name_is_declared_once_with_its_own_value():
    names = {k: v for k, v in vars(store).items() if k.isupper() and isinstance(v, str)}
    assert len(names) > 25  # the names of the properties, attributes, groups and keys
    by_value = {}
    for k, v in names.items():
        by_value.setdefault(v, []).append(k)
    shared = {v: ks for v, ks in by_value.items() if len(ks) > 1}
    assert not shared, f"two names for one stored value: {shared}"
    assert store.BAKE_PREFIXES == (store.BAKE_PREFIX, store.MORPH_PREFIX, store.JOINT_PREFIX)


def test_the_modules_that_used_to_declare_the_names_hand_on_the_same_objects():
    from simplex_addon.operators import bake, bridge
    from simplex_addon.operators.ops import contours, joints, topology

    assert bridge.PROP_MARK is store.PROP_MARK and bridge.ATTR_REST_POSITION is store.ATTR_REST_POSITION
    assert contours.PROP_CONTOURS is store.PROP_CONTOURS and contours.load_contours is store.load_contours
    assert joints.PROP_ARMATURE is store.PROP_ARMATURE and joints.LIVE_ATTR is store.LIVE_ATTR
    assert topology.PROP_LOG is store.PROP_LOG and topology.load_log is store.load_log
    assert bake.SEGMENTS_PROP is store.SEGMENTS_PROP


# ------------------------------------------------------------------------------ solver settings
def test_the_solver_settings_take_defaults_ranges_and_choices_from_solver_params():
    rna = solver_props.SIMPLEX_PG_solver.bl_rna.properties
    fields = {f.name: f for f in dataclasses.fields(core.SolverParams)}
    assert set(solver_props.SOLVER_WORDS) <= set(fields)
    for name in solver_props.SOLVER_WORDS:
        f, p = fields[name], rna[name]
        if p.type == "ENUM":
            assert p.default == f.default and tuple(p.enum_items.keys()) == tuple(f.metadata["choices"]), name
            continue
        lo, hi = f.metadata["range"]
        assert p.default == pytest.approx(f.default, rel=1e-6), name
        assert p.hard_max == pytest.approx(hi, rel=1e-6), name
        assert p.hard_min == pytest.approx(f.metadata.get("least", lo), rel=1e-6), name
    # and the settings of a new object build the core's default parameters
    obj = simplex_ball(1)
    got, want = solver_props.solver_params(getattr(obj, store.SOLVER_ATTR)), core.SolverParams()
    for name in solver_props.SOLVER_WORDS:  # (Blender keeps floats in float32)
        w = getattr(want, name)
        assert getattr(got, name) == (w if isinstance(w, str) else pytest.approx(w, rel=1e-6)), name


def test_the_least_value_the_ui_offers_is_one_the_core_accepts():
    obj = simplex_ball(1)
    s = getattr(obj, store.SOLVER_ATTR)
    for name in solver_props.SOLVER_WORDS:
        p = s.bl_rna.properties[name]
        if p.type != "ENUM":
            setattr(s, name, p.hard_min)
    solver_props.solver_params(s)


# ------------------------------------------------------------------------------ SimplexOperator
class _Recorder(SimplexOperator):
    """The mixin on a plain object (reports collected)."""

    bl_label = "Test"

    def __init__(self, error=None):
        self.error, self.reports = error, []

    def report(self, kind, text):
        self.reports.append((set(kind), text))

    def run(self, context):
        if self.error is not None:
            raise self.error
        return {"FINISHED"}


def test_the_mixin_turns_a_core_error_into_one_report_and_lets_other_errors_through():
    add_mesh_object("Ball", *icosphere(0))
    assert _Recorder().execute(bpy.context) == {"FINISHED"}
    op = _Recorder(core.ParameterError("gamma must be in [0, 1]; got 2"))
    assert op.execute(bpy.context) == {"CANCELLED"}
    assert op.reports == [({"ERROR"}, "Cannot run Test on 'Ball': gamma must be in [0, 1]; got 2")]
    with pytest.raises(ZeroDivisionError):  # a bug is not reported as a user error
        _Recorder(ZeroDivisionError()).execute(bpy.context)


def test_every_operator_with_the_mixin_runs_its_own_code_and_the_mixin_is_not_registered():
    assert not issubclass(SimplexOperator, bpy.types.Operator)
    users = [c for c in operators.classes if issubclass(c, SimplexOperator)]
    assert len(users) >= 20
    for cls in users:
        execute = next(k for k in cls.__mro__ if "execute" in vars(k))
        run = next(k for k in cls.__mro__ if "run" in vars(k))
        assert execute is not SimplexOperator or run is not SimplexOperator, cls.__name__
    # a registered operator reports through it: Refresh of a mesh that is not a simplex mesh
    add_mesh_object("Tris", *icosphere(1))
    with pytest.raises(RuntimeError, match="'Tris' is not a simplex mesh: "):
        bpy.ops.object.simplex_refresh()


# ------------------------------------------------------------------------------ options declared once
def _rna_signature(rna, name):
    p = rna.properties[name]
    items = tuple((i.identifier, i.name, i.description) for i in p.enum_items) if p.type == "ENUM" else ()
    return p.type, p.name, p.description, getattr(p, "default", None), items


@pytest.mark.parametrize(
    "operator, pairs",
    [
        (
            "simplex_to_triangles",
            {"triangles_method": "method", "fan_centers": "fan_centers", "dual_centers": "dual_centers"},
        ),
        ("simplex_convert", {name: name for name in settings_props.CONVERT_OPTIONS}),
    ],
)
def test_the_panels_options_and_the_operators_are_one_declaration(operator, pairs):
    scene_rna = bpy.context.scene.simplex_settings.bl_rna
    op_rna = getattr(bpy.ops.object, operator).get_rna_type()
    for scene_name, op_name in pairs.items():
        assert _rna_signature(scene_rna, scene_name) == _rna_signature(op_rna, op_name), (scene_name, op_name)


def test_the_fit_settings_take_defaults_and_ranges_from_the_data_force():
    import inspect

    from simplex_addon.core.fitting import DATA_FORCE_PARAMS, DataForce, FitStage

    rna = solver_props.SIMPLEX_PG_solver.bl_rna
    sig = inspect.signature(DataForce).parameters
    stage = {f.name: f.default for f in dataclasses.fields(FitStage)}
    for setting, (core_name, *_rest) in solver_props.FIT_WORDS.items():
        default, lo, hi = DATA_FORCE_PARAMS[core_name]
        # the core's own defaults agree with the table, and the setting takes them
        assert sig[core_name].default == default == stage[core_name], core_name
        p = rna.properties[setting]
        assert p.default == pytest.approx(default) and p.hard_min >= lo - 1e-7, setting
        assert p.hard_max <= hi + 1e-7 or hi >= 1e6, setting
        # the least value the panel offers is one the core accepts
        core.fitting._check_range(core_name, float(p.hard_min), lo, hi)
