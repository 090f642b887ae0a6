"""The paper's figure 12: a twenty-joint hand from ``hand_surface.off``.

    .venv/bin/python examples/hand.py --out docs/images/hand.png [--sheet docs/images/hand_turntable.png]
        [--turntable out/hand_turntable.mp4]

Everything in Blender goes through the add-on's operators (Convert, Add
Contour, Add Joint, Bake Joints); the geometry that finds the fingers is here.

The hand is converted to a simplex mesh (9,556 nodes). Each finger and the
thumb gets four joints, each made of the paper's five items (a moving
contour, a reference contour, a face on the moving side, two axis vertices):

- abduction at the base (the hinge along the palm's normal: the finger swings sideways);
- flexion at the base, beyond it;
- the two finger joints (for the thumb: its MCP and IP joints).

The fingers are found from the mesh alone (:func:`find_fingers`): the tips
are the local maxima of the geodesic distance from the wrist, and each
finger's centre line is followed back from its tip by the geodesic distance
from the tip. Contours are loops of nodes at one geodesic distance from the
tip (:func:`core.contours.contour_from_level`), each reference contour a
tenth of the digit's length from its crease; the hinge vertices are proposed
by :func:`propose_axis_vertices` (across the finger, square to its bending
plane, 0.9 of the radius towards the palm). Three poses (open, grasp, fist)
are keyed on the bones, baked, checked for folds
(:func:`core.joint_checks.joint_report`), read back at their frames and
rendered side by side. The joints whose limits pass their band's fold bound
(:func:`core.joints.fold_free_range`: past it no relaxation can keep the band
unfolded) are listed; with the hinges proposed for the limits there are none
(proposed 0.9 of the radius towards the palm without them: thumb.end,
ring.end, little.middle and little.end, bounds 90-104 degrees against limits
of 100-120). The bands relax by the default ``relax="smooth"``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402  (sets sys.path and the Blender user folder)
import numpy as np  # noqa: E402

HAND = _common.REPO.parent / "shared" / "data" / "closed" / "hand_surface.off"
PALM = np.array([0.0, 0.0, 1.0])  # the side the fingers flex towards (found by rendering a pose)
BAND = 0.1  # band reach either side of a crease, a fraction of the digit
HINGE_SHIFT = 0.9  # proposed hinges near the palm's skin, as a finger's (0: the centre; fewer folds near 1)
FINGERS = ("thumb", "index", "middle", "ring", "little")


def hand_mesh():
    import trimesh

    from simplex_addon import core

    m = trimesh.load(HAND, process=False)
    return core.from_triangles(np.asarray(m.vertices), np.asarray(m.faces))


def _geodesic(mesh, sources):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    e = mesh.edges
    p = mesh.points
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    g = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)
    return dijkstra(g, directed=False, indices=np.atleast_1d(sources), min_only=True)


def find_fingers(mesh, wrist_axis=1):
    """Tips and centre lines of the five digits.

    Returns
    -------
    list of dict
        Per digit (thumb first, then across the hand): ``tip`` (node),
        ``s`` (arc lengths from the tip), ``centres`` (centre line points at
        those lengths), ``radius`` (the finger's mean radius), ``length``
        (tip to where the finger meets the palm), ``dist`` (geodesic distance
        of every node from the tip).
    """
    p = mesh.points
    nb = np.asarray(mesh.neighbors)
    wrist = int(np.argmin(p[:, wrist_axis]))
    d = _geodesic(mesh, wrist)
    # local maxima within about 0.15 along the surface (as many rings as that takes)
    e = mesh.edges
    edge = float(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1).mean())
    best = d.copy()
    for _ in range(max(5, int(round(0.15 / edge)))):
        best = np.maximum(best, best[nb].max(axis=1))
    cand = np.flatnonzero(d >= best)
    cand = cand[np.argsort(-d[cand])]
    tips, dists = [], []
    for c in cand.tolist():  # the farthest first, each at least 0.3 along the surface from the others
        if all(g[c] > 0.3 for g in dists):
            tips.append(c)
            dists.append(_geodesic(mesh, c))
        if len(tips) == 5:
            break
    # each node goes to its nearest tip; a finger meets the palm at its nearest crotch, the lowest
    # point (from its tip) of its border with another finger's nodes
    g_all = np.stack(dists)
    label = np.argmin(g_all, axis=0)
    border = (label[nb] != label[:, None]).any(axis=1)
    digits = []
    for i, (tip, g) in enumerate(zip(tips, dists)):
        length = float(g[border & (label == i)].min())
        step = 0.01
        s_values, centres, radii = [], [], []
        for s in np.arange(step, length + 0.2, step):
            ring = np.flatnonzero(np.abs(g - s) < 0.5 * step)
            if len(ring) < 3:
                continue
            c = p[ring].mean(axis=0)
            s_values.append(s)
            centres.append(c)
            radii.append(float(np.linalg.norm(p[ring] - c, axis=1).mean()))
        s_values, centres, radii = np.array(s_values), np.array(centres), np.array(radii)
        r0 = float(np.median(radii[(s_values > 0.25 * length) & (s_values < 0.75 * length)]))
        digits.append({"tip": int(tip), "s": s_values, "centres": centres, "radius": r0, "length": length, "dist": g})
    # the thumb: its tip farthest from the others'; then across the hand from it
    tip_points = p[[dg["tip"] for dg in digits]]
    spread = [np.linalg.norm(tp - np.delete(tip_points, k, axis=0).mean(axis=0)) for k, tp in enumerate(tip_points)]
    thumb = int(np.argmax(spread))
    rest = sorted(
        (k for k in range(len(digits)) if k != thumb), key=lambda k: np.linalg.norm(tip_points[k] - tip_points[thumb])
    )
    digits = [digits[thumb]] + [digits[k] for k in rest]
    return digits


def _centre(dg, s):
    k = int(np.clip(np.searchsorted(dg["s"], s), 1, len(dg["s"]) - 2))
    c = dg["centres"][k]
    t = dg["centres"][k - 1] - dg["centres"][k + 1]  # towards the tip
    return c, t / np.linalg.norm(t)


def hand_joints(mesh, digits=None):
    """The twenty joints (four a digit) and the contours they use.

    Returns
    -------
    joints : list of core.Joint
        Per digit: ``<digit>.abduct``, ``<digit>.base``, ``<digit>.middle``, ``<digit>.end``.
    contours : dict
        Name -> core.Contour.
    """
    from simplex_addon import core
    from simplex_addon.core.contours import contour_from_level
    from simplex_addon.core.joints import propose_axis_vertices

    digits = find_fingers(mesh) if digits is None else digits
    p = mesh.points
    joints, contours = [], {}
    index_tip = p[digits[1]["tip"]]
    e = mesh.edges
    edge = float(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1).mean())
    for name, dg in zip(FINGERS, digits):
        L = dg["length"]
        if name == "thumb":  # its crotch (the web to the index) lies deep in the palm: its base is short of it
            L *= 0.8
        tip_face = int(mesh.corner_faces[dg["tip"], 0])
        # each band reaches this far either side of its crease (the bands stay apart); on a coarse mesh
        # at least four edges, so that neighbouring loops never share a node
        band = max(BAND * L, 4.0 * edge)
        # along the digit, from the palm to the tip: crease positions (arc length from the tip)
        s_base = 0.80 * L
        s_mid = 0.53 * L
        s_end = 0.24 * L

        g = dg["dist"]

        def level(s, key, push=0.0, dg=dg, g=g, name=name):  # called in this iteration only
            """The loop around the digit at geodesic distance ``s`` from its tip.

            A loop that meets one made before is moved by ``push`` (a length) either way, up to twice.
            """
            for k in (0, 1, -1, 2, -2) if push else (0,):
                at = s + k * push
                c, t = _centre(dg, at)
                cont = contour_from_level(mesh, g - at, near=c)
                clash = [(o, len(np.intersect1d(cont.nodes, co.nodes))) for o, co in contours.items()]
                clash = [(o, m) for o, m in clash if m]
                if not clash:
                    break
            else:
                raise core.ContourError(
                    f"{name}.{key} (at {s:.3f} from the tip) shares {clash[0][1]} nodes with {clash[0][0]}"
                )
            contours[f"{name}.{key}"] = cont
            return cont, t

        for key, s, lim in (("base", s_base, 100), ("middle", s_mid, 120), ("end", s_end, 100)):
            mov, t = level(s, key)
            ref = level(s + band, key + "_ref", push=edge)[0]
            if key == "base":  # abduction: the same two contours, the hinge along the palm's normal
                side = np.cross(t, PALM)
                joints.append(
                    core.Joint(
                        mov,
                        ref,
                        tip_face,
                        propose_axis_vertices(mesh, mov, ref, tip_face, bend=side),
                        limits=(-np.radians(30), np.radians(30)),
                        name=f"{name}.abduct",
                    )
                )
            bend = PALM
            if name == "thumb":  # the thumb flexes across the palm, towards the index finger's tip
                across = index_tip - p[mov.nodes].mean(axis=0)
                bend = PALM + across / np.linalg.norm(across)
            limits = (-np.radians(10), np.radians(lim))
            # at least HINGE_SHIFT towards the palm, further where the band's fold bound needs it
            axis = propose_axis_vertices(mesh, mov, ref, tip_face, bend=bend, offset=HINGE_SHIFT, limits=limits)
            joints.append(core.Joint(mov, ref, tip_face, axis, limits=limits, name=f"{name}.{key}"))
    from simplex_addon.core.contours import validate_contours

    validate_contours(mesh, list(contours.values()))  # disjoint closed paths
    return joints, contours


POSES = {  # degrees per digit: (abduction, base, middle, end)
    "open": {
        "thumb": (0, 0, 0, 0),
        "index": (0, 0, 0, 0),
        "middle": (0, 0, 0, 0),
        "ring": (0, 0, 0, 0),
        "little": (0, 0, 0, 0),
    },
    "grasp": {
        "thumb": (-10, 30, 25, 20),
        "index": (5, 35, 45, 30),
        "middle": (0, 35, 45, 30),
        "ring": (-5, 35, 45, 30),
        "little": (-10, 35, 45, 30),
    },
    "fist": {
        "thumb": (-20, 45, 60, 60),
        "index": (0, 85, 100, 70),
        "middle": (0, 85, 100, 70),
        "ring": (0, 85, 100, 70),
        "little": (0, 85, 100, 70),
    },
}


def pose_angles(joints, pose: str) -> np.ndarray:
    """The turns (radians) of ``joints`` for a named pose of :data:`POSES`."""
    table = POSES[pose]
    keys = ("abduct", "base", "middle", "end")
    return np.radians([table[j.name.split(".")[0]][keys.index(j.name.split(".")[1])] for j in joints])


POSE_FRAMES = {"open": 1, "grasp": 20, "fist": 40}


def build_in_blender(context=None):
    """The hand rigged in Blender through the add-on's operators, its three poses keyed and baked.

    Converts ``hand_surface.off`` (Convert), adds the contours (Add Contour,
    from their node loops) and the twenty joints (Add Joint with their
    faces, hinge vertices and limits), keys open / grasp / fist on the bones
    at :data:`POSE_FRAMES` and bakes them (Bake Joints).

    Returns
    -------
    obj : bpy.types.Object
        The rigged simplex mesh (baked).
    mesh : core.SimplexMesh
        Its bind pose as read back from Blender.
    joints : list of core.Joint
        As stored (read back through the add-on).
    """
    import bpy
    import trimesh

    from simplex_addon.operators import bridge
    from simplex_addon.operators.ops.joints import PROP_ARMATURE, core_joints, load_joints

    context = context or bpy.context
    m = trimesh.load(HAND, process=False)
    me = bridge.write_triangles("hand", np.asarray(m.vertices), np.asarray(m.faces))
    src = bpy.data.objects.new("hand", me)
    context.scene.collection.objects.link(src)
    context.view_layer.objects.active = src
    src.select_set(True)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = context.view_layer.objects.active
    mesh = bridge.read_simplex_mesh(obj)
    joints, contours = hand_joints(mesh)
    for name, c in contours.items():
        assert bpy.ops.object.simplex_contour_add(
            name=name, source="LOOP", nodes=", ".join(str(int(x)) for x in c.nodes)
        ) == {"FINISHED"}
    names = {id(c): k for k, c in contours.items()}
    for j in joints:
        a, b = j.axis_vertices
        assert bpy.ops.object.simplex_joint_add(
            name=j.name,
            moving=names[id(j.moving)],
            reference=names[id(j.reference)],
            face=j.face,
            axis_a=a,
            axis_b=b,
            limit_min=j.limits[0],
            limit_max=j.limits[1],
        ) == {"FINISHED"}
    arm = obj[PROP_ARMATURE]
    specs = load_joints(obj)
    for pose, frame in POSE_FRAMES.items():
        for spec, angle in zip(specs, pose_angles(joints, pose)):
            pb = arm.pose.bones[spec["bone"]]
            pb.rotation_euler = (float(angle), 0.0, 0.0)
            pb.keyframe_insert("rotation_euler", frame=frame)
    scene = context.scene
    scene.frame_start, scene.frame_end = 1, max(POSE_FRAMES.values())
    assert bpy.ops.object.simplex_joint_bake() == {"FINISHED"}
    return obj, mesh, core_joints(obj, load_joints(obj))


def evaluated_points(obj):
    import bpy

    from simplex_addon.operators import bridge

    with bridge.evaluated_mesh(obj, bpy.context.evaluated_depsgraph_get()) as me:
        return bridge.read_mesh_arrays(me).points.astype(np.float64)


def main(argv=None):
    ap = __import__("argparse").ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=_common.REPO / "docs" / "images" / "hand.png")
    ap.add_argument("--turntable", type=Path, default=None, help="an MP4 turntable of the grasp (e.g. out/hand.mp4)")
    ap.add_argument(
        "--sheet",
        type=Path,
        default=None,
        help="a PNG of eight turntable frames of the grasp (e.g. docs/images/hand_turntable.png)",
    )
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--height", type=int, default=540)
    args = ap.parse_args(argv)
    import bpy

    import simplex_addon
    from simplex_addon import core
    from simplex_addon.core.joint_checks import joint_report

    bpy.ops.wm.read_factory_settings(use_empty=True)
    simplex_addon.register()
    t = __import__("time").perf_counter()
    obj, mesh, joints = build_in_blender()
    print(
        f"hand: {mesh.n_nodes} nodes, {len(joints)} joints, rigged and baked through the operators in "
        f"{__import__('time').perf_counter() - t:.1f} s"
    )
    regions = [core.joint_regions(mesh, j) for j in joints]
    for w in core.JointRig(mesh, joints, regions=regions).warnings:
        print(f"warning: {w}")
    states, reports = {}, {}
    for pose, frame in POSE_FRAMES.items():
        bpy.context.scene.frame_set(frame)
        states[pose] = evaluated_points(obj)
        r = reports[pose] = joint_report(mesh, mesh.points, states[pose], joints, regions)
        print(
            f"{pose:6s}: {r['n_folded']} folded nodes ({r['n_rest_folded']} at rest), crease bisection error "
            f"max {max(r['bisection_deg']):.2f} deg, kink at the junctions max {max(r['kink_deg']):.1f} deg, "
            f"band roughness {r['roughness_deg']:.1f} deg (rest {r['rest_roughness_deg']:.1f})"
        )
    for o in list(bpy.data.objects):  # the picture: the three baked poses side by side
        bpy.data.objects.remove(o)
    objects = []
    for k, (pose, p) in enumerate(states.items()):
        posed = core.SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
        objects.append(
            _common.add_simplex_object(
                f"hand_{pose}", posed, location=(1.4 * k, 0.0, 0.0), rotation=(np.radians(75), 0.0, 0.0)
            )
        )
    _common.render_objects(objects, args.out, args.width, args.height, elevation=10.0, lens=60.0, margin=0.95)
    print(f"wrote {args.out}")
    if args.turntable is not None or args.sheet is not None:
        from simplex_addon.operators import render

        grasp = objects[1]
        for o in list(bpy.data.objects):  # the still's camera rig too: the turntable makes its own
            if o is not grasp:
                bpy.data.objects.remove(o)
        grasp.location = (0.0, 0.0, 0.0)
        scene = bpy.context.scene
        render.setup_render(scene, "WORKBENCH", (320, 240) if args.turntable is None else (480, 360))
        n = 8 if args.turntable is None else 36
        render.setup_turntable(scene, [grasp], n_frames=n, elevation_deg=15.0, lens=50.0)
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            out = render.render_frames(scene, tmp, mp4=args.turntable is not None, png=args.sheet is not None)
            if args.sheet is not None:
                frames = out["frames"][:: max(1, len(out["frames"]) // 8)][:8]
                args.sheet.parent.mkdir(parents=True, exist_ok=True)
                render.contact_sheet(frames, args.sheet, columns=4)
                print(f"wrote {args.sheet}")
            if args.turntable is not None and out.get("video"):
                args.turntable.parent.mkdir(parents=True, exist_ok=True)
                __import__("shutil").copy(out["video"], args.turntable)
                print(f"wrote {args.turntable}")
    return {"reports": reports, "image": args.out, "n_joints": len(joints)}


if __name__ == "__main__":
    main()
