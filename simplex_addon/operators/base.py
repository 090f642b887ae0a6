"""What every operator of the add-on shares: the polls and the one place a core error becomes a report."""

from __future__ import annotations

from .. import core
from . import bridge

__all__ = ["SimplexOperator", "poll_mesh_object", "poll_simplex_object"]


def poll_mesh_object(cls, context) -> bool:
    """Shared poll: an active mesh object in Object Mode, else a message saying what is missing."""
    obj = context.active_object
    if obj is None:
        cls.poll_message_set("No active object: select a mesh object")
        return False
    if obj.type != "MESH":
        cls.poll_message_set(f"Active object {obj.name!r} is a {obj.type.lower()}, not a mesh")
        return False
    if context.mode != "OBJECT":
        cls.poll_message_set("Switch to Object Mode first")
        return False
    return True


def poll_simplex_object(cls, context, edit_ok: bool = True) -> bool:
    """An active simplex-mesh object in Object Mode (or Edit Mode when ``edit_ok``)."""
    obj = context.active_object
    if obj is None:
        cls.poll_message_set("No active object: select a simplex mesh")
        return False
    if obj.type != "MESH":
        cls.poll_message_set(f"Active object {obj.name!r} is a {obj.type.lower()}, not a mesh")
        return False
    modes = ("OBJECT", "EDIT_MESH") if edit_ok else ("OBJECT",)
    if context.mode not in modes:
        cls.poll_message_set("Switch to Object Mode" + (" or Edit Mode" if edit_ok else "") + " first")
        return False
    if not bridge.is_simplex(obj):
        cls.poll_message_set(f"{obj.name!r} is not a simplex mesh: convert it first")
        return False
    return True


class SimplexOperator:
    """Mixin of the add-on's operators (never registered itself: Blender refuses to register a subclass of a
    registered operator): ``execute`` runs :meth:`run` and turns a core error into one report.

    A :class:`core.SimplexError` raised anywhere in :meth:`run` becomes ``self.report({'ERROR'}, "<failure>: <error>")``
    and ``{'CANCELLED'}``, where ``failure`` is the class's format string with ``op`` (the operator) and ``obj`` (the
    active object), e.g. ``"Cannot convert {obj.name!r}"``. Other exceptions are bugs and propagate.
    """

    failure = "Cannot run {op.bl_label} on {obj.name!r}"

    def run(self, context) -> set:
        raise NotImplementedError

    def execute(self, context):
        try:
            return self.run(context)
        except core.SimplexError as exc:
            return self.refuse(exc, self.failure.format(op=self, obj=context.active_object))

    def refuse(self, exc: Exception, what: str) -> set:
        """Report ``exc`` after ``what`` (the error report of every operator) and return ``{'CANCELLED'}``."""
        self.report({"ERROR"}, f"{what}: {exc}")
        return {"CANCELLED"}

    def read_simplex(self, obj) -> core.SimplexMesh:
        """The object's simplex mesh (:func:`bridge.read_simplex_mesh`; raises a core error if it is not one)."""
        return bridge.read_simplex_mesh(obj)
