"""Benchmark of the topology operators and adaptive refinement (issue 4).

Run: ``.venv/bin/python benchmarks/bench_topology.py``. Prints a table:
10,000 random T2 face splits on a ~100k-node mesh (target < 1 s), adaptive
refinement of the same mesh (target < 2 s), and, as a baseline measured in
the same run, one whole-mesh rebuild (``to_mesh`` + ``validate``): what every
operator would cost if edits rebuilt the mesh.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simplex_addon.core import from_triangles  # noqa: E402
from simplex_addon.core.topology import MeshEditor  # noqa: E402
from simplex_addon.core.transform import adapt, refinement_criterion  # noqa: E402


def big_mesh():
    # 2 * 250 * 200 = 100,000 triangles -> 100,000 nodes, genus 1, varied curvature
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.35, major_sections=250, minor_sections=200)
    return from_triangles(t.vertices, t.faces)


def random_t2(ed, n_ops, rng):
    done = 0
    nf = ed.n_face_ids
    faces = rng.integers(nf, size=4 * n_ops)
    pairs = rng.random((4 * n_ops, 2))
    k = 0
    while done < n_ops:
        f = int(faces[k])
        u, w = pairs[k]
        k += 1
        if not ed.is_face(f):
            continue
        ring = ed.face_nodes(f)
        p = len(ring)
        i = int(u * p)
        j = (i + 1 + int(w * (p - 1))) % p
        ed.split_face(f, (ring[i], ring[(i + 1) % p]), (ring[j], ring[(j + 1) % p]))
        done += 1
    return done


def main():
    rows = []
    t0 = time.perf_counter()
    m = big_mesh()
    t_build = time.perf_counter() - t0
    rows.append(("build dual (from_triangles)", m.n_nodes, t_build, ""))

    t0 = time.perf_counter()
    ed = MeshEditor(m)
    rows.append(("MeshEditor(mesh)", m.n_nodes, time.perf_counter() - t0, ""))

    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    n = random_t2(ed, 10_000, rng)
    t_t2 = time.perf_counter() - t0
    rows.append((f"{n} random T2 (recorded)", ed.n_nodes, t_t2, "target < 1 s"))

    t0 = time.perf_counter()
    out, _ = ed.to_mesh()
    out.validate(check_orientation=False)
    t_rebuild = time.perf_counter() - t0
    rows.append(("one rebuild: to_mesh + validate", out.n_nodes, t_rebuild, "baseline"))
    rows.append(("  -> T2 cost / rebuild cost", "", t_t2 / n / t_rebuild, "per op, ratio"))

    crit = refinement_criterion(m.points, m.neighbors)
    thr = float(np.quantile(crit, 0.9))  # refine the 10 % most curved
    t0 = time.perf_counter()
    res, T, _ = adapt(m, thr)
    t_ad = time.perf_counter() - t0
    rows.append((f"adaptive refinement ({len(T)} T5)", res.n_nodes, t_ad, "target < 2 s"))
    t0 = time.perf_counter()
    res2, T2, _ = adapt(m, thr, coarsen_below=float(np.quantile(crit, 0.25)))
    t_ad2 = time.perf_counter() - t0
    n5 = int((T2.kinds == 2).sum())
    rows.append((f"adaptive refine+coarsen ({n5} T5, {len(T2) - n5} T6)", res2.n_nodes, t_ad2, "target < 2 s"))

    w = max(len(r[0]) for r in rows)
    print(f"{'case':<{w}}  {'nodes':>8}  {'seconds':>9}  note")
    for name, nodes, sec, note in rows:
        print(f"{name:<{w}}  {str(nodes):>8}  {sec:9.4f}  {note}")


if __name__ == "__main__":
    main()
