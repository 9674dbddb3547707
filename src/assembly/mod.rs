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
//! Dirichlet conditions are removed symmetrically (`MatZeroRowsColumns`).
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

/// Cells owned by `rank`, in natural order.
pub fn owned_cells(part: &Partition, rank: usize) -> Vec<u32> {
    (0..part.cell_part.len() as u32).filter(|&c| part.cell_part[c as usize] == rank as u32).collect()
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
                x[a] = mesh.coords[n as usize];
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
