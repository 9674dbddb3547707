//! Global assembly of the FE system into PETSc: sparsity pattern first (exact
//! preallocation), then values. One [`Layout`] owns the offsets.
//!
//! Unknowns are node-interlaced: global dof = new_node·d + component, where
//! `new_node` is the partition's renumbering, so rank r owns the dofs of its
//! contiguous node range. Each rank integrates only the cells it owns; rows
//! of nodes owned elsewhere travel in PETSc's stash at `MatAssemblyEnd`.
//! Dirichlet conditions are removed symmetrically (`MatZeroRowsColumns`).
use std::ops::Range;

use crate::exact::Exact;
use crate::fe::{self, quadrature, Material};
use crate::mesh::{Csr, Mesh, MeshError};
use crate::partition::Partition;
use crate::petsc::{self, Int, Matrix, Vector};
use crate::scene::{Data, Scene};

#[derive(Debug, thiserror::Error)]
pub enum AssemblyError {
    #[error("the body is not held: the Dirichlet conditions leave {free} rigid-body mode(s) free (a floating body has no unique solution); add a `[[dirichlet]]` condition on enough boundaries/components")]
    Floating { free: usize },
    #[error("{key}: boundary \"{name}\" has no facets in this mesh")]
    EmptyBoundary { key: String, name: String },
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Petsc(#[from] petsc::PetscError),
}

/// Which dofs this rank owns.
#[derive(Clone, Debug)]
pub struct Layout {
    pub dim: usize,
    pub nodes: Range<usize>,
    pub n_global_nodes: usize,
}

impl Layout {
    pub fn new(mesh: &Mesh, part: &Partition, rank: usize) -> Layout {
        Layout::of(mesh.dim, part, rank)
    }
    /// The layout of any partitioned set of nodes (mesh nodes or particles).
    pub fn of(dim: usize, part: &Partition, rank: usize) -> Layout {
        Layout { dim, nodes: part.owned_nodes(rank), n_global_nodes: part.node_part.len() }
    }
    pub fn local_dofs(&self) -> usize {
        self.nodes.len() * self.dim
    }
    pub fn global_dofs(&self) -> usize {
        self.n_global_nodes * self.dim
    }
}

/// Cells owned by `rank`, in natural order.
pub fn owned_cells(part: &Partition, rank: usize) -> Vec<u32> {
    (0..part.cell_part.len() as u32).filter(|&c| part.cell_part[c as usize] == rank as u32).collect()
}

/// The block sparsity pattern of this rank's rows: block row r (new node
/// `layout.nodes.start + r`) holds the sorted new ids of the node and its mesh
/// neighbours, `cols[ptr[r]..ptr[r+1]]`. Computed before any value.
#[derive(Clone, Debug)]
pub struct BlockPattern {
    pub ptr: Vec<usize>,
    pub cols: Vec<u32>,
}

impl BlockPattern {
    pub fn new(graph: &Csr, part: &Partition, layout: &Layout) -> BlockPattern {
        let mut ptr = Vec::with_capacity(layout.nodes.len() + 1);
        ptr.push(0);
        let mut cols = Vec::new();
        for new in layout.nodes.clone() {
            let old = part.old_of_new[new] as usize;
            let start = cols.len();
            cols.push(new as u32);
            cols.extend(graph.row(old).iter().map(|&m| part.new_of_old[m as usize]));
            cols[start..].sort_unstable();
            ptr.push(cols.len());
        }
        BlockPattern { ptr, cols }
    }

    /// Nonzeros (scalar) of this rank's rows.
    pub fn nnz(&self, d: usize) -> usize {
        self.cols.len() * d * d
    }

    /// The scalar CSR of this pattern with d×d blocks, around `vals` laid out
    /// row by row (scalar row r·d+i holds its blocks' row i, block by block).
    pub fn into_csr(&self, d: usize, vals: Vec<f64>) -> LocalCsr {
        let rows = self.ptr.len() - 1;
        let mut rowptr: Vec<Int> = Vec::with_capacity(rows * d + 1);
        let mut cols: Vec<Int> = Vec::with_capacity(vals.len());
        rowptr.push(0);
        for r in 0..rows {
            let row = &self.cols[self.ptr[r]..self.ptr[r + 1]];
            for _ in 0..d {
                for &b in row {
                    for j in 0..d {
                        cols.push((b as usize * d + j) as Int);
                    }
                }
                rowptr.push(cols.len() as Int);
            }
        }
        LocalCsr { rowptr, cols, vals }
    }
}

/// This rank's rows of a matrix in CSR form: local row pointers, sorted
/// global column indices, values.
pub struct LocalCsr {
    pub rowptr: Vec<Int>,
    pub cols: Vec<Int>,
    pub vals: Vec<f64>,
}

/// K_I for this rank's rows (owner-computes over the cells around its nodes)
/// into our CSR arrays, which PETSc then uses in place: the preallocation is
/// exact by construction and no value travels between ranks.
pub fn assemble_stiffness(
    mesh: &Mesh,
    part: &Partition,
    layout: &Layout,
    pattern: &BlockPattern,
    node_cells: &Csr,
    material: &Material,
) -> Result<Matrix, AssemblyError> {
    let csr = stiffness_csr(mesh, part, layout, pattern, node_cells, material)?;
    let mut a = Matrix::aij_in_place(layout.nodes.start * mesh.dim, mesh.dim, csr.rowptr, csr.cols, csr.vals)?;
    a.assemble()?;
    Ok(a)
}

/// The values of K_I in this rank's rows (the kernel and the summation).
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
    material: &Material,
) -> Result<LocalCsr, AssemblyError> {
    match mesh.dim {
        2 => stiffness_csr_d::<2>(mesh, part, layout, pattern, node_cells, material),
        _ => stiffness_csr_d::<3>(mesh, part, layout, pattern, node_cells, material),
    }
}

fn stiffness_csr_d<const D: usize>(
    mesh: &Mesh,
    part: &Partition,
    layout: &Layout,
    pattern: &BlockPattern,
    node_cells: &Csr,
    material: &Material,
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
            fe::p1_stiffness_rows::<D>(material, &g, vol, a, &mut rows);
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

fn data_at(data: &Data, exact: Option<&Exact>, x: &[f64; 3], f: impl Fn(&Exact, &[f64; 3]) -> [f64; 3]) -> [f64; 3] {
    match data {
        Data::Constant(v) => *v,
        Data::Exact => f(exact.expect("validated: \"exact\" data needs [exact]"), x),
    }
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

/// Body force and tractions: f_I on the owned cells and owned boundary facets
/// (a facet belongs to the part of its first node), optionally weighted by
/// an energy weight α(x) (coupled scenes).
pub fn assemble_loads(
    scene: &Scene,
    mesh: &Mesh,
    node_cells: &Csr,
    part: &Partition,
    rank: usize,
    cells: &[u32],
    alpha: Option<&crate::efg::Weight>,
    b: &mut Vector,
) -> Result<(), AssemblyError> {
    let wt = |p: &[f64; 3]| alpha.map_or(1.0, |a| a(p));
    let d = mesh.dim;
    let m = &scene.material;
    let ex = scene.exact.as_ref();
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
                let f = data_at(bf, ex, &p, |e, p| e.body_force(p, d, m));
                for a in 0..=d {
                    for i in 0..d {
                        fe_[a][i] += w * vol * l[a] * f[i] * wt(&p);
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
                x[a] = mesh.coords[n as usize];
            }
            let area = if d == 2 {
                let t = crate::mesh::sub(x[1], x[0]);
                crate::mesh::dot(t, t).sqrt()
            } else {
                let c = crate::mesh::cross(crate::mesh::sub(x[1], x[0]), crate::mesh::sub(x[2], x[0]));
                0.5 * crate::mesh::dot(c, c).sqrt()
            };
            let normal = if nm.traction == Data::Exact { mesh.facet_normal(f, node_cells) } else { [0.0; 3] };
            let mut fe_ = [[0.0; 3]; 3];
            for (l, w) in rule.points.iter().zip(&rule.weights) {
                let p = at_bary(&x, l, d);
                let t = data_at(&nm.traction, ex, &p, |e, p| {
                    let s = e.stress(p, d, m);
                    let mut t = [0.0; 3];
                    for i in 0..d {
                        t[i] = (0..d).map(|j| s[i][j] * normal[j]).sum();
                    }
                    t
                });
                for a in 0..d {
                    for i in 0..d {
                        fe_[a][i] += w * area * l[a] * t[i] * wt(&p);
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

/// A constrained dof: natural node, component, value.
#[derive(Clone, Copy, Debug)]
pub struct Constraint {
    pub node: u32,
    pub comp: u8,
    pub value: f64,
}

/// All Dirichlet constraints (every rank computes the same list), checked to
/// hold the body: the rigid-body modes restricted to the constrained dofs
/// must have full rank.
pub fn dirichlet_constraints(scene: &Scene, mesh: &Mesh) -> Result<Vec<Constraint>, AssemblyError> {
    let d = mesh.dim;
    let mut value: Vec<Option<f64>> = vec![None; mesh.n_nodes() * d];
    for (k, dc) in scene.dirichlet.iter().enumerate() {
        let key = format!("dirichlet[{k}].boundary");
        let tag = mesh.boundary_id(&dc.boundary, &key)?;
        let mut any = false;
        for f in (0..mesh.n_facets()).filter(|&f| mesh.facet_tags[f] == tag) {
            any = true;
            for &n in mesh.facet(f) {
                let x = mesh.coords[n as usize];
                let u = data_at(&dc.value, scene.exact.as_ref(), &x, |e, p| e.displacement(p, d));
                for &c in &dc.components {
                    value[n as usize * d + c] = Some(u[c]);
                }
            }
        }
        if !any {
            return Err(AssemblyError::EmptyBoundary { key, name: dc.boundary.clone() });
        }
    }
    let list: Vec<Constraint> = value
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.map(|value| Constraint { node: (i / d) as u32, comp: (i % d) as u8, value }))
        .collect();
    let free = free_rigid_modes(mesh, &list);
    if free > 0 {
        return Err(AssemblyError::Floating { free });
    }
    Ok(list)
}

/// Number of rigid-body modes that the constrained dofs leave free: the
/// rank deficiency of the Gram matrix of the modes on those dofs.
pub fn free_rigid_modes(mesh: &Mesh, constrained: &[Constraint]) -> usize {
    free_rigid_modes_at(mesh.dim, &mesh.coords, constrained)
}

/// [`free_rigid_modes`] for any point set (`Constraint::node` indexes `coords`).
pub fn free_rigid_modes_at(d: usize, coords: &[[f64; 3]], constrained: &[Constraint]) -> usize {
    let nm = if d == 2 { 3 } else { 6 };
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for x in coords {
        for k in 0..3 {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    let c: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let l = (0..d).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max).max(f64::MIN_POSITIVE);
    let mut g = vec![vec![0.0; nm]; nm];
    for k in constrained {
        let x = coords[k.node as usize];
        let r: Vec<f64> = (0..3).map(|i| (x[i] - c[i]) / l).collect();
        let mut m = vec![0.0; nm];
        let i = k.comp as usize;
        m[i] = 1.0; // translation i
        if d == 2 {
            m[2] = if i == 0 { -r[1] } else { r[0] };
        } else {
            // rotations about x, y, z: ω × r
            let rot = [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]];
            for (q, row) in rot.iter().enumerate() {
                m[3 + q] = row[i];
            }
        }
        for a in 0..nm {
            for b in 0..nm {
                g[a][b] += m[a] * m[b];
            }
        }
    }
    // Rank by Gaussian elimination with full pivoting.
    let scale = (0..nm).map(|a| g[a][a]).fold(0.0f64, f64::max);
    let tol = 1e-10 * scale.max(f64::MIN_POSITIVE);
    let mut rank = 0;
    let mut rows: Vec<usize> = (0..nm).collect();
    let mut cols: Vec<usize> = (0..nm).collect();
    for _ in 0..nm {
        let mut best = (0.0, 0, 0);
        for (ri, &r) in rows.iter().enumerate() {
            for (ci, &cc) in cols.iter().enumerate() {
                if g[r][cc].abs() > best.0 {
                    best = (g[r][cc].abs(), ri, ci);
                }
            }
        }
        if best.0 <= tol {
            break;
        }
        let (pr, pc) = (rows.remove(best.1), cols.remove(best.2));
        rank += 1;
        for &r in &rows {
            let f = g[r][pc] / g[pr][pc];
            for &cc in &cols {
                g[r][cc] -= f * g[pr][cc];
            }
        }
    }
    nm - rank
}
