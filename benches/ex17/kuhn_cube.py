#!/usr/bin/env python3
"""The unit cube of n³ Kuhn cells (6 tetrahedra along each cube's diagonal,
all positively oriented) as an ASCII Gmsh 4.1 mesh: physical surface 1
"marker" (the whole boundary, the label snes ex17's Dirichlet condition
reads) and physical volume 2 "domain". Usage: kuhn_cube.py N OUT.msh"""
import sys

n, out = int(sys.argv[1]), sys.argv[2]
N = n + 1


def idx(i, j, k):
    return (k * N + j) * N + i + 1


# each permutation of the axes is one path from corner 0 to corner 7; the
# odd ones are flipped (last two vertices swapped) to keep det > 0
perms = [((0, 1, 2), 1), ((0, 2, 1), -1), ((1, 0, 2), -1), ((1, 2, 0), 1), ((2, 0, 1), 1), ((2, 1, 0), -1)]
tets = []
for k in range(n):
    for j in range(n):
        for i in range(n):
            for p, sign in perms:
                c = [i, j, k]
                v = [idx(*c)]
                for a in p:
                    c[a] += 1
                    v.append(idx(*c))
                if sign < 0:
                    v[2], v[3] = v[3], v[2]
                tets.append(v)
tris = []
for a in range(n):
    for b in range(n):
        for f in (0, n):
            for q in ((idx(f, a, b), idx(f, a + 1, b), idx(f, a + 1, b + 1), idx(f, a, b + 1)),
                      (idx(a, f, b), idx(a + 1, f, b), idx(a + 1, f, b + 1), idx(a, f, b + 1)),
                      (idx(a, b, f), idx(a + 1, b, f), idx(a + 1, b + 1, f), idx(a, b + 1, f))):
                tris.append((q[0], q[1], q[2]))
                tris.append((q[0], q[2], q[3]))
nn = N ** 3
with open(out, "w") as o:
    o.write("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n")
    o.write('$PhysicalNames\n2\n2 1 "marker"\n3 2 "domain"\n$EndPhysicalNames\n')
    o.write("$Entities\n0 0 1 1\n1 0 0 0 1 1 1 1 1 0\n1 0 0 0 1 1 1 1 2 0\n$EndEntities\n")
    o.write(f"$Nodes\n1 {nn} 1 {nn}\n3 1 0 {nn}\n")
    o.write("\n".join(str(t) for t in range(1, nn + 1)) + "\n")
    o.write("\n".join(f"{i / n} {j / n} {k / n}" for k in range(N) for j in range(N) for i in range(N)) + "\n")
    o.write("$EndNodes\n")
    ne = len(tris) + len(tets)
    o.write(f"$Elements\n2 {ne} 1 {ne}\n2 1 2 {len(tris)}\n")
    o.write("\n".join(f"{e + 1} {t[0]} {t[1]} {t[2]}" for e, t in enumerate(tris)) + "\n")
    o.write(f"3 1 4 {len(tets)}\n")
    o.write("\n".join(f"{len(tris) + e + 1} {t[0]} {t[1]} {t[2]} {t[3]}" for e, t in enumerate(tets)) + "\n")
    o.write("$EndElements\n")
