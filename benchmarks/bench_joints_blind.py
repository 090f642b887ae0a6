"""Joint from Selection on limbs nobody tuned for (issue 11's general check, a blind test).

    nice -n 5 .venv/bin/python benchmarks/bench_joints_blind.py [--mesh NAME ...] [--per-mesh K]

The tips are picked as tables 5, 7 and 9 of ``bench_joints.py`` pick theirs (the local maxima, over 8
rings, of the geodesic distance from the node nearest the centroid, furthest first), on meshes and tips
not in its ``NAMED_TIPS`` / ``BAND_TIPS`` / ``BAND_OTHERS``; the crease at 0.3 of the tip's geodesic
distance from the tip, the reference contour 0.8 and 1.2 limb radii further (the limb radius: the
moving contour's mean distance from its centroid, with a first band of 0.3 of that distance). Open
meshes are converted as the product does (``core.from_triangles``: their holes become ends; a mesh it
refuses, with Convert's Repair option, ``core.repair_triangles``); a maximum on an end is no limb's tip.

For each tip and band: ``core.joint_band.propose_measured_joint`` for limits -10 / 120 deg, then the
proposed joint posed alone at 30/60/90/105/120 deg: folded nodes (``n_joint_folded``), the crease's
bisection error and the fixed rim's dent (``rim_dent``) as table 9 prints them, and the proposal's
seconds; a proposal that errors is printed with its error.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_joints as bj  # noqa: E402

from simplex_addon import core  # noqa: E402
from simplex_addon.core.joint_checks import joint_report  # noqa: E402
from simplex_addon.core.joints import Joint, JointRig, rim_dent  # noqa: E402

DATA = bj.REPO.parent / "shared" / "data"
LIMITS = (-math.radians(10), math.radians(120))
DEGREES = (30, 60, 90, 105, 120)

# (file under ../shared/data, subdivisions, how many tips): meshes and tips bench_joints.py does not use
MESHES = (
    ("open/tum_rabbit.ply", 0, 3),
    ("open/teapot.obj", 0, 3),
    ("open/bun_zipper.ply", 0, 2),
    ("open/bun_zipper_res4.ply", 1, 3),
    ("open/lion.off", 0, 4),
    ("closed/hand_surface.off", 1, 5),
    ("closed/bob_tri.obj", 0, 3),
    ("closed/blub_triangulated.obj", 0, 3),
    ("closed/kitten.nf20k.off", 0, 3),
    ("closed/armadillo_1k.off", 1, 4),
    ("closed/fertility.off", 0, 3),
    ("closed/spot_triangulated.obj", 1, 3),
)


def _known():
    """(mesh stem, tip) of every tip bench_joints.py names or tunes on."""
    out = set()
    for name, _, tips in bj.NAMED_TIPS:
        out |= {(Path(name).stem, int(t)) for t in tips}
    for name, _, tip, _ in bj.BAND_TIPS + bj.BAND_OTHERS:
        out.add((Path(name).stem, int(tip)))
    return out


def load(name, sub):
    import trimesh

    path = DATA / name
    if path.parent.name == "closed":
        return bj._data_mesh(path.name, sub)
    m = trimesh.load(path, process=True, force="mesh")
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    for _ in range(sub):
        v, f = trimesh.remesh.subdivide(v, f)
    try:
        return core.from_triangles(v, f)
    except core.MeshInputError:  # what Convert's Repair option does with a mesh it refuses (teapot, res4)
        v, f, rep = core.repair_triangles(v, f)
        return core.from_triangles(v, f, allow_seams=bool(rep.split))


def tips_of(mesh, k, skip, start=0):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    p, nb = mesh.points, np.asarray(mesh.neighbors)
    n = mesh.n_nodes
    _, lab = connected_components(csr_matrix((np.ones(3 * n), (np.repeat(np.arange(n), 3), nb.ravel())), (n, n)))
    big = lab == np.bincount(lab).argmax()  # the body: the largest piece (the teapot's, not its lid's)
    c = p[big].mean(axis=0)
    body = int(np.flatnonzero(big)[np.argmin(np.linalg.norm(p[big] - c, axis=1))])
    g = bj._geodesic(mesh, body).ravel()
    gg = np.where(np.isfinite(g), g, -1.0)
    top = gg.copy()
    for _ in range(8):  # the tips as table 5 finds them
        top = np.maximum(top, top[nb].max(axis=1))
    # a maximum on an open mesh's end (the rim of a hole: tum_rabbit's base) is no limb's tip
    on_end = mesh.face_is_end[np.asarray(mesh.corner_faces)].any(axis=1)
    tips = np.flatnonzero((gg >= top - 1e-12) & (gg > 0) & ~on_end)
    tips = [int(t) for t in tips[np.argsort(-gg[tips])] if int(t) not in skip]
    return g, tips[start : start + k]


def cells(mesh, joint):
    rig = JointRig(mesh, [joint])
    folds, bis, dents = [], [], []
    for a in DEGREES:
        posed = rig.pose([math.radians(a)], clamp=False)
        r = joint_report(mesh, mesh.points, posed, [joint], rig.regions)
        folds.append(r["n_joint_folded"])
        bis.append(r["bisection_deg"][0])
        dents.append(rim_dent(mesh, posed, rig.regions)[0])
    return folds, bis, dents, rig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--mesh", action="append", default=[], help="only meshes whose file name starts so")
    ap.add_argument("--per-mesh", type=int, default=None, help="tips a mesh (default: MESHES' own)")
    ap.add_argument("--tip", type=int, action="append", default=[], help="only these tips (node ids)")
    ap.add_argument("--start", type=int, default=0, help="skip this many of each mesh's tips (furthest first)")
    ap.add_argument("--band", type=float, action="append", default=[], help="bands in limb radii (0.8, 1.2)")
    args = ap.parse_args(argv)
    bands = args.band or [0.8, 1.2]
    known = _known()
    from simplex_addon.core.joint_band import propose_measured_joint

    print(
        "Blind tips: propose_measured_joint for -10 / 120 deg; folded nodes (n_joint_folded) at "
        f"{'/'.join(map(str, DEGREES))} deg; bisection at 90/120; rim dent at 90/120 (rest bend); seconds",
        flush=True,
    )
    for name, sub, k in MESHES:
        if args.mesh and not any(Path(name).name.startswith(m) for m in args.mesh):
            continue
        try:
            mesh = load(name, sub)
        except Exception as exc:  # noqa: BLE001 - a mesh the product refuses is a result too
            print(f"{name}: not converted ({type(exc).__name__}: {str(exc)[:100]})", flush=True)
            continue
        stem = Path(name).stem
        skip = {t for m, t in known if m == stem}
        g, tips = tips_of(mesh, args.per_mesh or k, skip, args.start)
        if args.tip:
            tips = [int(t) for t in args.tip]
        print(f"{name} x{sub}: {mesh.n_nodes:,} nodes, tips {tips}", flush=True)
        for tip in tips:
            s = 0.3 * g[tip]
            for band in bands:
                label = f"{stem} {tip} b{band}"
                try:
                    first = bj._limb_joint(mesh, tip, s, 0.3 * s, LIMITS)
                    q = mesh.points[first.moving.nodes]
                    r0 = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
                    j = bj._limb_joint(mesh, tip, s, band * r0, LIMITS)
                except Exception as exc:  # noqa: BLE001
                    print(f"  {label:28s} no joint ({type(exc).__name__}: {str(exc)[:90]})", flush=True)
                    continue
                t, cpu = time.perf_counter(), time.process_time()
                try:
                    bp = propose_measured_joint(mesh, j.moving, j.reference, j.face, limits=LIMITS)
                except Exception as exc:  # noqa: BLE001
                    dt = time.perf_counter() - t
                    print(f"  {label:28s} PROPOSAL ERROR after {dt:.0f} s: {type(exc).__name__}: {exc}", flush=True)
                    traceback.print_exc()
                    continue
                dt, cpu = time.perf_counter() - t, time.process_time() - cpu
                jj = Joint(j.moving, j.reference, j.face, axis_vertices=bp.axis, limits=LIMITS, widen=bp.widen)
                try:
                    folds, bis, dents, rig = cells(mesh, jj)
                except Exception as exc:  # noqa: BLE001
                    print(f"  {label:28s} POSE ERROR: {type(exc).__name__}: {exc}", flush=True)
                    continue
                m = bp.measured
                warn = "; ".join(getattr(rig, "warnings", []) or [])
                print(
                    f"  {label:28s} band {int(rig.regions[0].band.sum()):5d} nodes, widen {bp.widen:g} axis "
                    f"{tuple(int(x) for x in bp.axis)} measured {math.degrees(m.low):.0f}..{math.degrees(m.high):.1f} "
                    f"({'covers' if bp.covers else 'NOT covered'}) | folds {'/'.join(map(str, folds))} | "
                    f"bis {bis[2]:.1f}/{bis[-1]:.1f} | dent {dents[2]['dent_deg']:.0f}/{dents[-1]['dent_deg']:.0f} "
                    f"(rest {dents[-1]['rest_deg']:.0f}, rough {dents[-1]['n_rough']}) | {dt:.0f} s, {cpu:.0f} s CPU, "
                    f"{len(bp.hinge.candidates)} hinges + {len(bp.widened)} widened measured"
                    + (f" | warns: {warn[:160]}" if warn else ""),
                    flush=True,
                )


if __name__ == "__main__":
    main()
