"""Measure Joint in a real Blender window (run by scripts/check_ui_window.sh; see its header).

Run inside Blender with its UI, under X (Xvfb) and with simulated events::

    blender --factory-startup --enable-event-simulate --python scripts/check_ui_window.py -- OUT_DIR [hand]

A script of steps driven by ``bpy.app.timers``, each operator called with
``context.temp_override(window=, area=, region=)`` of the VIEW_3D area, dialogs confirmed with a
simulated Return, Esc simulated too. What it checks (each a line of OUT_DIR/result.json, and the
exit code of the .sh):

1. Add Joint from its dialog (INVOKE_DEFAULT, then Return: the dialog's OK) stores the joint with
   the estimate and starts Measure Joint, which really runs modal (Window.modal_operators) while
   the UI keeps ticking (a second timer's ticks keep coming; the longest gap is reported);
   screenshot mid-measure (OUT_DIR/measuring.png: the status bar's progress).
2. Esc (a simulated press) stops it: the joint keeps the estimate (nothing stored) and the report
   says so.
3. Measure from the panel (INVOKE_DEFAULT, as its button) runs to the end and stores the measured
   range, which the Joints panel's drawing then shows (not "stale" / "not measured"). Then the same
   joint measured again with a fixed 0.05 s of posing a tick and with MODAL_SLICE, alternated
   (wall seconds, information only).
4. Edit Joint from its dialog (a new hinge) defers measuring the same way, and the range stored at
   the end is the new joint's.
5. A second joint added from its dialog while the first is being measured: two Measure Joints run
   side by side and both ranges are stored.
6. Add Joint redone while its Measure Joint runs (``ed.undo_redo``, what a change in its redo panel
   does): the measurement on the reloaded scene stops with a warning, the joint is stored once and
   measured again.
7. Bake Joints from the UI (modal): Esc cancels it (400 frames) and nothing is baked; run to the end it makes a
   shape key per distinct pose (24 frames, the last 19 still: 6 keys), a frame a tick (as before
   MODAL_SLICE) and with MODAL_SLICE (wall seconds each, in the detail).
8. With ``hand``: the same Add Joint from the dialog and full measurement on one finger joint of
   ../shared/data/closed/hand_surface.off (examples/hand.py's contours and hinge).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
import traceback
from pathlib import Path

import bpy

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
OUT = Path(argv[0] if argv else "/tmp/simplex_ui_check")
OUT.mkdir(parents=True, exist_ok=True)
WITH_HAND = "hand" in argv[1:]

import numpy as np  # noqa: E402

import simplex_addon  # noqa: E402

simplex_addon.register()

from simplex_addon.operators import bridge  # noqa: E402
from simplex_addon.operators.ops import joints as joint_ops  # noqa: E402

MEASURE = "OBJECT_OT_simplex_joint_measure"
results = []  # (name, ok, detail)
ticks = []  # a second timer's tick times: the UI is responsive while they keep coming
t0 = time.perf_counter()


def log(msg):
    print(f"[ui-check {time.perf_counter() - t0:6.1f}s] {msg}", flush=True)


def check(name, ok, detail=""):
    results.append({"check": name, "ok": bool(ok), "detail": str(detail)})
    log(f"{'PASS' if ok else 'FAIL'} {name}: {detail}")


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = max((a for a in win.screen.areas if a.type == "VIEW_3D"), key=lambda a: a.width * a.height)
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region


def override():
    win, area, region = view3d()
    return bpy.context.temp_override(window=win, area=area, region=region, screen=win.screen)


def op(idname, *args, **kw):
    mod, name = idname.split(".")
    with override():
        return getattr(getattr(bpy.ops, mod), name)(*args, **kw)


def measuring():
    win = view3d()[0]
    return [o.bl_idname for o in win.modal_operators if o.bl_idname in (MEASURE, "object.simplex_joint_measure")]


def screenshot(name):
    path = OUT / name
    r = subprocess.run(f"xwd -root -silent | convert xwd:- {path}", shell=True, capture_output=True, text=True)
    log(f"screenshot {path} ({'ok' if r.returncode == 0 else r.stderr.strip()})")
    return path


def reports():
    """Every report so far, as the Info editor lists them (an area turned into one for the copy)."""
    win, _, _ = view3d()
    area = min((a for a in win.screen.areas if a.type != "VIEW_3D"), key=lambda a: a.width * a.height)
    kind = area.type
    area.type = "INFO"
    try:
        region = next(r for r in area.regions if r.type == "WINDOW")
        with bpy.context.temp_override(window=win, area=area, region=region, screen=win.screen):
            bpy.ops.info.select_all(action="SELECT")
            bpy.ops.info.report_copy()
    finally:
        area.type = kind
    return bpy.context.window_manager.clipboard


def press(key):
    win, area, _ = view3d()
    x, y = area.x + area.width // 2, area.y + area.height // 2
    win.event_simulate(key, "PRESS", x=x, y=y)
    win.event_simulate(key, "RELEASE", x=x, y=y)


def mouse_to_view():
    win, area, _ = view3d()
    win.event_simulate("MOUSEMOVE", "NOTHING", x=area.x + area.width // 2, y=area.y + area.height // 2)


def ticker():
    ticks.append(time.perf_counter())
    return 0.05


def wait_measure(limit=600.0, since=None):
    """Yield until Measure Joint ended; the seconds, the ticker's ticks and the longest gap between them
    since ``since`` (a ``(perf_counter, len(ticks))`` taken when the measurement started; default now)."""
    start, n0 = since or (time.perf_counter(), len(ticks))
    while measuring() and time.perf_counter() - start < limit:
        yield 0.2
    gaps = np.diff(ticks[n0:]) if len(ticks) - n0 > 1 else np.array([np.inf])
    return time.perf_counter() - start, len(ticks) - n0, float(gaps.max())


def add_capsule():
    """A capsule of radius 0.5, 5 long (about 5k nodes once converted), rings every 0.05 along it:
    a surface of revolution (trimesh's subdivide_to_size differs between versions)."""
    import trimesh

    a = np.linspace(-np.pi / 2, 0.0, 13)
    z = np.linspace(-2.0, 2.0, 81)[1:-1]
    profile = np.r_[
        np.c_[0.5 * np.cos(a), -2.0 + 0.5 * np.sin(a)],
        np.c_[np.full_like(z, 0.5), z],
        np.c_[0.5 * np.cos(a[::-1]), 2.0 - 0.5 * np.sin(a[::-1])],
    ]
    profile[[0, -1], 0] = 0.0
    m = trimesh.creation.revolve(profile, sections=48)
    m.merge_vertices()
    return add_object("Limb", m.vertices, m.faces)


def add_object(name, vertices, faces):
    me = bridge.write_triangles(name, np.asarray(vertices), np.asarray(faces))
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    for other in list(bpy.context.scene.objects):
        other.select_set(other is obj)
    bpy.context.view_layer.objects.active = obj
    return obj


def dialog(idname, **kw):
    """Open an operator's dialog as the panel's button does and confirm it with Return (its OK)."""
    mouse_to_view()
    yield 0.3
    r = op(idname, "INVOKE_DEFAULT", **kw)
    check(f"{idname} opens its dialog", r == {"RUNNING_MODAL"}, r)
    yield 0.8
    screenshot(f"dialog_{idname.split('.')[1]}.png")
    yield 0.3
    press("RET")
    yield 0.5


def steps():
    press("ESC")  # the splash screen (--factory-startup shows it)
    yield 0.5
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    add_capsule()
    check("convert", op("object.simplex_convert") == {"FINISHED"})
    obj = bpy.context.view_layer.objects.active
    mesh = bridge.read_simplex_mesh(obj)
    log(f"{obj.name}: {mesh.n_nodes} nodes")
    for name, z in (("crease", 0.0), ("ref", -0.3)):
        bpy.context.scene.cursor.location = (0.0, 0.0, z)
        check(
            f"contour {name}",
            op("object.simplex_contour_from_plane", name=name, origin="CURSOR", axis="Z") == {"FINISHED"},
        )
    with override():
        bpy.ops.view3d.view_all()
    yield 0.2
    n0 = len(ticks)
    yield 2.0
    g = np.diff(ticks[n0 - 1 :])
    idle = f"{len(g)} ticks in 2 s, longest gap {g.max():.2f} s"

    # 1. Add Joint from its dialog: stored with the estimate, Measure Joint starts modal (every degree)
    yield from dialog(
        "object.simplex_joint_add",
        name="elbow",
        moving="crease",
        reference="ref",
        limit_min=0.0,
        limit_max=math.radians(120),
        measure_step=1.0,  # every degree: long enough to be stopped by Esc
    )
    specs = joint_ops.load_joints(obj)
    check("Add Joint's OK stored the joint", [j["name"] for j in specs] == ["elbow"], [j["name"] for j in specs])
    check("... with the estimate (not measured yet)", specs and "measured" not in specs[0])
    running = measuring()
    check(
        "Measure Joint runs modal after the dialog's OK",
        running,
        running or [o.bl_idname for o in view3d()[0].modal_operators],
    )
    n0 = len(ticks)
    yield 3.0
    gaps = np.diff(ticks[n0 - 1 :])
    check(
        "the UI keeps ticking while it measures",
        len(gaps) >= 2 and gaps.max() < 3.0 and measuring(),
        f"{len(gaps)} ticks in 3 s, longest gap {gaps.max():.2f} s (idle: {idle})",
    )
    screenshot("measuring.png")
    yield 0.3

    # 2. Esc stops it; the joint keeps the estimate and the report says so
    press("ESC")
    yield 0.5
    check("Esc stops Measure Joint", not measuring(), measuring())
    specs = joint_ops.load_joints(obj)
    check("after Esc the joint keeps the estimate", specs and "measured" not in specs[0])
    rep = reports()
    line = next((s for s in rep.splitlines() if "measuring stopped" in s), "")
    check("the report says it stopped and the joint keeps the estimate", "keep(s) the estimate" in line, line)
    shown = [t for t in panel_labels() if "elbow" in t and "not measured" in t]
    check("the panel says not measured", shown, shown)

    # 3. Measure (the panel's button) to the end: the range is stored and shown
    r = op("object.simplex_joint_measure", "INVOKE_DEFAULT", name="elbow")
    check("Measure from the panel runs modal", r == {"RUNNING_MODAL"} and measuring(), r)
    seconds, n, gap = yield from wait_measure()
    check("Measure ran to the end", not measuring(), f"{seconds:.1f} s, {n} UI ticks, longest gap {gap:.2f} s")
    specs = joint_ops.load_joints(obj)
    state = joint_ops.measure_state(obj, specs[0])[0]
    check("the measured range is stored", state == "measured", state)
    panel = panel_labels()
    shown = [t for t in panel if "measured every" in t]
    check("the Joints panel shows it", shown, shown or panel)
    rep = reports()
    check(
        "Measure's report names the range",
        "joint 'elbow' measured every" in rep,
        next((s for s in rep.splitlines() if "measured every" in s), ""),
    )
    first_key = specs[0]["measured"]["key"]
    yield from slices(obj)

    # 4. Edit Joint from its dialog (a new hinge): measured again after the OK
    crease = joint_ops.load_contours(obj)["crease"]["nodes"]
    q = mesh.points[crease]
    a, b = int(crease[np.argmax(q[:, 1])]), int(crease[np.argmin(q[:, 1])])
    yield from dialog("object.simplex_joint_edit", name="elbow", axis_a=a, axis_b=b)
    specs = joint_ops.load_joints(obj)
    state = joint_ops.measure_state(obj, specs[0])[0]
    hinge = tuple(int(x) for x in joint_ops.core_joints(obj, specs)[0].axis_vertices)
    check(
        "Edit Joint's OK stored the new hinge with the estimate",
        state != "measured" and hinge == (a, b),
        f"{state}, hinge {hinge}",
    )
    check("Measure Joint runs modal after Edit Joint's OK", measuring())
    seconds, n, gap = yield from wait_measure()
    specs = joint_ops.load_joints(obj)
    ok = joint_ops.measure_state(obj, specs[0])[0] == "measured" and specs[0]["measured"]["key"] != first_key
    check(
        "Edit Joint's new range measured and stored",
        ok,
        f"{seconds:.1f} s, {n} UI ticks, longest gap {gap:.2f} s; "
        + joint_ops.measured_text(specs[0]["measured"], specs[0]["limits"])
        if ok
        else specs[0].get("measured"),
    )
    screenshot("measured.png")
    yield 0.3

    # 5. a second joint added from its dialog while the first one is being measured: both measured
    for name, z in (("crease2", 1.0), ("ref2", 0.7)):
        bpy.context.scene.cursor.location = (0.0, 0.0, z)
        op("object.simplex_contour_from_plane", name=name, origin="CURSOR", axis="Z")
    op("object.simplex_joint_measure", "INVOKE_DEFAULT", name="elbow", measure_step=1.0)
    yield from dialog(
        "object.simplex_joint_add",
        name="wrist",
        moving="crease2",
        reference="ref2",
        limit_min=0.0,
        limit_max=math.radians(90),
    )
    n = len(measuring())
    check("a second Measure Joint runs beside the first", n == 2, f"{n} running")
    seconds, n, gap = yield from wait_measure()
    specs = {j["name"]: j for j in joint_ops.load_joints(obj)}
    states = {k: joint_ops.measure_state(obj, j)[0] for k, j in specs.items()}
    check(
        "both joints measured",
        states == {"elbow": "measured", "wrist": "measured"} and specs["elbow"]["measured"]["step"] == 1.0,
        f"{states}; {seconds:.1f} s, longest UI gap {gap:.2f} s",
    )

    yield from redo_steps()
    yield from bake_steps()
    if WITH_HAND:
        yield from hand_steps()


def redo_steps():
    """Add Joint redone (ed.undo_redo: what a change in its redo panel does) while its Measure Joint runs."""
    for name, z in (("crease3", 1.6), ("ref3", 1.3)):
        bpy.context.scene.cursor.location = (0.0, 0.0, z)
        op("object.simplex_contour_from_plane", name=name, origin="CURSOR", axis="Z")
    with override():
        bpy.ops.ed.undo_push(message="contours")  # (operators a script calls push no undo step)
    yield from dialog(
        "object.simplex_joint_add",
        name="tip",
        moving="crease3",
        reference="ref3",
        limit_min=0.0,
        limit_max=math.radians(90),
        measure_step=1.0,
    )
    check("Measure Joint runs after Add Joint 'tip'", measuring())
    n0 = len(reports().splitlines())
    with override():
        r = bpy.ops.ed.undo_redo()
    yield 0.5
    seconds, n, gap = yield from wait_measure()
    obj = bpy.data.objects["Limb_simplex"]
    new = reports().splitlines()[n0:]
    said = [x for x in new if "measuring stopped" in x or "Cannot measure" in x]
    check("redo while measuring: Add Joint runs again", r == {"FINISHED"}, r)
    check("... the measurement on the old scene stops with a warning", said and "scene was reloaded" in said[0], said)
    specs = joint_ops.load_joints(obj)
    names = [j["name"] for j in specs]
    state = joint_ops.measure_state(obj, specs[-1])[0] if names.count("tip") == 1 else None
    check("... 'tip' stored once and measured", names.count("tip") == 1 and state == "measured", f"{names}, {state}")


def slices(obj):
    """The same joint measured again with a fixed 0.05 s of posing a tick (before MODAL_SLICE) and with
    MODAL_SLICE, alternated: wall seconds each (information, not a check: it depends on the redraw)."""
    keep, walls = joint_ops.MODAL_SLICE, {"fixed 0.05 s": [], "MODAL_SLICE": []}
    try:
        for _ in range(2):
            for label, bounds in (("fixed 0.05 s", (0.05, 0.05)), ("MODAL_SLICE", keep)):
                joint_ops.MODAL_SLICE = bounds
                op("object.simplex_joint_measure", "INVOKE_DEFAULT", name="elbow")
                seconds, n, gap = yield from wait_measure()
                walls[label].append(seconds)
    finally:
        joint_ops.MODAL_SLICE = keep
    m = joint_ops.load_joints(obj)[0]["measured"]
    text = ", ".join(f"{k} {' / '.join(f'{x:.1f}' for x in v)} s" for k, v in walls.items())
    check("measured again (slices)", True, f"wall {text}; posing {m['seconds']:.1f} s")


def bake_steps():
    """Bake Joints from the UI (modal, a frame a tick): Esc cancels and keeps nothing; run to the end it
    makes one shape key per distinct pose."""
    obj = bpy.data.objects["Limb_simplex"]
    arm = obj[joint_ops.PROP_ARMATURE]
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 12
    specs = joint_ops.load_joints(obj)
    for frame, angle in ((1, 0.0), (6, 0.8), (12, 0.8)):  # frames 6-12 hold still: one key for them
        for spec in specs:
            pb = arm.pose.bones[spec["bone"]]
            pb.rotation_mode = "XYZ"
            pb.rotation_euler = (angle, 0.0, 0.0)
            pb.keyframe_insert("rotation_euler", frame=frame)
    bpy.context.view_layer.objects.active = obj
    running = lambda: [o.bl_idname for o in view3d()[0].modal_operators if "joint_bake" in o.bl_idname]  # noqa: E731
    scene.frame_end = 400  # long enough to be stopped by Esc
    r = op("object.simplex_joint_bake", "INVOKE_DEFAULT")
    check("Bake Joints runs modal", r == {"RUNNING_MODAL"} and running(), r)
    yield 0.5
    press("ESC")
    yield 0.5

    def baked():
        keys = obj.data.shape_keys.key_blocks.keys() if obj.data.shape_keys else []
        return [k for k in keys if k.startswith(joint_ops.JOINT_PREFIX)]

    check("Esc cancels the bake, nothing baked", not running() and not baked(), baked())
    scene.frame_end = 24
    keep, walls = joint_ops.MODAL_SLICE, {"a frame a tick": [], "MODAL_SLICE": []}
    try:  # a frame a tick (as before MODAL_SLICE) and MODAL_SLICE, alternated: wall seconds each
        for label, bounds in (("a frame a tick", (0.0, 0.0)), ("MODAL_SLICE", keep)):
            joint_ops.MODAL_SLICE = bounds
            r = op("object.simplex_joint_bake", "INVOKE_DEFAULT")
            start = time.perf_counter()
            while running() and time.perf_counter() - start < 600:
                yield 0.3
            walls[label].append(time.perf_counter() - start)
            keys = baked()
            check(
                f"the bake runs to the end ({label}): a key per distinct pose",
                not running() and 6 <= len(keys) <= 8,
                f"{len(keys)} keys for 24 frames, {walls[label][-1]:.1f} s",
            )
    finally:
        joint_ops.MODAL_SLICE = keep


def hand_steps():
    sys.path.insert(0, str(REPO / "examples"))
    import hand

    for ob in bpy.context.scene.objects:  # the capsule and its armature out of the picture
        ob.hide_set(True)
    import trimesh

    m = trimesh.load(hand.HAND, process=False)
    add_object("hand", m.vertices, m.faces)
    check("hand: convert", op("object.simplex_convert") == {"FINISHED"})
    obj = bpy.context.view_layer.objects.active
    mesh = bridge.read_simplex_mesh(obj)
    joints, contours = hand.hand_joints(mesh)
    j = next(j for j in joints if j.name.endswith("middle") and j.name.startswith("index"))
    names = {}
    for name, c in contours.items():
        if c is j.moving or c is j.reference:
            names[id(c)] = name
            nodes = ", ".join(str(int(x)) for x in c.nodes)
            op("object.simplex_contour_add", name=name, source="LOOP", nodes=nodes)
    with override():
        bpy.ops.view3d.view_all()
    a, b = j.axis_vertices
    log(f"hand: {mesh.n_nodes} nodes, joint {j.name}")
    yield from dialog(
        "object.simplex_joint_add",
        name=j.name,
        moving=names[id(j.moving)],
        reference=names[id(j.reference)],
        face=j.face,
        axis_a=a,
        axis_b=b,
        limit_min=j.limits[0],
        limit_max=j.limits[1],
    )
    since = time.perf_counter(), len(ticks)  # the measurement started with the dialog's OK
    check("hand: Measure Joint runs modal after Add Joint's OK", measuring())
    yield 1.0
    screenshot("hand_measuring.png")
    seconds, n, gap = yield from wait_measure(since=since)
    specs = joint_ops.load_joints(obj)
    ok = specs and joint_ops.measure_state(obj, specs[0])[0] == "measured"
    check(
        "hand: range measured and stored",
        ok,
        f"{seconds:.1f} s, {n} UI ticks, longest gap {gap:.2f} s; "
        + (joint_ops.measured_text(specs[0]["measured"], specs[0]["limits"]) if ok else ""),
    )


def panel_labels():
    labels = []

    class Layout:
        def operator(self, idname, **k):
            return type("Props", (), {})()

        def label(self, text="", **k):
            labels.append(text)

        def __getattr__(self, name):
            return lambda *a, **k: Layout()

    joint_ops.draw_joints(Layout(), bpy.context)
    return labels


def finish():
    ok = bool(results) and all(r["ok"] for r in results)
    info = {
        "blender": bpy.app.version_string,
        "python": sys.version.split()[0],
        "ok": ok,
        "checks": results,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    (OUT / "result.json").write_text(json.dumps(info, indent=1))
    log(f"{'ALL PASS' if ok else 'FAILED'}: {sum(r['ok'] for r in results)}/{len(results)} checks; {OUT}/result.json")
    with override():
        bpy.ops.wm.quit_blender()


gen = steps()


def driver():
    try:
        return next(gen)
    except StopIteration:
        pass
    except Exception:
        check("the script ran without an exception", False, traceback.format_exc())
    finish()
    return None


bpy.app.timers.register(ticker, first_interval=0.05)
bpy.app.timers.register(driver, first_interval=1.0)
