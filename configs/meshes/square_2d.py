#!/usr/bin/env python3
"""Writes square_2d.msh: the square [-1, 1]^2 in 20 x 20 jittered cells,
each split along a random diagonal (seeded: the file is reproducible), as
Gmsh 4.1 ASCII with the boundaries "xmin", "xmax", "ymin", "ymax" and the
surface "plate". An unstructured stand-in where Gmsh is not installed: no
mesh line is straight, so a meshfree box placed on it cuts through cells.

    python3 square_2d.py > square_2d.msh
"""
import random

N, LO, HI = 20, -1.0, 1.0
H = (HI - LO) / N
rng = random.Random(7)


def jitter(i):
    """Offset of lattice index i along its axis: none on the boundary."""
    return 0.0 if i in (0, N) else 0.3 * H * (rng.random() - 0.5)


nodes = {}
for j in range(N + 1):
    for i in range(N + 1):
        x = LO + i * H + jitter(i)
        y = LO + j * H + jitter(j)
        nodes[(i, j)] = (len(nodes) + 1, x, y)

tri = []
for j in range(N):
    for i in range(N):
        a, b, c, d = (nodes[(i, j)][0], nodes[(i + 1, j)][0], nodes[(i + 1, j + 1)][0], nodes[(i, j + 1)][0])
        tri += [(a, b, c), (a, c, d)] if rng.random() < 0.5 else [(a, b, d), (b, c, d)]

# curves: (entity tag, name, its node chain)
curves = [
    (1, "ymin", [nodes[(i, 0)][0] for i in range(N + 1)]),
    (2, "xmax", [nodes[(N, j)][0] for j in range(N + 1)]),
    (3, "ymax", [nodes[(i, N)][0] for i in range(N + 1)]),
    (4, "xmin", [nodes[(0, j)][0] for j in range(N + 1)]),
]
out = ["$MeshFormat", "4.1 0 8", "$EndMeshFormat", "$PhysicalNames", "5"]
out += [f'1 {t} "{name}"' for t, name, _ in curves] + ['2 5 "plate"', "$EndPhysicalNames"]
out += ["$Entities", "0 4 1 0"]
out += [f"{t} {LO} {LO} 0 {HI} {HI} 0 1 {t} 0" for t, _, _ in curves]
out += [f"1 {LO} {LO} 0 {HI} {HI} 0 1 5 0", "$EndEntities"]
n = len(nodes)
out += ["$Nodes", f"1 {n} 1 {n}", f"2 1 0 {n}"]
ordered = sorted(nodes.values())
out += [str(t) for t, _, _ in ordered]
out += [f"{x!r} {y!r} 0" for _, x, y in ordered] + ["$EndNodes"]
n_lines = sum(len(c) - 1 for _, _, c in curves)
out += ["$Elements", f"{len(curves) + 1} {n_lines + len(tri)} 1 {n_lines + len(tri)}"]
e = 1
for t, _, chain in curves:
    out.append(f"1 {t} 1 {len(chain) - 1}")
    for p, q in zip(chain, chain[1:]):
        out.append(f"{e} {p} {q}")
        e += 1
out.append(f"2 1 2 {len(tri)}")
for a, b, c in tri:
    out.append(f"{e} {a} {b} {c}")
    e += 1
out.append("$EndElements")
print("\n".join(out))
