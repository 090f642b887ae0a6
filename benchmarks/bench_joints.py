"""Articulated joints (issue 11): folds, the crease's bisection, live posing speed, the bake.

    .venv/bin/python benchmarks/bench_joints.py [--quick] [--only TABLE ...] (TABLE: capsule, hand, live, bake, limbs,
    sizes, measured, propose, propose_hand, band)

The remeshed hands (tables 3, 6, 7 and 8) need Open3D, a benchmark-only dependency: ``.venv/bin/pip install
open3d-cpu``.

Tables:

1. A capsule (9,312 nodes, radius 0.5) bent at one joint by 30, 60, 90 and 120 degrees:
   folded nodes (``core.joint_checks.joint_report``: a node's neighbour triangle turned
   against its region's rigid motion, fitted from the positions), the crease's bisection
   error, the kink where the band meets the rigid parts (``kink_deg``: the largest angle
   between a junction node's normal and the rigid part's motion of its rest normal) and the
   time of a pose, for each band relaxation (``relax``): ``smooth`` (the default: the plane
   solve made tangent to the rigid parts, a band that would fold that way going back towards
   the plane solve or the blend, and a local repair), the blend alone, the Laplacian solve
   with the crease in its bisecting plane (``plane``), the free Laplacian solve, its least-squares form
   with the crease held (bilaplacian), the paper's ``(eps, phi)`` kernel (200 steps: the time
   baseline) and the star shape memory (200 steps). Three joint layouts: the one the issue
   measured (band 0.6 radius each side, hinge through the centre), the same band with the
   hinge half a radius towards the bend, and a band of 1.2 radii with that hinge; each with
   its fold bound (``core.joints.fold_free_range``), past which no relaxation can keep the
   band unfolded.
2. The hand (``examples/hand.py``): the flexion joints of the four fingers all at 30, 60,
   90, 120 degrees, the example's fist, and every one at its upper limit; the same measures
   (folds counted against the rest state: ``n_joint_folded``), and the joints whose limits
   pass their fold bound.
3. Live posing of the 20-joint hand at about 5k, 20k and 80k nodes (quadric decimations of
   the subdivided hand): a pose of the rig alone and a whole live update under bpy
   (the pose, the shape key written with ``foreach_set``, the depsgraph evaluated), updates a
   second; the baseline is one pose by the paper's kernel (200 steps). And the fist's folded
   nodes on these remeshed hands, counted against the rest state (the decimated meshes have
   nodes folded before any joint turns: those are not the joints' doing), for ``smooth`` and
   ``plane``.
   (about 5k: at 5,000 nodes the thumb's loops touch; the first size that fits is used.)
4. The bake of a 250-frame keyed hand animation (open -> grasp -> fist -> open) through
   ``object.simplex_joint_bake``: seconds and shape keys, against 10 frames baked with the
   paper's kernel (the previous default) scaled to 250.
5. Other limbs (issue 11's general check), one joint each with the hinge Joint from Selection
   proposes (``propose_axis_vertices`` for limits -10 / 120 degrees): capsules of radius 0.3,
   0.5 and 0.8 with bands of 0.6 to 1.5 radii (folded nodes / nodes folded under the local test
   alone), and the tips of the armadillo (subdivided once; twice without ``--quick``), bob and
   spot (subdivided once): the tips are the local maxima of the geodesic distance from the node
   nearest the centroid, the crease at 0.3 of that distance from the tip, the reference contour
   1.2 limb radii further. A joint whose reference side reaches past its crease along the limb
   (``core.fold_bound_remedy``: spot's hind legs, beside the udder) is measured again with the
   crease at 0.2 of the distance, the change the warning names.
6. The hand remeshed at 7k-120k nodes (``--quick``: 20k and 40k): folded nodes at the finger
   flexion joints' limits, in the fist and all at 120 degrees, and at 120 degrees again with
   those twelve hinges proposed for limits of 120 degrees; the joints whose fold bound is below
   120 degrees either way.
7. The fold-free range measured by posing (``core.joint_range.measured_fold_range``, what Add /
   Edit Joint now report) against the estimate (``fold_free_range``): for table 5's limbs (and the
   issue's capsule layout), the kitten, bunny, blub and fertility tips the notes name, and four
   joints of the hand at 7k / 20k (/ 80k without ``--quick``) nodes: the measured bound, the folded
   nodes when posed at the estimate, and the seconds a measurement takes; without ``--quick``, the
   named tips are also scanned every degree (the folds 5-degree steps miss where they come and go).
8. The hinge Joint from Selection proposes (``--only propose``): ``propose_axis_vertices`` (the
   geometric hinge, from the estimate) against ``core.joint_range.propose_measured_axis`` (the
   first of the geometric hinge and hinges along the bend measured fold-free over the limits):
   folded nodes at 90 / 105 / 120 degrees for each, their measured ranges, how many were
   measured and the seconds, on table 5/7's limbs and the named tips (limits -10 / 120), then
   (``--only propose_hand``, 8b) on the hand's 20 joints with examples/hand.py's own bends,
   shifts and limits (20k; and 40k without ``--quick``).
9. The band proposed with the hinge (``--only band``, ``core.joint_band.propose_measured_joint``): on
   the tips where no hinge clears -10 / 120 degrees, bands widened past the reference contour
   (``Joint.widen``); folded nodes at 30-120 degrees, the fixed rim's dent (``rim_dent``), the crease's
   bisection, the junction's kink and the band's roughness, the hinge search's choice against the
   proposal's; then tips of meshes the notes do not name, with a shorter band (0.8 limb radii).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests" / "core"))
sys.path.insert(0, str(REPO / "examples"))
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-bench-"))

from _joint_fixtures import capsule_mesh  # noqa: E402

from simplex_addon import core  # noqa: E402
from simplex_addon.core.contours import contour_from_plane  # noqa: E402
from simplex_addon.core.joint_checks import joint_report  # noqa: E402
from simplex_addon.core.joints import Joint, JointRig, fold_free_range, propose_axis_vertices, rim_dent  # noqa: E402

ANGLES = (30, 60, 90, 120)


def timed(fn, repeat=3):
    best, out = math.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def table_capsule(quick):
    mesh = capsule_mesh()
    R = 0.5
    face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
    moving = contour_from_plane(mesh, [0, 0, 0.5], [0, 0, 1])
    print(
        f"\n1. Capsule, {mesh.n_nodes:,} nodes, one joint: folded nodes / bisection error (deg) / kink "
        "at the junctions (deg) / ms a pose"
    )
    kinds = (
        ("smooth", "none", "plane", "laplacian", "bilaplacian", "paper")
        if quick
        else ("smooth", "none", "plane", "laplacian", "bilaplacian", "paper", "star")
    )
    for band, shift in ((0.6, 0.0), (0.6, 0.5), (1.2, 0.5)):
        ref = contour_from_plane(mesh, [0, 0, 0.5 - band * R], [0, 0, 1])
        axis = propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], offset=shift)
        j = Joint(moving, ref, face, axis_vertices=axis)
        rest = joint_report(mesh, mesh.points, mesh.points, [j], [core.joint_regions(mesh, j)])
        lo, hi = fold_free_range(mesh, j)
        print(
            f"   band {band} radius each side, hinge {shift} radius towards the bend "
            f"(rest roughness {rest['rest_roughness_deg']:.0f} deg; fold bound {math.degrees(hi):.0f} deg, "
            f"2 atan(L / rho) = {math.degrees(2 * math.atan(band / (1 - shift))):.0f} deg for a round limb)"
        )
        print(f"   {'relax':12s}" + "".join(f"{a:>26d} deg" for a in ANGLES))
        base_ms = None
        for kind in kinds:
            rig = JointRig(mesh, [j], relax=kind, relax_steps=200)
            cells = []
            for a in ANGLES:
                dt, p = timed(lambda rig=rig, a=a: rig.pose([math.radians(a)]), 1 if kind in ("paper", "star") else 3)
                r = joint_report(mesh, mesh.points, p, [j], rig.regions)
                cells.append(f"{r['n_folded']:5d} {r['bisection_deg'][0]:6.2f} {r['kink_deg'][0]:6.1f}{dt * 1e3:7.1f}")
                if kind == "paper":
                    base_ms = base_ms or dt
            print(f"   {kind:12s}" + "".join(f"{c:>30s}" for c in cells))
        print(f"   (paper's kernel: {base_ms * 1e3:.0f} ms a pose, the time baseline)")


def table_hand(quick):
    import hand

    mesh = hand.hand_mesh()
    joints, _ = hand.hand_joints(mesh)
    flex = np.array(
        [j.name.split(".")[1] in ("base", "middle", "end") and not j.name.startswith("thumb") for j in joints]
    )
    print(
        f"\n2. The hand's fingers ({mesh.n_nodes:,} nodes, {len(joints)} joints): the twelve finger flexion "
        "joints at once (the fist: examples/hand.py's; limits: each at its upper limit, 100/120/100 deg); "
        "folded nodes (not folded at rest) / largest bisection error (deg) / largest kink (deg) / ms; "
        "'plane, raw': without the untangling"
    )
    cols = [*ANGLES, "fist", "limits"]
    print(f"   {'relax':12s}" + "".join(f"{str(a):>26s} deg" if isinstance(a, int) else f"{a:>30s}" for a in cols))
    kinds = ("smooth", "none", "plane", "laplacian", "bilaplacian")
    for kind in kinds if quick else (*kinds, "paper"):
        for untangle in (True, False) if kind == "plane" else (True,):
            rig = JointRig(mesh, joints, relax=kind, relax_steps=200, untangle=untangle)
            cells = []
            for a in cols:
                if a == "fist":
                    angles, clamp = hand.pose_angles(joints, "fist"), True
                elif a == "limits":  # every finger flexion joint at its upper limit
                    angles, clamp = np.where(flex, 10.0, 0.0), True
                else:
                    angles, clamp = np.where(flex, math.radians(a), 0.0), False
                dt, p = timed(
                    lambda rig=rig, angles=angles, clamp=clamp: rig.pose(angles, clamp=clamp),
                    1 if kind == "paper" else 3,
                )
                r = joint_report(mesh, mesh.points, p, joints, rig.regions)
                worst = max(b for b, f in zip(r["bisection_deg"], flex) if f)
                kink = max(k for k, f in zip(r["kink_deg"], flex) if f)
                cells.append(f"{r['n_joint_folded']:5d} {worst:6.2f} {kink:6.1f}{dt * 1e3:7.1f}")
            label = kind if untangle or kind != "plane" else "plane, raw"
            print(f"   {label:12s}" + "".join(f"{c:>30s}" for c in cells))
    rig = JointRig(mesh, joints)
    print("   fold bounds (core.joints.fold_free_range) below the upper limit:")
    for j, (lo, hi) in zip(joints, rig.fold_free):
        if j.limits[1] > hi or j.limits[0] < lo:
            print(
                f"     {j.name:14s} limits {math.degrees(j.limits[0]):5.0f} / {math.degrees(j.limits[1]):4.0f} deg, "
                f"bound {math.degrees(lo):5.0f} / {math.degrees(hi):4.0f} deg"
            )


def hand_at(n_target):
    """The hand remeshed to about ``n_target`` triangles (= simplex nodes), by Open3D's quadric decimation
    (a benchmark-only dependency, not in requirements.txt: ``.venv/bin/pip install open3d-cpu``)."""
    import hand
    import trimesh

    try:
        import open3d as o3d
    except ImportError as exc:
        raise SystemExit(
            f"the remeshed hands (tables 3, 6, 7 and 8) need Open3D, which is not installed ({exc}): "
            "`.venv/bin/pip install open3d-cpu`, or leave those tables out with --only"
        ) from exc

    m = trimesh.load(hand.HAND, process=False)
    v, f = trimesh.remesh.subdivide(m.vertices, m.faces)
    v, f = trimesh.remesh.subdivide(v, f)  # 153k triangles
    om = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    om = om.simplify_quadric_decimation(target_number_of_triangles=int(n_target))
    tm = trimesh.Trimesh(np.asarray(om.vertices), np.asarray(om.triangles), process=True)
    return tm.vertices, tm.faces


def table_live(quick):
    import bpy
    import hand

    from simplex_addon import register
    from simplex_addon.operators.ops import joints as joint_ops

    register()
    print(
        "\n3. Live posing, 20 joints (the hand remeshed): a pose / a whole live update under bpy; "
        "updates a second; baseline: a pose by the paper's kernel (200 steps)"
    )
    print(
        f"   {'nodes':>8s} {'pose ms':>9s} {'update ms':>10s} {'updates/s':>10s} {'paper ms':>9s} {'ratio':>7s}"
        "   pose CPU ms smooth / plane: all bones, one bone   fist: folded at rest, by the joints (smooth / plane); "
        "every finger flexion joint at its upper limit (smooth)   "
        "the cache check of an update (CPU ms, share of the update's wall time)   "
        "a whole update's CPU time (all threads, median of 8) and updates a CPU second"
    )
    sizes = [5000, 20000] if quick else [5000, 20000, 80000]
    while sizes:
        n = sizes.pop(0)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        v, f = hand_at(n)
        mesh = core.from_triangles(v, f)
        try:
            joints, contours = hand.hand_joints(mesh)
        except core.SimplexError as exc:
            print(
                f"   {mesh.n_nodes:8,d}  the hand's joints do not fit at this resolution ({exc}); "
                f"{int(n * 1.4):,} instead"
            )
            sizes.insert(0, int(n * 1.4))
            continue
        obj, arm = build_hand_object(bpy, mesh, joints, contours)
        rig, specs = joint_ops._rig_for(obj, arm)
        grasp = hand.pose_angles(rig.joints, "grasp")
        t_pose, _ = timed(lambda rig=rig, grasp=grasp: rig.pose(grasp))
        setattr(obj, joint_ops.LIVE_ATTR, True)
        pbs = [arm.pose.bones[s["bone"]] for s in specs]
        k = [0]

        def one_update(k=k, pbs=pbs, grasp=grasp):
            k[0] += 1
            scale = 0.5 + 0.5 * math.sin(0.3 * k[0])
            for pb, a in zip(pbs, grasp):
                pb.rotation_euler = (scale * a, 0.0, 0.0)
            bpy.context.view_layer.update()  # the depsgraph handler poses and writes; evaluated here

        t_upd = min(timed(one_update, 1)[0] for _ in range(8))
        # the same update's CPU time, every thread of the process (the depsgraph's too): on a shared
        # machine the wall clock measures the other jobs, this does not (the median of 8)
        cpu_upd = []
        for _ in range(8):
            t = time.process_time()
            one_update()
            cpu_upd.append(time.process_time() - t)
        c_upd = float(np.median(cpu_upd))
        # the cache check every live update makes before it poses (a hit of _rig_for: the joints,
        # contours and positions compared with the cached rig's), CPU time
        checks = []
        for _ in range(20):
            t = time.thread_time()
            joint_ops._rig_for(obj, arm)
            checks.append(time.thread_time() - t)
        t_check = float(np.median(checks))
        paper = JointRig(mesh, rig.joints, relax="paper", relax_steps=200)
        t = time.perf_counter()
        try:
            paper.pose(grasp)
            t_paper = time.perf_counter() - t
            base = f"{t_paper * 1e3:9.0f} {t_paper / t_upd:6.0f}x"
        except core.SimplexError as exc:  # the explicit kernel can diverge on a finer hand
            base = f"{'diverged':>9s} (at {time.perf_counter() - t:.1f} s: {str(exc)[:40]}...)"
        fist = hand.pose_angles(rig.joints, "fist")
        counts = []
        plane_rig = JointRig(mesh, rig.joints, relax="plane", regions=rig.regions)
        for kind in ("smooth", "plane"):
            other = rig if kind == rig.relax else plane_rig
            r = joint_report(mesh, mesh.points, other.pose(fist), rig.joints, rig.regions)
            counts.append(r["n_joint_folded"])
        flex = np.array(
            [j.name.split(".")[1] in ("base", "middle", "end") and not j.name.startswith("thumb") for j in rig.joints]
        )
        at_limits = joint_report(mesh, mesh.points, rig.pose(np.where(flex, 10.0, 0.0)), rig.joints, rig.regions)
        # the pose's CPU time (thread_time: less disturbed by a shared machine than the wall
        # clock), smooth against plane in turns over the same live series of poses
        cpu = {"smooth": [], "plane": []}
        for k in range(10):
            angles = (0.5 + 0.5 * math.sin(0.3 * (k + 1))) * grasp
            for kind, r_ in (("smooth", rig), ("plane", plane_rig)):
                t = time.thread_time()
                r_.pose(angles)
                cpu[kind].append(time.thread_time() - t)
        c_s, c_p = (float(np.median(cpu[k])) * 1e3 for k in ("smooth", "plane"))
        # one bone moving (index.middle), the others held at the grasp: the bands it does not
        # reach are not tested again
        one = {"smooth": [], "plane": []}
        k_one = [j.name for j in rig.joints].index("index.middle")
        for k in range(10):
            angles = grasp.copy()
            angles[k_one] *= 0.5 + 0.5 * math.sin(0.3 * (k + 1))
            for kind, r_ in (("smooth", rig), ("plane", plane_rig)):
                t = time.thread_time()
                r_.pose(angles)
                one[kind].append(time.thread_time() - t)
        o_s, o_p = (float(np.median(one[k])) * 1e3 for k in ("smooth", "plane"))
        print(
            f"   {mesh.n_nodes:8,d} {t_pose * 1e3:9.1f} {t_upd * 1e3:10.1f} {1.0 / t_upd:10.1f} {base}"
            f"   {c_s:6.1f} / {c_p:6.1f} ({c_s / c_p:4.2f}x)   {o_s:6.1f} / {o_p:6.1f} ({o_s / o_p:4.2f}x)"
            f"   {r['n_rest_folded']:4d}, {counts[0]} / {counts[1]}; limits {at_limits['n_joint_folded']}"
            f"   check {t_check * 1e3:.2f} ms ({t_check / t_upd * 100:.1f} % of an update)"
            f"   update CPU {c_upd * 1e3:.1f} ms ({1.0 / c_upd:.1f} a CPU second)"
        )


def build_hand_object(bpy, mesh, joints, contours):
    """The converted hand as a Blender object with its contours and joints added through the operators."""
    from blender_helpers import add_mesh_object  # noqa: F401  (tests/blender on the path below)

    from simplex_addon.operators import bridge
    from simplex_addon.operators.ops.contours import save_contours

    pts, off, fv, _ = core.to_polygons(mesh)
    edges, corner_edges = core.to_polygon_edges(mesh)
    me = bridge.write_polygons("hand", pts, off, fv, edges, corner_edges)
    bridge.mark_simplex(me, mesh)
    obj = bpy.data.objects.new("hand", me)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    save_contours(
        obj, {k: {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": False} for k, c in contours.items()}
    )
    names = {id(c): k for k, c in contours.items()}
    for j in joints:
        a, b = j.axis_vertices
        mov = names[id(j.moving)]
        pos = list(j.moving.nodes)
        assert bpy.ops.object.simplex_joint_add(
            name=j.name,
            moving=mov,
            reference=names[id(j.reference)],
            face=j.face,
            axis_a=a,
            axis_b=b,
            limit_min=j.limits[0],
            limit_max=j.limits[1],
        ) == {"FINISHED"}
        del pos
    return obj, obj["simplex_joint_armature"]


def table_bake(quick):
    import bpy
    import hand

    from simplex_addon.operators.bake import baked_key_names
    from simplex_addon.operators.ops import joints as joint_ops

    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh = hand.hand_mesh()
    joints, contours = hand.hand_joints(mesh)
    obj, arm = build_hand_object(bpy, mesh, joints, contours)
    specs = joint_ops.load_joints(obj)
    keyed = {"open": 1, "grasp": 80, "fist": 160}
    for pose, frame in list(keyed.items()) + [("open", 250)]:
        for s, a in zip(specs, hand.pose_angles(joints, pose)):
            pb = arm.pose.bones[s["bone"]]
            pb.rotation_euler = (a, 0.0, 0.0)
            pb.keyframe_insert("rotation_euler", frame=frame)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 250
    t, c = time.perf_counter(), time.process_time()
    assert bpy.ops.object.simplex_joint_bake() == {"FINISHED"}
    t_bake, c_bake = time.perf_counter() - t, time.process_time() - c  # wall, and CPU (every thread)
    n_keys = len(baked_key_names(obj, joint_ops.JOINT_PREFIX))
    t, c = time.perf_counter(), time.process_time()
    assert bpy.ops.object.simplex_joint_bake(relax="plane") == {"FINISHED"}
    t_plane, c_plane = time.perf_counter() - t, time.process_time() - c
    scene.frame_end = 10
    t = time.perf_counter()
    assert bpy.ops.object.simplex_joint_bake(relax="paper", relax_steps=200) == {"FINISHED"}
    t_paper = (time.perf_counter() - t) * 25.0
    print(
        f"\n4. Bake, the hand ({mesh.n_nodes:,} nodes, 20 joints), 250 keyed frames: {t_bake:.2f} s "
        f"(CPU {c_bake:.2f} s), {n_keys} shape keys (one per distinct pose); relax='plane' in the same run: "
        f"{t_plane:.2f} s (CPU {c_plane:.2f} s; {t_bake / t_plane:.2f}x wall, {c_bake / c_plane:.2f}x CPU); "
        f"the paper's kernel: {t_paper:.0f} s "
        f"(10 frames x 25), {t_paper / t_bake:.0f}x"
    )


def _data_mesh(name, subdivisions=0):
    """A closed mesh of ``../shared/data/closed`` (OBJ read by hand: their textures need PIL)."""
    import trimesh

    path = REPO.parent / "shared" / "data" / "closed" / name
    if path.suffix == ".obj":
        vs, fs = [], []
        for line in path.read_text().splitlines():
            t = line.split()
            if t and t[0] == "v":
                vs.append([float(x) for x in t[1:4]])
            elif t and t[0] == "f":
                fs.append([int(x.split("/")[0]) - 1 for x in t[1:4]])
        m = trimesh.Trimesh(np.array(vs), np.array(fs), process=True)
    else:
        m = trimesh.load(path, process=True, force="mesh")
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    for _ in range(subdivisions):
        v, f = trimesh.remesh.subdivide(v, f)
    return core.from_triangles(v, f)


def _geodesic(mesh, source):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    e, p = mesh.edges, mesh.points
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    g = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)
    return dijkstra(g, directed=False, indices=[int(source)], min_only=True)


def _limb_joint(mesh, tip, s, band, limits):
    """A joint at geodesic distance ``s`` from ``tip``, its reference contour ``band`` further, the
    hinge proposed for ``limits`` (Joint from Selection's ``propose_axis_vertices``). On a mesh of
    several pieces the level function off the tip's piece (where the geodesic distance is infinite)
    is taken as far beyond both contours."""
    from simplex_addon.core.contours import contour_from_level

    g = _geodesic(mesh, tip).ravel()
    g = np.where(np.isfinite(g), g, 2.0 * (s + band) + g[np.isfinite(g)].max())
    p, e = mesh.points, mesh.edges
    edge = float(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1).mean())

    def loop(at):
        return contour_from_level(mesh, g - at, near=p[np.abs(g - at) < 2 * edge].mean(axis=0))

    mov, ref = loop(s), loop(s + band)
    face = int(mesh.corner_faces[int(tip), 0])
    axis = propose_axis_vertices(mesh, mov, ref, face, limits=limits)
    return Joint(mov, ref, face, axis_vertices=axis, limits=limits, name=f"tip {tip}")


def table_limbs(quick):
    """Joints on other limbs: folded nodes at 30/60/90/120 deg with the proposed hinge."""
    from simplex_addon.core.joint_checks import neighbour_normals

    limits = (-math.radians(10), math.radians(120))
    print(
        "\n5. Other limbs, one joint each, the hinge from propose_axis_vertices for limits -10 / 120 deg: "
        "folded nodes (n_joint_folded) at 30 / 60 / 90 / 120 deg, and (capsules) those whose normal points "
        "against their neighbours' mean (the local test alone)"
    )
    for radius, height, sections in ((0.5, 4.0, 48), (0.3, 4.0, 32), (0.8, 5.0, 64), (0.5, 4.0, 24)):
        mesh = capsule_mesh(radius=radius, height=height, sections=sections)
        nb = np.asarray(mesh.neighbors)
        face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
        moving = contour_from_plane(mesh, [0, 0, 0.3], [0, 0, 1])
        for band in (0.6, 0.8, 1.0, 1.5):
            ref = contour_from_plane(mesh, [0, 0, 0.3 - band * radius], [0, 0, 1])
            axis = propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], limits=limits)
            j = Joint(moving, ref, face, axis_vertices=axis, limits=limits)
            rig = JointRig(mesh, [j])
            cells = []
            for a in ANGLES:
                p = rig.pose([math.radians(a)])
                r = joint_report(mesh, mesh.points, p, [j], rig.regions)
                n1 = neighbour_normals(p, nb)
                local = (np.einsum("ij,ij->i", n1, n1[nb].mean(axis=1)) < 0) & ~r["rest_folded"]
                cells.append(f"{r['n_joint_folded']}/{int(local.sum())}")
            print(
                f"   capsule radius {radius}, {mesh.n_nodes:,} nodes, band {band} radii, hinge "
                f"{mesh.points[list(axis)].mean(axis=0)[0] / radius:+.2f} radius, bound "
                f"{math.degrees(rig.fold_free[0][1]):.0f} deg: " + " / ".join(cells)
            )
    meshes = [("armadillo_1k.off", 1), ("bob_tri.obj", 0), ("spot_triangulated.obj", 1)]
    if not quick:
        meshes.insert(1, ("armadillo_1k.off", 2))
    for name, sub in meshes:
        mesh = _data_mesh(name, sub)
        p, nb = mesh.points, np.asarray(mesh.neighbors)
        body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
        g = _geodesic(mesh, body)
        top = g.copy()
        for _ in range(8):  # the tips: local maxima of the distance from the body over 8 rings
            top = np.maximum(top, top[nb].max(axis=1))
        tips = np.flatnonzero(g >= top - 1e-12)
        tips = tips[np.argsort(-g[tips])][:8]
        print(f"   {name}, subdivided {sub}x: {mesh.n_nodes:,} nodes, {len(tips)} tips")
        for tip in tips:
            s = 0.3 * g[tip]  # the crease at 0.3 of the tip's distance from the body
            try:
                first = _limb_joint(mesh, tip, s, 0.3 * s, limits)
                q = p[first.moving.nodes]
                r0 = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
                j = _limb_joint(mesh, tip, s, 1.2 * r0, limits)  # band 1.2 limb radii
                rig = JointRig(mesh, [j])
            except core.SimplexError as exc:
                print(f"     tip {tip}: no joint ({str(exc)[:70]})")
                continue
            cells = [
                joint_report(mesh, p, rig.pose([math.radians(a)]), [j], rig.regions)["n_joint_folded"] for a in ANGLES
            ]
            print(
                f"     tip {tip} (radius {r0:.3f}, band {int(rig.regions[0].band.sum())} nodes, bound "
                f"{math.degrees(rig.fold_free[0][1]):.0f} deg): " + " / ".join(str(c) for c in cells)
            )
            if rig.warnings and "reaches past the crease" in rig.warnings[0]:
                # the remedy the warning names: the crease further along the limb (0.2 of the distance)
                j = _limb_joint(mesh, tip, 0.2 * g[tip], 1.2 * r0, limits)
                rig = JointRig(mesh, [j])
                cells = [
                    joint_report(mesh, p, rig.pose([math.radians(a)]), [j], rig.regions)["n_joint_folded"]
                    for a in ANGLES
                ]
                print(
                    f"       its reference side reaches past the crease; the crease at 0.2 of the distance: "
                    f"bound {math.degrees(rig.fold_free[0][1]):.0f} deg: " + " / ".join(str(c) for c in cells)
                )


def table_sizes(quick):
    """The hand remeshed: folded nodes at its limits, in the fist and with every finger flexion joint at 120 deg."""
    import hand

    print(
        "\n6. The hand remeshed (quadric decimations of the subdivided hand, as in table 3; 9.6k: "
        "hand_surface.off itself): folded nodes (n_joint_folded) with every finger flexion joint at its "
        "upper limit (100 / 120 / 100 deg), in the fist, with all twelve at 120 deg; then the same twelve "
        "with their hinges proposed for limits of -10 / 120 deg (propose_axis_vertices, the rest as "
        "examples/hand.py): at 120 deg, and the flexion joints whose fold bound is below 120 deg"
    )
    lim = (-math.radians(10), math.radians(120))
    for n_target in (20_000, 40_000) if quick else (None, 7_000, 20_000, 40_000, 80_000, 120_000):
        mesh = hand.hand_mesh() if n_target is None else core.from_triangles(*hand_at(n_target))
        try:
            joints, _ = hand.hand_joints(mesh)
        except core.SimplexError as exc:
            print(f"   {mesh.n_nodes:7,d} nodes: no hand ({str(exc)[:60]})")
            continue
        flex = np.array(
            [j.name.split(".")[1] in ("base", "middle", "end") and not j.name.startswith("thumb") for j in joints]
        )
        cells = []
        for js in (joints, None):
            if js is None:  # the flexion joints' hinges proposed for 120 deg
                js = [
                    Joint(
                        j.moving,
                        j.reference,
                        j.face,
                        propose_axis_vertices(
                            mesh, j.moving, j.reference, j.face, bend=hand.PALM, offset=hand.HINGE_SHIFT, limits=lim
                        ),
                        limits=lim,
                        name=j.name,
                    )
                    if f
                    else j
                    for j, f in zip(joints, flex)
                ]
            rig = JointRig(mesh, js)
            poses = [(np.where(flex, math.radians(120), 0.0), False)]
            if js is joints:
                poses = [(np.where(flex, 10.0, 0.0), True), (hand.pose_angles(joints, "fist"), True), *poses]
            for angles, clamp in poses:
                p = rig.pose(angles, clamp=clamp)
                cells.append(joint_report(mesh, mesh.points, p, rig.joints, rig.regions)["n_joint_folded"])
            short = [
                f"{j.name} {math.degrees(hi):.0f}"
                for j, f, (_, hi) in zip(rig.joints, flex, rig.fold_free)
                if f and hi < math.radians(120)
            ]
            cells.append(", ".join(short) or "none")
        print(
            f"   {mesh.n_nodes:7,d} nodes: limits {cells[0]}, fist {cells[1]}, 120 deg {cells[2]} "
            f"(bounds below 120: {cells[3]}); hinges for 120: 120 deg {cells[4]} (bounds below 120: {cells[5]})"
        )


NAMED_TIPS = (  # the tips issue 11's notes name: the estimate too high (folds inside it) or too low
    ("kitten.nf20k.off", 0, (14, 15666, 12584, 12512)),
    ("bunny.off", 0, (308,)),
    ("blub_triangulated.obj", 0, (9514,)),
    ("fertility.off", 0, (2372, 8227)),
)


_BETWEEN_COST = [0.0, 0.0, 0, 0]  # table 7: seconds and poses without / with the check between samples


def _measured_row(mesh, j, label, fine=False):
    """One row of table 7: the estimate, the measurement, the folds at the estimate, the seconds
    (``fine``: and the first fold of a scan every degree of the high side, what the 5-degree steps
    can miss where folds come and go)."""
    from simplex_addon.core.joint_range import measured_fold_range

    lo_limit, hi_limit = j.limits
    t = time.perf_counter()
    reg = core.joint_regions(mesh, j)
    lo, hi = fold_free_range(mesh, j, reg)
    t_est = time.perf_counter() - t
    ext = (-math.degrees(lo_limit), math.degrees(hi_limit))
    m0 = measured_fold_range(mesh, j, reg, max_degrees=ext, between=False)  # the coarse samples alone
    m = measured_fold_range(mesh, j, reg, max_degrees=ext)  # and the check between them (the default)
    _BETWEEN_COST[0] += m0.seconds
    _BETWEEN_COST[1] += m.seconds
    _BETWEEN_COST[2] += len(m0.samples)
    _BETWEEN_COST[3] += len(m.samples)
    rig = JointRig(mesh, [j], regions=[reg])
    at = min(hi, math.pi)
    n_at = joint_report(mesh, mesh.points, rig.pose([at], clamp=False), [j], rig.regions)["n_joint_folded"]
    if m.high_reached:
        said = f">= {math.degrees(m.high):.0f} (none to the limit)"
    else:
        said = f"{math.degrees(m.high):5.1f} ({m.high_folds} at {math.degrees(m.high_fold):.1f})"
    low = "" if m.low_reached else f", low side folds from {math.degrees(m.low_fold):.1f}"
    if n_at > 0:
        verdict = "too high: folds at it"
    elif hi > m.high + math.radians(1.5) and not m.high_reached:
        verdict = "too high: folds inside"
    elif hi < m.high - math.radians(1.5):
        verdict = "too low"
    elif m.high_reached:
        verdict = "holds to the limit"
    else:
        verdict = "agrees"
    coarse = (
        "same"
        if (m0.high, m0.low) == (m.high, m.low)
        else (f"steps alone {math.degrees(m0.low):.1f} / {math.degrees(m0.high):.1f}")
    )
    print(
        f"     {label:38s} estimate {math.degrees(hi):5.1f}  measured {said:26s} folds at the estimate "
        f"{n_at:4d}  estimate {verdict:22s} {m.seconds:5.1f} s ({len(m.samples)} poses, {m.between} between; "
        f"without the check between samples {len(m0.samples)} poses {m0.seconds:.1f} s, {coarse}; "
        f"estimate {t_est * 1e3:.0f} ms){low}"
    )
    if fine:
        f = measured_fold_range(
            mesh, j, reg, step_degrees=1.0, max_degrees=(0.0, math.degrees(hi_limit)), between=False
        )
        first = "none" if f.high_fold is None else f"{math.degrees(f.high_fold):.0f} ({f.high_folds} nodes)"
        print(f"       every degree: first fold {first}, {f.seconds:.1f} s ({len(f.samples)} poses)")
    return m


def table_measured(quick):
    """The fold-free range measured by posing (core.joint_range) against the estimate (fold_free_range)."""
    limits = (-math.radians(10), math.radians(120))
    print(
        "\n7. The fold-free range measured by posing each joint alone (core.joint_range.measured_fold_range: "
        "every 5 deg up to the limits -10 / 120 deg, then bisected to 1 deg) against the estimate "
        "(fold_free_range), the folded nodes when posed at the estimate, and the seconds to measure (the "
        "rig built once). The limbs of table 5 (the hinge proposed for the limits), the tips the notes name, "
        "then hand joints"
    )
    for radius, height, sections in ((0.5, 4.0, 48), (0.3, 4.0, 32), (0.8, 5.0, 64), (0.5, 4.0, 24)):
        mesh = capsule_mesh(radius=radius, height=height, sections=sections)
        face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
        moving = contour_from_plane(mesh, [0, 0, 0.3], [0, 0, 1])
        print(f"   capsule radius {radius}, {mesh.n_nodes:,} nodes")
        for band in (0.6, 0.8, 1.0, 1.5):
            ref = contour_from_plane(mesh, [0, 0, 0.3 - band * radius], [0, 0, 1])
            axis = propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], limits=limits)
            _measured_row(mesh, Joint(moving, ref, face, axis_vertices=axis, limits=limits), f"band {band} radii")
        if radius == 0.5 and sections == 48:  # the layout: band 0.6 radius, hinge through the centre
            ref = contour_from_plane(mesh, [0, 0, 0.3 - 0.6 * radius], [0, 0, 1])
            axis = propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], offset=0.0)
            _measured_row(mesh, Joint(moving, ref, face, axis_vertices=axis, limits=limits), "the issue's layout")
    meshes = [("armadillo_1k.off", 1, None), ("bob_tri.obj", 0, None), ("spot_triangulated.obj", 1, None)]
    if not quick:
        meshes.insert(1, ("armadillo_1k.off", 2, None))
    meshes += NAMED_TIPS
    for name, sub, named in meshes:
        mesh = _data_mesh(name, sub)
        p, nb = mesh.points, np.asarray(mesh.neighbors)
        body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
        g = _geodesic(mesh, body)
        if named is None:
            top = g.copy()
            for _ in range(8):  # the tips as table 5 finds them
                top = np.maximum(top, top[nb].max(axis=1))
            tips = np.flatnonzero(g >= top - 1e-12)
            tips = tips[np.argsort(-g[tips])][:8]
        else:
            tips = np.asarray(named)
        print(f"   {name}, subdivided {sub}x: {mesh.n_nodes:,} nodes" + (" (the named tips)" if named else ""))
        for tip in tips:
            s = 0.3 * g[tip]
            try:
                first = _limb_joint(mesh, tip, s, 0.3 * s, limits)
                q = p[first.moving.nodes]
                r0 = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
                j = _limb_joint(mesh, tip, s, 1.2 * r0, limits)
                _measured_row(mesh, j, f"tip {tip}", fine=named is not None and not quick)
            except core.SimplexError as exc:
                print(f"     tip {tip}: no joint ({str(exc)[:70]})")
    import hand

    for n_target in (7_000, 20_000) if quick else (7_000, 20_000, 80_000):
        mesh = core.from_triangles(*hand_at(n_target))
        try:
            joints, _ = hand.hand_joints(mesh)
        except core.SimplexError as exc:
            print(f"   hand {mesh.n_nodes:,} nodes: no hand ({str(exc)[:60]})")
            continue
        print(f"   the hand, {mesh.n_nodes:,} nodes (examples/hand.py's joints and limits)")
        for j in joints:
            if j.name in ("index.base", "index.end", "thumb.base", "little.middle"):
                _measured_row(mesh, j, f"{j.name} [{math.degrees(j.limits[0]):.0f}, {math.degrees(j.limits[1]):.0f}]")
    s0, s1, p0, p1 = _BETWEEN_COST
    print(
        f"   the check between samples (measured_fold_range's between): {p1} poses against {p0} for the 5-deg "
        f"steps alone ({p1 / max(p0, 1):.2f}x), {s1:.1f} s against {s0:.1f} s ({s1 / max(s0, 1e-9):.2f}x, one run)"
    )


def _propose_row(mesh, moving, ref, face, label, limits, bend=None, offset=0.0):
    """One row of table 8: the geometric hinge against the measured choice (propose_measured_axis)."""
    from simplex_addon.core.joint_range import propose_measured_axis

    t = time.perf_counter()
    geo = propose_axis_vertices(mesh, moving, ref, face, bend=bend, offset=offset, limits=limits)
    t_geo = time.perf_counter() - t
    hp = propose_measured_axis(mesh, moving, ref, face, bend=bend, offset=offset, limits=limits)
    assert hp.candidates[0][1] == geo, (hp.candidates[0][1], geo)
    angles = [a for a in (90, 105, 120) if math.radians(a) <= limits[1] + 1e-9] or [math.degrees(limits[1])]
    cells = []
    for axis in (geo, hp.axis):
        j = Joint(moving, ref, face, axis_vertices=axis, limits=limits)
        rig = JointRig(mesh, [j])
        n = [
            joint_report(mesh, mesh.points, rig.pose([math.radians(a)], clamp=False), [j], rig.regions)[
                "n_joint_folded"
            ]
            for a in angles
        ]
        cells.append("/".join(str(x) for x in n))
    m0 = hp.candidates[0][2]
    m1 = hp.candidates[hp.chosen][2]
    print(
        f"     {label:34s} at {'/'.join(f'{a:.0f}' for a in angles)}: geometric {cells[0]:9s} measured-choice "
        f"{cells[1]:9s} range geometric {math.degrees(m0.low):.0f}..{math.degrees(m0.high):.1f}, chosen "
        f"[{hp.chosen}: shift {hp.candidates[hp.chosen][0]:.2f}] "
        f"{math.degrees(m1.low):.0f}..{math.degrees(m1.high):.1f}"
        f" ({'covers' if hp.covers else 'NONE covers'}); {len(hp.candidates)} measured in {hp.seconds:.1f} s "
        f"(geometric alone {t_geo:.2f} s)",
        flush=True,
    )
    return hp


def table_propose(quick):
    """Joint from Selection's hinge: the geometric proposal against the first measured fold-free one."""
    limits = (-math.radians(10), math.radians(120))
    print(
        "\n8. The proposed hinge: propose_axis_vertices (geometric: the estimate's shift) against "
        "core.joint_range.propose_measured_axis (the first of the geometric hinge and the 0-1.5 radius grid "
        "along the bend whose measured fold-free range covers the limits, else the widest): folded nodes "
        "(n_joint_folded) at 90/105/120 deg (those within the limits), measured ranges, seconds. Limbs of "
        "tables 5/7 and the named tips for limits -10/120, then the hand's 20 joints (their own limits)"
    )
    meshes = [("armadillo_1k.off", 1, None), ("bob_tri.obj", 0, None), ("spot_triangulated.obj", 1, None)]
    meshes += list(NAMED_TIPS)
    if not quick:
        meshes.insert(1, ("armadillo_1k.off", 2, None))
    for name, sub, named in meshes:
        mesh = _data_mesh(name, sub)
        p, nb = mesh.points, np.asarray(mesh.neighbors)
        body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
        g = _geodesic(mesh, body)
        if named is None:
            top = g.copy()
            for _ in range(8):
                top = np.maximum(top, top[nb].max(axis=1))
            tips = np.flatnonzero(g >= top - 1e-12)
            tips = tips[np.argsort(-g[tips])][:8]
        else:
            tips = np.asarray(named)
        print(f"   {name}, subdivided {sub}x: {mesh.n_nodes:,} nodes", flush=True)
        for tip in tips:
            s = 0.3 * g[tip]
            try:
                first = _limb_joint(mesh, tip, s, 0.3 * s, limits)
                q = p[first.moving.nodes]
                r0 = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
                j = _limb_joint(mesh, tip, s, 1.2 * r0, limits)
                _propose_row(mesh, j.moving, j.reference, j.face, f"tip {tip}", limits)
            except core.SimplexError as exc:
                print(f"     tip {tip}: no joint ({str(exc)[:70]})")
    table_propose_hand(quick)


def table_propose_hand(quick):
    """Table 8's hand rows alone: each of examples/hand.py's 20 joints, its own bend, shift and limits."""
    import hand

    import simplex_addon.core.joints as core_joints

    print("\n8b. The proposed hinge on the hand (as table 8)")
    for n_target in (20_000,) if quick else (20_000, 40_000):
        mesh = core.from_triangles(*hand_at(n_target))
        calls, plain = [], core_joints.propose_axis_vertices

        def record(*args, _calls=calls, _plain=plain, **kw):  # hand.py's proposals, in its joints' order
            _calls.append((args, kw))
            return _plain(*args, **kw)

        core_joints.propose_axis_vertices = record
        try:
            joints, _ = hand.hand_joints(mesh)
        finally:
            core_joints.propose_axis_vertices = plain
        print(f"   the hand, {mesh.n_nodes:,} nodes (examples/hand.py's joints, bends and limits)", flush=True)
        for j, (args, kw) in zip(joints, calls):
            m, r, f = args[1:4]
            assert plain(*args, **kw) == tuple(j.axis_vertices)
            lim = tuple(j.limits)  # abduction: hand.py proposes without limits; measured for the joint's
            label = f"{j.name} [{math.degrees(lim[0]):.0f}, {math.degrees(lim[1]):.0f}]"
            _propose_row(mesh, m, r, f, label, lim, bend=kw.get("bend"), offset=kw.get("offset", 0.0))


BAND_TIPS = (  # (mesh, subdivisions, tip, band in limb radii): where no hinge along the bend clears -10 / 120
    ("bunny.off", 0, 308, 1.2),
    ("spot_triangulated.obj", 1, 7619, 1.2),
    ("spot_triangulated.obj", 1, 1770, 1.2),
    ("fertility.off", 0, 739, 1.2),
    ("../open/lion.off", 0, 8794, 1.2),
)
BAND_OTHERS = (  # meshes and layouts nobody tuned for: a shorter band (0.8 limb radii)
    ("blub_triangulated.obj", 0, 5665, 0.8),
    ("blub_triangulated.obj", 0, 9514, 0.8),
    ("kitten.nf20k.off", 0, 14, 0.8),
    ("kitten.nf20k.off", 0, 12512, 0.8),
)


def _band_cells(mesh, joint, degrees):
    rig = JointRig(mesh, [joint])
    folds, bis, dents = [], [], []
    for a in degrees:
        posed = rig.pose([math.radians(a)], clamp=False)
        r = joint_report(mesh, mesh.points, posed, [joint], rig.regions)
        folds.append(r["n_joint_folded"])
        bis.append(r["bisection_deg"][0])
        dents.append(rim_dent(mesh, posed, rig.regions)[0])
    return (
        f"{'/'.join(str(x) for x in folds):14s} rim dent at 90/120 {dents[2]['dent_deg']:3.0f}/"
        f"{dents[-1]['dent_deg']:3.0f} deg ({dents[-1]['n_dented']} of {dents[-1]['n_rim']} rim nodes > 30, "
        f"{dents[-1]['n_rough']} past the rest bend within two rings), "
        f"bisection at 90/120 "
        f"{bis[2]:4.1f}/{bis[-1]:4.1f} deg, kink at 120 {r['kink_deg'][0]:3.0f}, roughness at 120 "
        f"{r['roughness_deg']:3.0f} (rest {r['rest_roughness_deg']:3.0f})"
    )


def table_band(quick):
    """Table 9: the band widened past the reference contour (Joint.widen, core.joint_band.propose_measured_joint)."""
    from simplex_addon.core.joint_band import propose_measured_joint

    limits = (-math.radians(10), math.radians(120))
    degrees = (30, 60, 90, 105, 120)
    print(
        "\n9. The band proposed with the hinge (core.joint_band.propose_measured_joint): where no hinge along the "
        "bend measures fold-free over -10 / 120 deg, bands widened past the reference contour (0.5 / 1.0 / 1.5 of "
        "their length). Folded nodes (n_joint_folded) at 30/60/90/105/120 deg with the hinge search's choice "
        "(widen 0) -> the proposal's; the fixed rim's dent (core.joints.rim_dent: the largest rise, posed against "
        "rest, of a rim node's angle to its neighbours' mean normal; the fold check does not see it); the crease's "
        "bisection error, the junction's kink and the band's roughness "
        "(the largest angle between neighbouring band normals); the tips the notes name (band 1.2 limb radii), "
        "then others with a band of 0.8 radii"
    )
    cache = {}
    for name, sub, tip, band in BAND_TIPS + BAND_OTHERS:
        if BAND_ONLY and not any(Path(name).stem.startswith(m) and tip == t for m, t in BAND_ONLY):
            continue
        if (name, sub) not in cache:
            cache.clear()
            cache[(name, sub)] = _data_mesh(name, sub)
        mesh = cache[(name, sub)]
        p = mesh.points
        body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
        s = 0.3 * _geodesic(mesh, body).ravel()[tip]
        first = _limb_joint(mesh, tip, s, 0.3 * s, limits)
        q = p[first.moving.nodes]
        r0 = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
        j = _limb_joint(mesh, tip, s, band * r0, limits)
        cpu = time.process_time()
        bp = propose_measured_joint(mesh, j.moving, j.reference, j.face, limits=limits)
        cpu = time.process_time() - cpu
        m0 = bp.hinge.candidates[bp.hinge.chosen][2]
        before = Joint(j.moving, j.reference, j.face, axis_vertices=bp.hinge.axis, limits=limits)
        after = Joint(j.moving, j.reference, j.face, axis_vertices=bp.axis, limits=limits, widen=bp.widen)
        print(
            f"   {Path(name).stem} tip {tip} ({mesh.n_nodes:,} nodes, band {band} radii): hinge search to "
            f"{math.degrees(m0.high):.1f} ({len(bp.hinge.candidates)} hinges, axis {tuple(bp.hinge.axis)}), proposal "
            f"widen {bp.widen:g}, axis {tuple(bp.axis)}, to "
            f"{math.degrees(bp.measured.high):.1f} ({'covers' if bp.covers else 'NONE covers'}; "
            f"{len(bp.widened)} widened joints; {bp.seconds:.0f} s in all, {cpu:.0f} s CPU)",
            flush=True,
        )
        print(f"     widen 0:     {_band_cells(mesh, before, degrees)}", flush=True)
        if bp.widen > 0:
            print(f"     widen {bp.widen:<4g} {_band_cells(mesh, after, degrees)}", flush=True)


BAND_ONLY: list = []  # --tip: table 9's rows to run, (mesh name's start, tip); empty: all


def _tip_arg(text):
    name, _, tip = text.rpartition(":")
    if not name or not tip.isdigit():
        raise argparse.ArgumentTypeError(f"--tip wants MESH:TIP (e.g. kitten:12512); got {text!r}")
    return name, int(tip)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer rows (no star memory, no 80k hand)")
    ap.add_argument(
        "--tip",
        type=_tip_arg,
        action="append",
        default=[],
        help="table 9 (band) only: run this row, MESH:TIP with MESH the start of the mesh file's name "
        "(e.g. kitten:12512; repeatable)",
    )
    tables = {
        "capsule": table_capsule,
        "hand": table_hand,
        "live": table_live,
        "bake": table_bake,
        "limbs": table_limbs,
        "sizes": table_sizes,
        "measured": table_measured,
        "propose": table_propose,
        "propose_hand": table_propose_hand,
        "band": table_band,
    }
    ap.add_argument("--only", choices=sorted(tables), action="append", help="only these tables (repeatable)")
    args = ap.parse_args(argv)
    BAND_ONLY[:] = args.tip
    sys.path.insert(0, str(REPO / "tests" / "blender"))
    for name, table in tables.items():
        if not args.only or name in args.only:
            table(args.quick)


if __name__ == "__main__":
    main()
