"""The paper's figure 13: one mesh morphs through a chain of objects of different genus, on one timeline.

    .venv/bin/python examples/metamorphosis.py --engine CYCLES --samples 8 \\
        --out docs/images/metamorphosis_strip.png --turntable docs/images/metamorphosis_turntable.mp4
        [--chain Spot,Bob,Torus,Eight] [--mp4-size 320x240] [--mp4-step 2]

The chain is a sphere -> Spot (genus 0) -> Bob (genus 1) -> the torus (genus 1) -> the eight (genus 2).
Everything in Blender goes through the add-on's operators: Convert (the sphere), then for every link
Morph to Target with the next object as its target, which computes T(A -> B) (``core.plan_morph``: a
copy of the mesh fitted onto the target, T5 refinement, T3 handles where the target has tunnels the
mesh lacks), records it in the mesh's transformation log, replays it on the mesh and bakes the morph
as shape keys from the link's first frame. The next link starts from a copy of that object holding
its final shape (its bake left out), so its log holds every T of the chain so far; each link's
object is shown over its own frames only (keyed visibility), so the chain plays on one timeline.

Across structures the operator bakes the plan's legs (``MorphPlan.legs``), so every frame is a valid
surface: where a handle is added, leg 1 morphs the mesh in its own structure into the copy spanning the
target's tunnel as a membrane (on a leg object ``<name>.leg1``), then leg 2, in the target's structure
(the object itself), opens the tunnel from there; the two objects' visibility is keyed to swap at the
frame where the structure changes. Each link's objects are shown over the link's frames only (the same
keyed visibility), so the chain plays on one timeline.

The core's plan is sensitive to its input (a node count more or less, a rounding of the positions:
its fit can diverge, miss a tunnel or misplace a handle). So a link the core refuses, or whose copy
misses the issue's accuracy (0.5 % mean, 2 % p95 of the target's diagonal, either way), is undone
through the operators (Clear Bakes, which removes the legs' objects too, then Undo Last Topology Step:
the mesh comes back bit for bit) and planned again at another node count (:data:`GROW_TRIES`); the
best is kept, and every try is in the printed table. A link refused at every node count is left out
and the chain goes on.

The printed table gives every link's figures: nodes, genus (Euler's relation on the Blender mesh at
the link's first and last frame), the copy's accuracy from the operator's report, what was held, the
frame where the structure changes (``MorphPlan.events``), folded nodes (``core.fitting.fold_count``,
the counter the benchmark and the tests use) on the worst of every frame of the link and on its last
frame, crossing triangle pairs of the worst baked state (the operator's check, ``core.intersect``),
the frames and the time.

Data: Spot ships in ``examples/data``; Bob (``bob_tri.obj``, CC0), ``torus.off`` and ``eight.off`` (MIT,
cfwen/geometry-processing-package) are read from ``examples/data`` if they are there, else from the
third-party set ``../shared/data/closed`` beside the repository: **without one of them the example
stops and says which file is missing.**
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402  (sets sys.path and the Blender user folder)
import numpy as np  # noqa: E402

DATA = _common.REPO / "examples" / "data"
SHARED = _common.REPO.parent / "shared" / "data" / "closed"
#: the objects the chain can go through: name -> (file, up axis of the file)
OBJECTS = {
    "Spot": ("spot_triangulated.obj", "Y"),
    "Bob": ("bob_tri.obj", "Y"),
    "Torus": ("torus.off", "Z"),
    "Eight": ("eight.off", "Z"),
}
#: the chain after the sphere (--chain): genus 0, 1, 1, 2
CHAIN = ("Spot", "Bob", "Torus", "Eight")
SIZE = 3.0  # every target is scaled to this bounding-box diagonal
STEPS, EVERY = 60, 2  # morph steps per link, a shape key at least every EVERY steps
PAUSE = 12  # frames each shape rests before the next link starts
#: nodes of each link's fitted copy, this many times the link's start: the first that the core plans
GROW_TRIES = (1.25, 1.5, 1.35)
FRAME_STEP = 1  # frames between two shape keys


def data_file(name: str) -> Path:
    for folder in (DATA, SHARED):
        if (folder / name).exists():
            return folder / name
    raise SystemExit(
        f"examples/metamorphosis.py needs {name}: put it in {DATA} or provide the third-party data set at "
        f"{SHARED.parent} (../shared/data beside the repository)"
    )


def add_target(name, path: Path, up: str):
    """A triangle object of the file, centred, ``SIZE`` across, standing up in Blender's Z-up world; hidden."""
    import bpy

    from simplex_addon.core.io import load_triangle_mesh
    from simplex_addon.operators import bridge

    v, t = load_triangle_mesh(path)
    v = np.asarray(v, dtype=np.float64)
    if up == "Y":
        v = v[:, [0, 2, 1]] * [1.0, -1.0, 1.0]  # Y up -> Z up (a proper turn: x, -z, y)
    v = (v - 0.5 * (v.min(axis=0) + v.max(axis=0))) * (SIZE / np.linalg.norm(np.ptp(v, axis=0)))
    obj = bpy.data.objects.new(name, bridge.write_triangles(name, v, t))
    bpy.context.scene.collection.objects.link(obj)
    obj.hide_set(True)
    obj.hide_render = True
    return obj


def evaluated_points(obj, frame: int) -> np.ndarray:
    import bpy

    from simplex_addon.operators import bridge

    bpy.context.scene.frame_set(frame)
    with bridge.evaluated_mesh(obj, bpy.context.evaluated_depsgraph_get()) as me:
        return bridge.read_mesh_arrays(me).points.astype(np.float64)


def euler_genus(obj) -> int:
    me = obj.data
    return (2 - (len(me.vertices) - len(me.edges) + len(me.polygons))) // 2


def rig_of(obj):
    """The objects of one link in the order they show (the legs' objects, then the link's object) and their
    switch frames (the first frame of every object after the first)."""
    import json

    import bpy

    from simplex_addon.operators.bake import MORPH_LEGS_PROP

    raw = obj.get(MORPH_LEGS_PROP)
    if raw is None:  # the same structure: one object
        return [obj], []
    record = json.loads(raw)
    return [bpy.data.objects[n] for n in record["objects"]], list(record["switches"])


def shown_at(objects, frame: int):
    """The object of ``objects`` shown at ``frame`` (keyed visibility evaluated there)."""
    import bpy

    bpy.context.scene.frame_set(frame)
    shown = [o for o in objects if not o.hide_render]
    if len(shown) != 1:
        raise RuntimeError(f"frame {frame}: {len(shown)} of the chain's objects are shown, not one")
    return shown[0]


def key_chain_visibility(links) -> None:
    """Every link's objects take turns on the one timeline: a link's first object from the link's first
    frame, its legs' objects as the operator keyed them, the last one until the next link starts."""
    from simplex_addon.operators.bake import key_leg_visibility

    objects, switches = [], []
    for k, link in enumerate(links):
        if k:
            switches.append(link["frames"][0])
        objects += link["objects"]
        switches += link["switches"]
    for o in objects:
        o.animation_data_clear()
    key_leg_visibility(objects, switches)


class Reports:
    """The operators' reports (Blender prints them as ``Info: ...`` / ``Warning: ...`` on stdout) for the table."""

    def __init__(self):
        self.lines = []

    def __enter__(self):
        self._stdout = sys.stdout
        reports = self

        class Tee:
            def write(self, s):
                reports.lines.append(s)
                return reports._stdout.write(s)

            def flush(self):
                reports._stdout.flush()

        sys.stdout = Tee()
        return self

    def __exit__(self, *exc):
        sys.stdout = self._stdout
        return False

    def text(self) -> str:
        return "".join(self.lines)


def _accuracy(text: str):
    """The copy's accuracy from the operator's report: mean, p95 to the target, mean, p95 from it (% diag)."""
    m = re.search(
        r"the copy lies ([\d.]+) % \(p95 ([\d.]+) %\) from the target and the target ([\d.]+) % \(p95 ([\d.]+) %\)",
        text,
    )
    return tuple(float(x) for x in m.groups()) if m else None


def morph_chain(targets):
    """Run the chain through the operators; returns the objects (one a link) and a figure per link."""
    import bpy

    from simplex_addon.core.fitting import fold_count
    from simplex_addon.operators import bridge
    from simplex_addon.operators.bake import MORPH_LEGS_PROP, bake_segments
    from simplex_addon.operators.store import MORPH_PREFIX

    scene = bpy.context.scene
    tm = __import__("trimesh").creation.icosphere(subdivisions=3)
    sphere = bpy.data.objects.new("Sphere", bridge.write_triangles("Sphere", 0.9 * tm.vertices, tm.faces))
    scene.collection.objects.link(sphere)
    bpy.context.view_layer.objects.active = sphere
    sphere.select_set(True)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    sphere.hide_render = True  # Convert hid it in the viewport
    obj = bpy.context.view_layer.objects.active
    links, figures, refused, frame = [], [], [], 1
    names = ["Sphere"]  # the shapes the chain went through
    for k, target in enumerate(targets):
        s = obj.simplex_solver
        s.morph_target = target
        s.morph_steps, s.morph_every = STEPS, EVERY
        s.morph_hold = "volume"
        n0, g0 = len(obj.data.vertices), euler_genus(obj)
        t0 = time.perf_counter()
        tries, scores = [], {}
        todo, result = list(GROW_TRIES), None
        while todo:  # the core's fit can diverge, or misplace a handle, at one node count and not another
            grow = todo.pop(0)
            s.morph_nodes = int(grow * n0)
            with Reports() as rep:
                try:
                    result = bpy.ops.object.simplex_morph(frame_start=frame, frame_step=FRAME_STEP, extend_range=True)
                except RuntimeError as exc:
                    tries.append(f"{s.morph_nodes} nodes: {exc}")
                    print(f"link {k + 1} ({obj.name} -> {target.name}) refused with {s.morph_nodes} nodes: {exc}")
                    continue
            acc = _accuracy(rep.text())
            score = max(acc[0], acc[2]) if acc else np.inf
            if "of the target's diagonal" not in rep.text() or grow in scores:
                break  # within the accuracy (no such warning), or the best of the tries redone
            scores[grow] = score
            # the copy misses the target (a handle misplaced): undo the morph through the operators (the bake
            # cleared, then the logged T undone: the mesh is back bit for bit) and try the next node count,
            # or at the end the best of them again
            tries.append(f"{s.morph_nodes} nodes: the copy lay {score:.2f} % from the target (mean), undone")
            assert bpy.ops.object.simplex_bake_clear() == {"FINISHED"}
            obj.shape_key_clear()
            assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
            if not todo:
                todo = [min(scores, key=scores.get)]
            result = None
        if result != {"FINISHED"}:
            print(f"{obj.name} -> {target.name} refused for every node count tried: the chain goes on without it")
            refused.append({"link": f"{names[-1]} -> {target.name}", "tries": tries})
            continue
        seconds = time.perf_counter() - t0
        assert result == {"FINISHED"}
        rig, switches = rig_of(obj)
        record = json.loads(obj[MORPH_LEGS_PROP]) if MORPH_LEGS_PROP in obj else None
        if record is not None:
            start, last = record["frames"]
        else:  # the same structure: one object, one segment
            start, step, n_keys, _ = bake_segments(obj.data.shape_keys)[MORPH_PREFIX]
            last = start + step * (n_keys - 1)
        # every frame of the link on the object shown there: folded nodes by the independent counter
        structures = {o.name: bridge.read_simplex_mesh(o) for o in rig}
        folds = {}
        for f in range(start, last + 1):
            o = shown_at(rig, f)
            m = structures[o.name]
            folds[f] = int(fold_count(m, evaluated_points(o, f)))
        end = evaluated_points(obj, last)
        acc = _accuracy(rep.text())
        held = re.search(r"(volume held|area held|grown to the target's size|size free)", rep.text())
        events = record["events"] if record is not None else []
        figures.append(
            {
                "link": f"{names[-1]} -> {target.name}",
                "nodes": (n0, len(obj.data.vertices)),
                "genus": (g0, euler_genus(obj)),
                "accuracy": acc,
                "held": held.group(1) if held else "?",
                "folds_worst": max(folds.values()),
                "folded_frames": sum(1 for n in folds.values() if n),
                "folds_end": folds[last],
                "n_frames": len(folds),
                "events": [f"{ev['kind']} at frame {ev['frame']}" for ev in events],
                "check": record.get("check") if record is not None else None,
                "frames": (start, last),
                "seconds": seconds,
                "warning": "Warning:" in rep.text(),
                "refused_tries": tries,
            }
        )
        links.append({"objects": rig, "switches": switches, "frames": (start, last)})
        names.append(target.name)
        frame = last + PAUSE
        if k + 1 < len(targets):  # the next link starts from this one's final shape, in a copy without the bake
            nxt = obj.copy()
            nxt.data = obj.data.copy()  # its log too: the next T is appended to the chain's
            nxt.animation_data_clear()
            if MORPH_LEGS_PROP in nxt:  # this link's legs are not the next one's
                del nxt[MORPH_LEGS_PROP]
            if nxt.data.shape_keys is not None:
                nxt.data.shape_keys.animation_data_clear()  # the copied keys share the bake's action: let go first
                nxt.shape_key_clear()
            nxt.name = f"Morph{k + 2}"
            scene.collection.objects.link(nxt)
            bridge.write_positions(nxt, end)
            nxt.hide_viewport = nxt.hide_render = False
            for o in bpy.context.selected_objects:
                o.select_set(False)
            bpy.context.view_layer.objects.active = nxt
            nxt.select_set(True)
            obj = nxt
    if links and obj.name != links[-1]["objects"][-1].name:  # the copy made for a link the core refused
        bpy.data.objects.remove(obj)
    key_chain_visibility(links)
    return links, figures, refused


def print_table(figures, refused):
    print(
        "| link | nodes | genus (Euler) | copy to target / target to copy, mean (p95) % diag | held | "
        "structure changes | folded nodes: worst frame / last frame (frames with any) | "
        "crossing triangle pairs: worst baked state (states with any / checked) | frames | seconds |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for f in figures:
        acc = f["accuracy"]
        a = f"{acc[0]:.2f} ({acc[1]:.2f}) / {acc[2]:.2f} ({acc[3]:.2f})" if acc else "?"
        print(
            f"| {f['link']} | {f['nodes'][0]} -> {f['nodes'][1]} | {f['genus'][0]} -> {f['genus'][1]} | {a} | "
            f"{f['held']} | {', '.join(f['events']) or '-'} | {f['folds_worst']} / {f['folds_end']} "
            f"({f['folded_frames']} of {f['n_frames']}) | {_crossings(f['check'])} | "
            f"{f['frames'][0]}-{f['frames'][1]} | {f['seconds']:.0f} |"
        )
    for r in refused:
        tries = "; ".join(" ".join(t.split()) for t in r["tries"])  # one line each: a table row
        print(f"| {r['link']} | refused: {tries} | | | | | | | | |")
    for f in figures:
        if f["refused_tries"]:
            print(f"{f['link']}, tried before: {'; '.join(t.splitlines()[0] for t in f['refused_tries'])}")


def _crossings(check) -> str:
    """The operator's check of the baked states (``core.intersect``): the worst state's crossing pairs."""
    if not check or check.get("intersections_max") is None:
        return "-"
    return f"{check['intersections_max']} ({check['intersecting_states']} / {check['checked']})"


def _strip_frames(link):
    """A link's frames for the strip: where the structure changes (the last frame before it: the copy
    spanning the target's tunnels), else the middle; and the end."""
    first, last = link["frames"]
    return [link["switches"][0] - 1 if link["switches"] else (first + last) // 2, last]


def render_strip(links, out: Path, width: int, height: int):
    """The chain's shapes side by side: the start, every link's frame before its change (or middle) and its end."""
    import bpy

    from simplex_addon import core
    from simplex_addon.operators import bridge

    picks = [(links[0]["objects"], links[0]["frames"][0])]
    for link in links:
        picks += [(link["objects"], f) for f in _strip_frames(link)]
    tiles, x, last_half = [], 0.0, None
    for j, (rig, frame) in enumerate(picks):
        o = shown_at(rig, frame)
        mesh = bridge.read_simplex_mesh(o)
        p = evaluated_points(o, frame)
        p = p - 0.5 * (p.min(axis=0) + p.max(axis=0))
        half = 0.5 * float(np.ptp(p[:, 0]))
        if last_half is not None:  # side by side, a tenth of the size apart
            x += last_half + 0.1 * SIZE + half
        last_half = half
        shape = core.SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
        tiles.append(_common.add_simplex_object(f"strip_{j:02d}", shape, location=(x, 0.0, 0.0)))
    for link in links:  # only the tiles in the still
        for o in link["objects"]:
            o.animation_data_clear()
            o.hide_render = True
    bpy.context.scene.frame_set(1)
    _common.render_objects(tiles, out, width, height, elevation=12.0, lens=80.0, margin=0.9)
    for t in tiles:
        bpy.data.objects.remove(t)
    return out


def render_turntable(links, out: Path, engine: str, samples: int, resolution=(320, 240), step: int = 2):
    """The timeline (every link in turn) with the camera going once round it, as an MP4 of every ``step``-th frame."""
    import bpy

    from simplex_addon.operators import render

    scene = bpy.context.scene
    for o in list(bpy.data.objects):  # the still's camera rig and lights: the turntable makes its own
        if o.type in ("CAMERA", "LIGHT", "EMPTY") or o.name.startswith("simplex_"):
            bpy.data.objects.remove(o)
    key_chain_visibility(links)
    objects = [o for link in links for o in link["objects"]]
    last = links[-1]["frames"][1] + PAUSE
    shapes = []
    for link in links:
        for f in (link["frames"][0], *_strip_frames(link)):
            o = shown_at(link["objects"], f)
            shapes.append(evaluated_points(o, f) @ np.asarray(o.matrix_world)[:3, :3].T)
    scene.frame_set(1)
    render.setup_render(scene, engine, resolution, samples, objects=objects)
    render.setup_turntable(
        scene, objects, n_frames=last, elevation_deg=15.0, lens=50.0, margin=0.75, points=np.concatenate(shapes)
    )
    scene.frame_step = int(step)  # the animation render skips frames: minutes on 2 cores, not an hour
    scene.render.fps = max(1, 24 // int(step))
    with tempfile.TemporaryDirectory() as tmp:
        res = render.render_frames(scene, tmp, mp4=True, png=False)
        if not res.get("video"):
            raise SystemExit("ffmpeg wrote no video")
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(res["video"], out)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=_common.REPO / "docs" / "images" / "metamorphosis_strip.png")
    ap.add_argument("--turntable", type=Path, default=None, help="an MP4 of the timeline with a turning camera")
    ap.add_argument("--width", type=int, default=1440)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--engine", choices=("WORKBENCH", "CYCLES"), default="WORKBENCH")
    ap.add_argument("--samples", type=int, default=8, help="Cycles samples")
    ap.add_argument("--mp4-size", default="320x240", help="the turntable's resolution (default %(default)s)")
    ap.add_argument("--mp4-step", type=int, default=2, help="render every this many frames of the timeline")
    ap.add_argument(
        "--chain",
        default=",".join(CHAIN),
        help=f"the targets after the sphere, in order, from {', '.join(OBJECTS)} (default: %(default)s)",
    )
    args = ap.parse_args(argv)
    _common.RENDER.update(engine=args.engine, samples=args.samples)
    chain = [c.strip() for c in args.chain.split(",") if c.strip()]
    unknown = [c for c in chain if c not in OBJECTS]
    if unknown:
        raise SystemExit(f"unknown object(s) {', '.join(unknown)} in --chain; choose from {', '.join(OBJECTS)}")
    paths = [data_file(OBJECTS[c][0]) for c in chain]  # every file before any work
    import bpy

    import simplex_addon

    bpy.ops.wm.read_factory_settings(use_empty=True)
    simplex_addon.register()
    targets = [add_target(name, p, OBJECTS[name][1]) for name, p in zip(chain, paths)]
    t0 = time.perf_counter()
    links, figures, refused = morph_chain(targets)
    print(f"chain of {len(figures)} links morphed and baked in {time.perf_counter() - t0:.0f} s")
    print_table(figures, refused)
    final = links[-1]["objects"][-1]
    log = json.loads(final.data["simplex_log"])
    print(
        f"{final.name}'s transformation log: {len(log['groups'])} groups: "
        + "; ".join(g["label"] for g in log["groups"])
    )
    render_strip(links, args.out, args.width, args.height)
    print(f"wrote {args.out}")
    if args.turntable is not None:
        size = tuple(int(x) for x in args.mp4_size.lower().split("x"))
        render_turntable(links, args.turntable, args.engine, args.samples, size, args.mp4_step)
        print(f"wrote {args.turntable}")
    return {"figures": figures, "image": args.out, "video": args.turntable}


if __name__ == "__main__":
    main()
