#!/usr/bin/env bash
# Plain FE against PETSc's own P1 elasticity example, side by side:
#   bash benches/ex17/compare.sh [N=48] [RANKS=1]
# builds snes ex17 from the Debian examples (libpetsc3.18-dev-examples),
# writes the n³ Kuhn cube (kuhn_cube.py), and runs both on it with the same
# CG + BoomerAMG options (femfree's "amg" preset). Prints PETSc's PCSetUp
# and KSPSolve events (their sum is set-up + solve) and the iterations.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
n=${1:-48}
np=${2:-1}
work=$root/target/ex17
mkdir -p "$work"
src=/usr/share/petsc/3.18/share/petsc/examples/src/snes/tutorials/ex17.c
if [ ! -f "$src" ]; then
  echo "compare.sh: $src is missing; install it with: apt-get install libpetsc3.18-dev-examples" >&2
  exit 2
fi
[ -x "$work/ex17" ] || mpicc -O2 "$src" -o "$work/ex17" $(pkg-config --cflags --libs PETSc) -lm
msh=$work/cube$n.msh
[ -f "$msh" ] || python3 "$here/kuhn_cube.py" "$n" "$msh"
# femfree's "amg" preset (src/solve/mod.rs, boomeramg!)
amg="-pc_type hypre -pc_hypre_type boomeramg -pc_hypre_boomeramg_nodal_coarsen 6 -pc_hypre_boomeramg_strong_threshold 0.5
  -pc_hypre_boomeramg_coarsen_type HMIS -pc_hypre_boomeramg_interp_type ext+i -pc_hypre_boomeramg_P_max 4 -pc_hypre_boomeramg_agg_nl 1"
events='^(PCSetUp|KSPSolve) |iterations|^femfree: (assemble|solve)'
echo "== snes ex17, $n³ cells, $np rank(s)"
mpirun -n "$np" "$work/ex17" -dm_plex_filename "$msh" -dm_plex_gmsh_use_regions -displacement_petscspace_degree 1 \
  -sol_type elas_uniform_strain -snes_type ksponly -ksp_type cg -ksp_rtol 1e-8 $amg -ksp_converged_reason -log_view |
  grep -E "$events" | cut -c1-100
echo "== femfree"
mpirun -n "$np" "$root/target/release/femfree" run "$here/cube.toml" --set "mesh.file=\"$msh\"" --out "$work/femfree-$n-$np" -log_view |
  grep -E "$events" | cut -c1-100
