"""The 20-joint hand's live pose under two or more checkouts of the add-on, in one process, in turns.

    .venv/bin/python benchmarks/bench_joints_checkouts.py OLD_CHECKOUT NEW_CHECKOUT [...] [--nodes 20000]

(a checkout: ``git worktree add /tmp/wt_old <commit>``). Each checkout's ``simplex_addon``,
``examples/hand.py`` and ``bench_joints.hand_at`` are imported afresh (the modules of the previous
one dropped), the hand remeshed to ``--nodes`` and rigged with hand.py's 20 joints; the rigs are then
posed in turns, ten poses of table 3's live series each, three rounds, so that the machine's load
falls on all of them alike. Prints each checkout's median CPU time a pose (``time.thread_time``), its
ratio to the first checkout's, and a hash of its poses (equal hashes: bit-identical poses).

On a shared machine a CPU time measured in separate runs moved by 1.5x with the load (the same code
read 9.7 and 14.7 ms); in turns in one process the figures compare.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import math
import os
import sys
import tempfile
import time

import numpy as np

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-bench-"))

_OURS = ("simplex_addon", "bench_joints", "hand", "_joint_fixtures")


def _rig(repo: str, n_nodes: int):
    for k in [k for k in sys.modules if k.split(".")[0] in _OURS]:
        del sys.modules[k]
    sys.path[:0] = [repo, f"{repo}/examples", f"{repo}/tests/core", f"{repo}/benchmarks"]  # ahead of the last one's
    bench = importlib.import_module("bench_joints")
    hand = importlib.import_module("hand")
    core = importlib.import_module("simplex_addon.core")
    joints_mod = importlib.import_module("simplex_addon.core.joints")
    if not core.__file__.startswith(os.path.abspath(repo)):
        raise SystemExit(f"{repo}: imported {core.__file__} instead")
    mesh = core.from_triangles(*bench.hand_at(n_nodes))
    joints, _ = hand.hand_joints(mesh)
    rig = joints_mod.JointRig(mesh, joints)
    return mesh, rig, hand.pose_angles(rig.joints, "grasp")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkouts", nargs="+", help="directories of checkouts (the first is the baseline)")
    ap.add_argument("--nodes", type=int, default=20_000, help="the remeshed hand's size (table 3: 7k, 20k, 80k)")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    rigs = []
    for repo in args.checkouts:
        mesh, rig, grasp = _rig(os.path.abspath(repo), args.nodes)
        rigs.append((repo, rig, grasp))
        print(f"{repo}: {mesh.n_nodes:,} nodes rigged", flush=True)
    cpu = {r: [] for r, _, _ in rigs}
    hashes = {r: hashlib.sha1() for r, _, _ in rigs}
    for rnd in range(args.rounds):
        for repo, rig, grasp in rigs:
            for k in range(10):
                angles = (0.5 + 0.5 * math.sin(0.3 * (k + 1))) * grasp
                t = time.thread_time()
                p = rig.pose(angles)
                cpu[repo].append(time.thread_time() - t)
                if rnd == 0:
                    hashes[repo].update(np.ascontiguousarray(p).tobytes())
    base = float(np.median(cpu[rigs[0][0]]))
    for repo, _, _ in rigs:
        m = float(np.median(cpu[repo]))
        digest = hashes[repo].hexdigest()[:12]
        print(f"{repo}: pose CPU median {m * 1e3:.1f} ms ({m / base:.2f}x the first), poses {digest}")


if __name__ == "__main__":
    main()
