//! Assembly of the subdomain blocks: K_I for this rank's rows (pattern
//! first, then values, row by row), the FE loads, the Dirichlet constraints
//! and the floating-body check; [`system`] joins the blocks and the glue into
//! one PETSc system.
//!
//! Unknowns are node-interlaced: dof = new_node·d + component, where
//! `new_node` is the partition's renumbering, so rank r owns the dofs of its
//! contiguous node range. Each rank computes the rows it owns (owner
//! computes): nothing travels between ranks during assembly, except the
//! load vector's contributions to facets' nodes of other ranks (VecAssembly).
//! Plain FE eliminates its Dirichlet conditions before the matrix is made
//! ([`eliminate`]: nodes held in every component leave the system); a
//! coupled problem keeps every row and takes the held rows and columns out
//! in place ([`cut_held`]), before the matrix or its blocks are made.
pub mod augment;
pub mod system;

use crate::fe::{self, quadrature};
use crate::layout::Layout;
use crate::material::PerCell;
use crate::mesh::{Csr, Mesh, MeshError};
use crate::partition::Partition;
use crate::petsc::{self, Int, Vector};
use crate::scene::{Data, Scene};
use crate::sparse::{BlockPattern, LocalCsr};

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum AssemblyError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Petsc(#[from] petsc::PetscError),
}

/// Cells owned by `rank` (those whose first node it owns: [`Partition::owns_cell`]),
/// in natural order; a mesh cut to `rank`'s reads keeps them all.
pub fn owned_cells(mesh: &Mesh, part: &Partition, rank: usize) -> Vec<u32> {
    mesh.cell_ids().filter(|&c| part.owns_cell(mesh, c, rank)).map(|c| c as u32).collect()
}

/// The block pattern of K_I on this rank's rows: block row r (new node
/// `own.nodes.start + r`) holds the sorted new ids of the node and its mesh
/// neighbours. Computed before any value.
pub fn fe_pattern(graph: &Csr, part: &Partition, own: &Layout) -> BlockPattern {
    let mut ptr = Vec::with_capacity(own.nodes.len() + 1);
    ptr.push(0);
    let mut cols = Vec::new();
    for new in own.nodes.clone() {
        let old = part.old_of_new[new] as usize;
        let start = cols.len();
        cols.push(new as u32);
        cols.extend(graph.row(old).iter().map(|&m| part.new_of_old[m as usize]));
        cols[start..].sort_unstable();
        ptr.push(cols.len());
    }
    BlockPattern { ptr, cols }
}

/// The values of K_I in this rank's rows (the kernel and the summation),
/// each cell's K_e of its own material, weighted by `weight(cell)` (α_I of a
/// coupled problem).
///
/// Row by row: for each owned node, the cells around it contribute their d
/// rows of K_e, which land in one contiguous CSR row (cache-resident), so no
/// scattered writes. Each rank computes the cell gradients of its halo too.
pub fn stiffness_csr(
    mesh: &Mesh,
    part: &Partition,
    layout: &Layout,
    pattern: &BlockPattern,
    node_cells: &Csr,
    materials: &PerCell,
    weight: impl Fn(usize) -> f64,
) -> Result<LocalCsr, AssemblyError> {
    match mesh.dim {
        2 => stiffness_csr_d::<2>(mesh, part, layout, pattern, node_cells, materials, weight),
        _ => stiffness_csr_d::<3>(mesh, part, layout, pattern, node_cells, materials, weight),
    }
}

fn stiffness_csr_d<const D: usize>(
    mesh: &Mesh,
    part: &Partition,
    layout: &Layout,
    pattern: &BlockPattern,
    node_cells: &Csr,
    materials: &PerCell,
    weight: impl Fn(usize) -> f64,
) -> Result<LocalCsr, AssemblyError> {
    let d = D;
    let nd = (d + 1) * d;
    let mut vals = vec![0.0; pattern.nnz(d)];
    let mut rows = vec![0.0; d * nd];
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    for (r, new) in layout.nodes.clone().enumerate() {
        let old = part.old_of_new[new];
        let (p0, p1) = (pattern.ptr[r], pattern.ptr[r + 1]);
        let cols = &pattern.cols[p0..p1];
        let width = (p1 - p0) * d;
        let row_vals = &mut vals[d * d * p0..d * d * p1];
        for &c in node_cells.row(old as usize) {
            let c = c as usize;
            let nodes = mesh.cell(c);
            mesh.cell_coords(c, &mut x);
            let vol = fe::p1_gradients(d, &x, &mut g).ok_or(MeshError::Degenerate { cell: c, volume: 0.0 })?;
            let a = nodes.iter().position(|&n| n == old).expect("the cell holds its node");
            fe::p1_stiffness_rows::<D>(materials.of(c), &g, vol * weight(c), a, &mut rows);
            for (b, &nb) in nodes.iter().enumerate() {
                let k = cols.binary_search(&part.new_of_old[nb as usize]).expect("the pattern holds every cell neighbour");
                for i in 0..D {
                    let dst = &mut row_vals[i * width + k * D..i * width + k * D + D];
                    let src = &rows[i * nd + b * D..i * nd + b * D + D];
                    for j in 0..D {
                        dst[j] += src[j];
                    }
                }
            }
        }
    }
    Ok(pattern.into_csr(d, vals))
}

fn at_bary(x: &[[f64; 3]; 4], l: &[f64; 4], n: usize) -> [f64; 3] {
    let mut p = [0.0; 3];
    for a in 0..n {
        for k in 0..3 {
            p[k] += l[a] * x[a][k];
        }
    }
    p
}

/// Body force, thermal strain and tractions: f_I on the owned cells and
/// owned boundary facets (a facet belongs to the part of its first node),
/// optionally weighted by an energy weight α (coupled scenes): in cell c at
/// barycentric coordinates l for the body force and ΔT, at a point for the
/// tractions.
pub fn assemble_loads(
    scene: &Scene,
    mesh: &Mesh,
    node_cells: &Csr,
    materials: &PerCell,
    part: &Partition,
    rank: usize,
    cells: &[u32],
    alpha: Option<fe::Weights>,
    b: &mut Vector,
) -> Result<(), AssemblyError> {
    let in_cell = |c: usize, l: &[f64]| alpha.map_or(1.0, |a| a.0(c, l));
    let at_point = |p: &[f64; 3]| alpha.map_or(1.0, |a| a.1(p));
    let d = mesh.dim;
    let m = &scene.material;
    let ex = scene.exact.as_ref();
    let thermal = scene.thermal.as_ref();
    let mut idx: Vec<Int> = Vec::new();
    let mut val: Vec<f64> = Vec::new();
    if let Some(bf) = &scene.body_force {
        let rule = quadrature::degree2(d);
        let mut x = [[0.0; 3]; 4];
        let mut g = [[0.0; 3]; 4];
        for &c in cells {
            let c = c as usize;
            mesh.cell_coords(c, &mut x);
            let vol = fe::p1_gradients(d, &x, &mut g).ok_or(MeshError::Degenerate { cell: c, volume: 0.0 })?;
            let mut fe_ = [[0.0; 3]; 4];
            for (l, w) in rule.points.iter().zip(&rule.weights) {
                let p = at_bary(&x, l, d + 1);
                let f = bf.at(ex, &p, |e, p| e.body_force(p, d, m));
                let wv = w * vol * in_cell(c, &l[..=d]);
                for a in 0..=d {
                    for i in 0..d {
                        fe_[a][i] += wv * l[a] * f[i];
                    }
                }
            }
            for (a, &n) in mesh.cell(c).iter().enumerate() {
                for i in 0..d {
                    idx.push((part.new_of_old[n as usize] as usize * d + i) as Int);
                    val.push(fe_[a][i]);
                }
            }
        }
    }
    if let Some(th) = thermal {
        // f_a += ∫ c ΔT ∇φ_a (∇φ_a constant on the cell)
        let rule = quadrature::degree2(d);
        let mut x = [[0.0; 3]; 4];
        let mut g = [[0.0; 3]; 4];
        for &c in cells {
            let c = c as usize;
            let modulus = materials.of(c).thermal_modulus(d);
            if modulus == 0.0 {
                continue;
            }
            mesh.cell_coords(c, &mut x);
            let vol = fe::p1_gradients(d, &x, &mut g).ok_or(MeshError::Degenerate { cell: c, volume: 0.0 })?;
            let mut s = 0.0;
            for (l, w) in rule.points.iter().zip(&rule.weights) {
                s += w * th.dt(&at_bary(&x, l, d + 1)) * in_cell(c, &l[..=d]);
            }
            for (a, &n) in mesh.cell(c).iter().enumerate() {
                for i in 0..d {
                    idx.push((part.new_of_old[n as usize] as usize * d + i) as Int);
                    val.push(modulus * s * vol * g[a][i]);
                }
            }
        }
    }
    for (k, nm) in scene.neumann.iter().enumerate() {
        let tag = mesh.boundary_id(&nm.boundary, &format!("neumann[{k}].boundary"))?;
        let rule = quadrature::degree2(d - 1);
        for f in 0..mesh.n_facets() {
            if mesh.facet_tags[f] != tag || part.node_part[mesh.facet(f)[0] as usize] != rank as u32 {
                continue;
            }
            let nodes = mesh.facet(f);
            let mut x = [[0.0; 3]; 4];
            for (a, &n) in nodes.iter().enumerate() {
                x[a] = *mesh.x(n as usize);
            }
            let area = crate::springs::facet_measure(mesh, f);
            let normal = if nm.traction == Data::Exact { mesh.facet_normal(f, node_cells) } else { [0.0; 3] };
            let mut fe_ = [[0.0; 3]; 3];
            for (l, w) in rule.points.iter().zip(&rule.weights) {
                let p = at_bary(&x, l, d);
                let t = nm.traction.at(ex, &p, |e, p| {
                    let s = e.stress_with_temperature(p, d, m, thermal);
                    let mut t = [0.0; 3];
                    for i in 0..d {
                        t[i] = (0..d).map(|j| s[i][j] * normal[j]).sum();
                    }
                    t
                });
                let wa = w * area * at_point(&p);
                for a in 0..d {
                    for i in 0..d {
                        fe_[a][i] += wa * l[a] * t[i];
                    }
                }
            }
            for (a, &n) in nodes.iter().enumerate() {
                for i in 0..d {
                    idx.push((part.new_of_old[n as usize] as usize * d + i) as Int);
                    val.push(fe_[a][i]);
                }
            }
        }
    }
    b.set_values(&idx, &val, true)?;
    b.assemble()?;
    Ok(())
}

/// Takes the Dirichlet conditions out of this rank's rows of a coupled
/// system (global columns, first global row `first`), in place and
/// symmetrically, as MatZeroRowsColumns would: a held row keeps only its
/// diagonal, the mean |diagonal| over all rows (`sum`, collective), with
/// that times the value on the right-hand side; a held column's entries
/// move to the right-hand side (b_r −= A_rc x_c) and leave the row. `held`
/// gives the value of a held global row (None if free); `x0` gets the held
/// values on this rank's held rows. The rows keep their order and the
/// columns theirs.
pub fn cut_held(
    sum: impl Fn(f64) -> f64,
    global_rows: usize,
    csr: &mut LocalCsr,
    first: usize,
    held: impl Fn(usize) -> Option<f64>,
    rhs: &mut [f64],
    x0: &mut [f64],
) {
    let diag: f64 = (0..csr.rows()).map(|r| csr.row(r).find(|&(c, _)| c as usize == first + r).map_or(0.0, |(_, v)| v.abs())).sum();
    let dscale = (sum(diag) / global_rows as f64).max(f64::MIN_POSITIVE);
    // compacted in place: an entry only ever moves forward
    let (mut w, mut start) = (0, 0);
    for r in 0..csr.rows() {
        let end = csr.rowptr[r + 1] as usize;
        if let Some(x) = held(first + r) {
            assert!(w < end, "a held row is not empty (it holds its stiffness)");
            csr.cols[w] = (first + r) as Int;
            csr.vals[w] = dscale;
            w += 1;
            rhs[r] = dscale * x;
            x0[r] = x;
        } else {
            for k in start..end {
                let (c, v) = (csr.cols[k], csr.vals[k]);
                match held(c as usize) {
                    Some(x) => rhs[r] -= v * x,
                    None => {
                        csr.cols[w] = c;
                        csr.vals[w] = v;
                        w += 1;
                    }
                }
            }
        }
        csr.rowptr[r + 1] = w as Int;
        start = end;
    }
    csr.cols.truncate(w);
    csr.vals.truncate(w);
}

/// A plain FE system with its Dirichlet conditions eliminated
/// ([`eliminate`]).
pub struct Eliminated {
    /// The kept rows, columns renumbered to the kept dofs.
    pub csr: LocalCsr,
    /// This rank's first row in the kept numbering.
    pub first: usize,
    /// The local rows (of the full numbering) that `csr` keeps, in order.
    pub kept: Vec<usize>,
}

/// Eliminates the Dirichlet conditions from this rank's rows of a plain FE
/// system (FE numbering, dof = new·d + component), before any PETSc matrix
/// is made.
///
/// - A node held in every component leaves the system: its rows go, and so
///   do its columns, whose values are moved to `rhs` (b_k −= K_kc u_c). The
///   system then has no rows the solver would iterate on for nothing and the
///   AMG hierarchy no isolated points, as in PETSc's DMPlex examples (snes
///   ex17), whose sections leave constrained dofs out.
/// - A node held in some components only keeps all its d rows, so that the
///   kept rows stay in whole d×d blocks for nodal coarsening: a held row
///   becomes the mean |diagonal| (over all ranks) times the identity, its
///   right-hand side that times the value, and its column goes to `rhs` as
///   above.
///
/// `x0` gets the Dirichlet values on the held rows. The kept numbering is a
/// prefix count of the kept nodes in partition order, so every rank keeps a
/// contiguous range. The constraint list is the same on every rank, so each
/// rank renumbers its columns without communication; one sum over the ranks
/// (`sum`, collective) gives the mean diagonal.
#[allow(clippy::too_many_arguments)]
pub fn eliminate(
    rank: usize,
    sum: impl Fn(f64) -> f64,
    mut csr: LocalCsr,
    rhs: &mut [f64],
    x0: &mut [f64],
    constraints: &[crate::constraints::Constraint],
    part: &Partition,
    d: usize,
) -> Eliminated {
    let n = part.node_part.len();
    let own = part.owned_nodes(rank);
    let first_row = own.start * d;
    let mut value = vec![f64::NAN; n * d];
    let mut held = vec![0u8; n];
    for c in constraints {
        let p = part.new_of_old[c.node as usize] as usize;
        value[p * d + c.comp as usize] = c.value;
        held[p] += 1;
    }
    // each dof's column in the kept numbering (kept nodes before it, times
    // d, plus its component), −1 for a held one
    let mut column = vec![-1 as Int; n * d];
    let (mut next, mut first) = (0, 0);
    for p in 0..n {
        if p == own.start {
            first = next;
        }
        if (held[p] as usize) < d {
            for c in 0..d {
                if value[p * d + c].is_nan() {
                    column[p * d + c] = (next + c) as Int;
                }
            }
            next += d;
        }
    }
    if own.start == n {
        first = next;
    }
    let diag: f64 = (0..csr.rows()).map(|r| csr.row(r).find(|&(c, _)| c as usize == first_row + r).map_or(0.0, |(_, v)| v.abs())).sum();
    let dscale = (sum(diag) / (n * d) as f64).max(f64::MIN_POSITIVE);
    // compacted in place: no kept row is longer than it was
    let mut kept = Vec::with_capacity(csr.rows());
    let (mut w, mut start) = (0, 0);
    for r in 0..csr.rows() {
        let (p, g) = (own.start + r / d, first_row + r);
        let end = csr.rowptr[r + 1] as usize;
        if !value[g].is_nan() {
            x0[r] = value[g];
        }
        if held[p] as usize == d {
            start = end;
            continue;
        }
        kept.push(r);
        if !value[g].is_nan() {
            // a held component of a kept node: dscale on its diagonal
            csr.cols[w] = (first + (kept.len() - 1)) as Int;
            csr.vals[w] = dscale;
            w += 1;
            rhs[r] = dscale * value[g];
        } else {
            for k in start..end {
                let (col, v) = (csr.cols[k] as usize, csr.vals[k]);
                if column[col] >= 0 {
                    csr.cols[w] = column[col];
                    csr.vals[w] = v;
                    w += 1;
                } else {
                    rhs[r] -= v * value[col];
                }
            }
        }
        start = end;
        csr.rowptr[kept.len()] = w as Int;
    }
    csr.rowptr.truncate(kept.len() + 1);
    csr.cols.truncate(w);
    csr.vals.truncate(w);
    Eliminated { csr, first, kept }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::Constraint;

    /// Gaussian elimination with partial pivoting (dense, small).
    fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
        let n = b.len();
        for k in 0..n {
            let p = (k..n).max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs())).unwrap();
            a.swap(k, p);
            b.swap(k, p);
            for i in k + 1..n {
                let f = a[i][k] / a[k][k];
                for j in k..n {
                    a[i][j] -= f * a[k][j];
                }
                b[i] -= f * b[k];
            }
        }
        let mut x = vec![0.0; n];
        for k in (0..n).rev() {
            x[k] = (b[k] - (k + 1..n).map(|j| a[k][j] * x[j]).sum::<f64>()) / a[k][k];
        }
        x
    }

    /// A symmetric 5×5 system, rows 1 and 3 held (one rank): the cut rows
    /// are symmetric, a held row holds its diagonal alone (the mean
    /// |diagonal|), and the cut system solves the held problem to round-off.
    #[test]
    fn the_cut_system_is_symmetric_and_solves_the_held_problem() {
        let n = 5;
        let mut k = vec![vec![0.0; n]; n];
        for i in 0..n {
            k[i][i] = 4.0 + i as f64;
            if i + 1 < n {
                (k[i][i + 1], k[i + 1][i]) = (-1.0 - 0.1 * i as f64, -1.0 - 0.1 * i as f64);
            }
        }
        k[0][4] = 0.5;
        k[4][0] = 0.5;
        let f: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let held = |g: usize| match g {
            1 => Some(0.25),
            3 => Some(-0.5),
            _ => None,
        };
        let mut csr = LocalCsr { rowptr: vec![0], cols: Vec::new(), vals: Vec::new() };
        for row in &k {
            for (j, &v) in row.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                csr.cols.push(j as Int);
                csr.vals.push(v);
            }
            csr.rowptr.push(csr.cols.len() as Int);
        }
        let (mut rhs, mut x0) = (f.clone(), vec![0.0; n]);
        cut_held(|x| x, n, &mut csr, 0, held, &mut rhs, &mut x0);
        let mut a = vec![vec![0.0; n]; n];
        for (r, row) in a.iter_mut().enumerate() {
            csr.row(r).for_each(|(c, v)| row[c as usize] = v);
        }
        let dscale = (0..n).map(|i| k[i][i]).sum::<f64>() / n as f64;
        for i in 0..n {
            for j in 0..n {
                assert_eq!(a[i][j], a[j][i], "symmetric at ({i}, {j})");
            }
        }
        assert_eq!((a[1][1], a[3][3], x0[1], x0[3]), (dscale, dscale, 0.25, -0.5));
        assert_eq!(csr.row(1).count() + csr.row(3).count(), 2, "a held row holds its diagonal alone");
        // the reference: the free dofs solved with the held ones on the right
        let free = [0, 2, 4];
        let a_ff = free.iter().map(|&i| free.iter().map(|&j| k[i][j]).collect()).collect();
        let b_f = free.iter().map(|&i| f[i] - k[i][1] * 0.25 - k[i][3] * -0.5).collect();
        let want = dense_solve(a_ff, b_f);
        let got = dense_solve(a, rhs);
        for (q, &i) in free.iter().enumerate() {
            assert!((got[i] - want[q]).abs() < 1e-14, "dof {i}: {} against {}", got[i], want[q]);
        }
        assert!((got[1] - 0.25).abs() < 1e-15 && (got[3] + 0.5).abs() < 1e-15);
    }

    /// Two ranks, run one after the other on a chain of 6 nodes with 2
    /// components (permuted numbering): a node held in both components at
    /// each end and one held in one component. The kept systems of both
    /// ranks, put together, give the solution of the full system with its
    /// held dofs moved to the right-hand side, to round-off.
    #[test]
    fn the_eliminated_system_of_two_ranks_solves_the_held_problem() {
        let (n, d) = (6, 2);
        let new_of_old: Vec<u32> = vec![2, 0, 4, 1, 5, 3];
        let mut old_of_new = vec![0; n];
        new_of_old.iter().enumerate().for_each(|(o, &p)| old_of_new[p as usize] = o as u32);
        let part = Partition {
            parts: 2,
            node_part: new_of_old.iter().map(|&p| (p >= 3) as u32).collect(),
            new_of_old: new_of_old.clone(),
            old_of_new,
            node_start: vec![0, 3, 6],
            edge_cut: 0,
        };
        // K in the new numbering: springs along the chain (natural order)
        let nd = n * d;
        let mut k = vec![vec![0.0; nd]; nd];
        let blk = [[2.0, 1.0], [1.0, 3.0]];
        for e in 0..n - 1 {
            let (p, q) = (new_of_old[e] as usize, new_of_old[e + 1] as usize);
            let s = 1.0 + e as f64;
            for i in 0..d {
                for j in 0..d {
                    k[p * d + i][p * d + j] += s * blk[i][j];
                    k[q * d + i][q * d + j] += s * blk[i][j];
                    k[p * d + i][q * d + j] -= s * blk[i][j];
                    k[q * d + i][p * d + j] -= s * blk[i][j];
                }
            }
        }
        let f: Vec<f64> = (0..nd).map(|i| (i as f64 * 0.7).sin()).collect();
        let constraints =
            [(0, 0, 0.1), (0, 1, -0.2), (3, 1, 0.05), (5, 0, 0.3), (5, 1, 0.4)].map(|(node, comp, value)| Constraint { node, comp, value });
        // the reference: free dofs solved with the held ones on the right
        let mut held = vec![None; nd];
        constraints.iter().for_each(|c| held[new_of_old[c.node as usize] as usize * d + c.comp as usize] = Some(c.value));
        let free: Vec<usize> = (0..nd).filter(|&i| held[i].is_none()).collect();
        let a_ff = free.iter().map(|&i| free.iter().map(|&j| k[i][j]).collect()).collect();
        let b_f = free.iter().map(|&i| f[i] - (0..nd).filter_map(|j| held[j].map(|u| k[i][j] * u)).sum::<f64>()).collect();
        let mut want: Vec<f64> = held.iter().map(|h| h.unwrap_or(0.0)).collect();
        free.iter().zip(dense_solve(a_ff, b_f)).for_each(|(&i, u)| want[i] = u);
        // each rank's rows, eliminated
        let diag: f64 = (0..nd).map(|i| k[i][i].abs()).sum();
        let mut rows = Vec::new();
        let mut total = 0;
        for rank in 0..2 {
            let range = part.node_start[rank] * d..part.node_start[rank + 1] * d;
            let mut csr = LocalCsr { rowptr: vec![0], cols: Vec::new(), vals: Vec::new() };
            for i in range.clone() {
                for j in (0..nd).filter(|&j| k[i][j] != 0.0) {
                    csr.cols.push(j as Int);
                    csr.vals.push(k[i][j]);
                }
                csr.rowptr.push(csr.cols.len() as Int);
            }
            let (mut rhs, mut x0) = (f[range.clone()].to_vec(), vec![0.0; range.len()]);
            let e = eliminate(rank, |_| diag, csr, &mut rhs, &mut x0, &constraints, &part, d);
            assert_eq!(e.first, total, "rank {rank} starts where rank {} ends", rank.saturating_sub(1));
            total += e.kept.len();
            rows.push((range.start, e, rhs, x0));
        }
        // node new 1 (old 3) is held in one component: it keeps both rows
        assert_eq!(total, nd - 2 * d);
        let mut a = vec![vec![0.0; total]; total];
        let mut b = vec![0.0; total];
        for (_, e, rhs, _) in &rows {
            for (i, &r) in e.kept.iter().enumerate() {
                for (c, v) in e.csr.row(i) {
                    a[e.first + i][c as usize] = v;
                }
                b[e.first + i] = rhs[r];
            }
        }
        let y = dense_solve(a, b);
        for (start, e, _, x0) in &rows {
            let mut x = x0.clone();
            e.kept.iter().enumerate().for_each(|(i, &r)| x[r] = y[e.first + i]);
            for (i, u) in x.iter().enumerate() {
                assert!((u - want[start + i]).abs() < 1e-12, "dof {}: {u} against {}", start + i, want[start + i]);
            }
        }
    }
}
