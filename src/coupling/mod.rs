//! The coupling of Ω_I (FE) and Ω_II (MLS) on the overlap Ξ, method.md §3–4:
//! the element-aligned overlap band, the energy weights α_I + α_II = 1, the
//! coupling matrices
//!
//!   M_sp = ∫_Ξ ψ_s ψ_p   (multiplier × FE),   R_sa = ∫_Ξ ψ_s φ_a   (multiplier × MLS),
//!
//! and the transfer operator π = M⁻¹R, the L² projection of the meshfree field
//! onto the FE space on Ξ. The assembly of the coupled system
//! (`assembly::system`) and the inf-sup study build on it.
mod locate;

pub use locate::Locator;

use crate::efg::{Efg, Workspace};
use crate::fe::p1_gradients;
use crate::fe::quadrature::{self, Rule};
use crate::mesh::{Csr, Mesh};
use crate::mls::MlsError;
use crate::particles::Cloud;
use crate::partition::Partition;
pub use crate::sparse::Rows;

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum CouplingError {
    #[error("the meshfree region {min:?}..{max:?} holds no whole FE element: the overlap Ξ is empty; enlarge [meshfree] or refine [mesh]")]
    EmptyOverlap { min: [f64; 3], max: [f64; 3] },
    #[error("the meshfree region {min:?}..{max:?} reaches outside the FE mesh; keep it inside the mesh's bounding box")]
    OutsideMesh { min: [f64; 3], max: [f64; 3] },
    #[error("the overlap needs at least one element layer (got {0})")]
    NoLayers(usize),
    #[error("crack[{index}] crosses the overlap Ξ (FE cell {cell} near {at:?}): the multipliers would glue its faces shut; keep the crack inside the meshfree core (enlarge [meshfree] or lower coupling.layers)")]
    CrackInOverlap { index: usize, cell: u32, at: [f64; 3] },
    #[error("particle {particle} at {at:?}: its support reaches no FE cell of Ξ or of the meshfree core, so nothing holds it (α_II = 0 there): the meshfree box's faces cut through FE cells; on a Gmsh mesh make the box a volume of the geometry, so that its faces are mesh faces")]
    ParticleOutsideOverlap { particle: usize, at: [f64; 3] },
    #[error("{key} = \"{boundary}\": the meshfree core reaches that boundary (at {at:?}), where the FE mesh is cut away and the meshfree side holds conditions only on the faces of its box: keep the region off it (a smaller meshfree.margin, or meshfree.min and meshfree.max)")]
    ConditionInCore { key: String, boundary: String, at: [f64; 3] },
    #[error("the multiplier mass M on the {nodes} nodes of Ξ is not positive definite (a degenerate band cell?); check the mesh around the meshfree region")]
    MassNotSpd { nodes: usize },
    #[error(transparent)]
    Mls(#[from] MlsError),
}

/// The overlap Ξ: whole FE cells inside the meshfree box, in layers counted
/// from the box's boundary; cells deeper than `layers` are removed from Ω_I.
#[derive(Clone, Debug)]
pub struct Overlap {
    /// FE cells of Ξ, in increasing order.
    pub cells: Vec<u32>,
    /// Per FE cell: true when it lies in the meshfree core (not in Ω_I).
    pub removed: Vec<bool>,
    /// FE nodes of Ξ (the multiplier nodes N_h(Ξ)), sorted.
    pub nodes: Vec<u32>,
    /// Per FE node: α_I, the FE energy weight (1 outside the meshfree box,
    /// ramping linearly to 0 at the inner boundary of the band).
    pub alpha_fe: Vec<f64>,
    /// The band's mesh size (`band_h`) and the diameter of its bounding
    /// box (`band_diameter`), found on the whole mesh, so that every rank
    /// has them once the mesh is cut to its own.
    pub h: f64,
    pub diameter: f64,
}

fn inside(x: &[f64; 3], min: &[f64; 3], max: &[f64; 3], dim: usize) -> bool {
    let tol = 1e-12 * (0..dim).map(|k| max[k] - min[k]).fold(0.0, f64::max);
    (0..dim).all(|k| x[k] >= min[k] - tol && x[k] <= max[k] + tol)
}

/// Builds Ξ with `layers` element layers inside the box `min..max`.
pub fn overlap(mesh: &Mesh, node_cells: &Csr, min: [f64; 3], max: [f64; 3], layers: usize) -> Result<Overlap, CouplingError> {
    overlap_of_boxes(mesh, node_cells, &[(min, max)], layers)
}

/// Builds Ξ with `layers` element layers inside the union of `boxes`: a
/// cell is inside when its nodes all lie in one box, and the layers are
/// counted from the union's boundary.
pub fn overlap_of_boxes(mesh: &Mesh, node_cells: &Csr, boxes: &[([f64; 3], [f64; 3])], layers: usize) -> Result<Overlap, CouplingError> {
    if layers == 0 {
        return Err(CouplingError::NoLayers(layers));
    }
    let d = mesh.dim;
    let n = mesh.n_nodes();
    let inner: Vec<bool> = (0..mesh.n_cells())
        .map(|c| boxes.iter().any(|(min, max)| mesh.cell(c).iter().all(|&v| inside(mesh.x(v as usize), min, max, d))))
        .collect();
    // node layer: 0 on nodes touched by an outside cell, then one more per cell layer
    let mut layer = vec![usize::MAX; n];
    for c in (0..mesh.n_cells()).filter(|&c| !inner[c]) {
        for &v in mesh.cell(c) {
            layer[v as usize] = 0;
        }
    }
    for k in 0..layers {
        for v in 0..n {
            if layer[v] != k {
                continue;
            }
            for &c in node_cells.row(v) {
                if inner[c as usize] {
                    for &w in mesh.cell(c as usize) {
                        if layer[w as usize] == usize::MAX {
                            layer[w as usize] = k + 1;
                        }
                    }
                }
            }
        }
    }
    let mut cells = Vec::new();
    let mut removed = vec![false; mesh.n_cells()];
    for c in (0..mesh.n_cells()).filter(|&c| inner[c]) {
        // a band cell has a node in layers 0..layers (it touches the band's outer part)
        let lowest = mesh.cell(c).iter().map(|&v| layer[v as usize]).min().unwrap_or(usize::MAX);
        if lowest < layers {
            cells.push(c as u32);
        } else {
            removed[c] = true;
        }
    }
    if cells.is_empty() {
        let (min, max) = bounding(boxes);
        return Err(CouplingError::EmptyOverlap { min, max });
    }
    let mut nodes: Vec<u32> = cells.iter().flat_map(|&c| mesh.cell(c as usize).iter().copied()).collect();
    nodes.sort_unstable();
    nodes.dedup();
    let alpha_fe = (0..n)
        .map(|v| match layer[v] {
            usize::MAX => 0.0,
            k => 1.0 - (k.min(layers) as f64) / layers as f64,
        })
        .collect();
    let mut ov = Overlap { cells, removed, nodes, alpha_fe, h: 0.0, diameter: 0.0 };
    (ov.h, ov.diameter) = (band_h(mesh, &ov), band_diameter(mesh, &ov));
    Ok(ov)
}

/// The bounding box of `boxes`.
pub fn bounding(boxes: &[([f64; 3], [f64; 3])]) -> ([f64; 3], [f64; 3]) {
    let mut b = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for (min, max) in boxes {
        for k in 0..3 {
            b.0[k] = b.0[k].min(min[k]);
            b.1[k] = b.1[k].max(max[k]);
        }
    }
    b
}

/// Each node's id in the mesh [`reduce`] makes (`u32::MAX` for a node of
/// the removed cells alone): the kept nodes in order of first use.
pub fn kept_nodes(mesh: &Mesh, removed: &[bool]) -> Vec<u32> {
    let mut map = vec![u32::MAX; mesh.n_nodes()];
    let mut next = 0;
    for c in (0..mesh.n_cells()).filter(|&c| !removed[c]) {
        for &v in mesh.cell(c) {
            if map[v as usize] == u32::MAX {
                map[v as usize] = next;
                next += 1;
            }
        }
    }
    map
}

/// The FE mesh with the meshfree core (`removed` cells) cut out, nodes
/// renumbered in order of first use, facets kept where all their nodes stay.
pub fn reduce(mesh: &Mesh, removed: &[bool]) -> Mesh {
    let map = kept_nodes(mesh, removed);
    let mut coords = vec![[0.0; 3]; map.iter().filter(|&&m| m != u32::MAX).count()];
    for (v, &m) in map.iter().enumerate().filter(|(_, &m)| m != u32::MAX) {
        coords[m as usize] = *mesh.x(v);
    }
    let mut cells = Vec::new();
    let mut cell_groups = Vec::new();
    for c in (0..mesh.n_cells()).filter(|&c| !removed[c]) {
        cell_groups.extend(mesh.cell_groups.get(c));
        cells.extend(mesh.cell(c).iter().map(|&v| map[v as usize]));
    }
    let mut facets = Vec::new();
    let mut facet_tags = Vec::new();
    for f in 0..mesh.n_facets() {
        if mesh.facet(f).iter().all(|&v| map[v as usize] != u32::MAX) {
            facets.extend(mesh.facet(f).iter().map(|&v| map[v as usize]));
            facet_tags.push(mesh.facet_tags[f]);
        }
    }
    let (boundary_names, group_names) = (mesh.boundary_names.clone(), mesh.group_names.clone());
    let mut m = Mesh::new(mesh.dim, coords, cells);
    (m.facets, m.facet_tags, m.boundary_names, m.cell_groups, m.group_names) =
        (facets, facet_tags, boundary_names, cell_groups, group_names);
    m
}

/// The center of a cell's nodes and the largest distance from it to a node
/// (a ball holding the cell).
pub fn cell_ball(mesh: &Mesh, c: u32, x: &mut [[f64; 3]; 4]) -> ([f64; 3], f64) {
    mesh.cell_coords(c as usize, x);
    let n = mesh.nodes_per_cell();
    let center: [f64; 3] = std::array::from_fn(|k| x[..n].iter().map(|p| p[k]).sum::<f64>() / n as f64);
    let radius = x[..n].iter().map(|p| (0..3).map(|k| (p[k] - center[k]).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
    (center, radius)
}

/// A superset of R's pattern: (FE node, particle) for the nodes of each
/// band cell and the particles whose support may meet it (within its
/// circumradius + ρ_max of its center), sorted. Built node by node (one
/// search per Ξ node, kept where one of its cells' balls holds the
/// particle), so the pairs are never held more than once.
pub fn r_pairs(mesh: &Mesh, ov: &Overlap, cloud: &Cloud) -> Vec<(u32, u32)> {
    let pos = |v: u32| ov.nodes.binary_search(&v).expect("a band node");
    // the Ξ cells of each Ξ node (CSR over ov.nodes), with their balls
    let mut x = [[0.0; 3]; 4];
    let balls: Vec<([f64; 3], f64)> = ov.cells.iter().map(|&c| cell_ball(mesh, c, &mut x)).collect();
    let mut ptr = vec![0usize; ov.nodes.len() + 1];
    for &c in &ov.cells {
        mesh.cell(c as usize).iter().for_each(|&v| ptr[pos(v) + 1] += 1);
    }
    for k in 0..ov.nodes.len() {
        ptr[k + 1] += ptr[k];
    }
    let mut fill = ptr.clone();
    let mut cells_of = vec![0u32; ptr[ov.nodes.len()]];
    for (i, &c) in ov.cells.iter().enumerate() {
        for &v in mesh.cell(c as usize) {
            let k = pos(v);
            cells_of[fill[k]] = i as u32;
            fill[k] += 1;
        }
    }
    drop(fill);
    let rho = cloud.rho_max();
    let d2 = |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum::<f64>();
    let (mut pairs, mut near) = (Vec::new(), Vec::new());
    for (k, &s) in ov.nodes.iter().enumerate() {
        let mine = &cells_of[ptr[k]..ptr[k + 1]];
        let xs = mesh.x(s as usize);
        let reach = node_reach(xs, mine.iter().map(|&i| balls[i as usize]), rho);
        cloud.within(xs, reach * (1.0 + 1e-12), &mut near);
        near.retain(|&a| {
            let xa = cloud.x(a);
            mine.iter().any(|&i| {
                let (m, r) = &balls[i as usize];
                d2(xa, m) < (r + rho) * (r + rho)
            })
        });
        near.sort_unstable();
        pairs.extend(near.iter().map(|&a| (s, a)));
    }
    pairs
}

/// Marks in `keep` (natural ids) the particles that the glue reads on rank
/// `me`: those that may reach the band cells it integrates, and those that
/// may reach a band cell around one of its multiplier nodes (their R rows,
/// whole once [`share_r`] has run, and φ at the node for the interpolating
/// transfer). `node_cells` holds the rows of this rank's nodes at least.
pub fn reads(mesh: &Mesh, node_cells: &Csr, ov: &Overlap, fe: &Partition, me: usize, cloud: &Cloud, keep: &mut [bool]) {
    let (mut x, mut near) = ([[0.0; 3]; 4], Vec::new());
    for c in band_cells_of_rank(mesh, ov, fe, me) {
        let (center, radius) = cell_ball(mesh, c, &mut x);
        cloud.reaching(&center, radius, &mut near);
        near.iter().for_each(|&a| keep[a as usize] = true);
    }
    for &s in ov.nodes.iter().filter(|&&s| fe.node_part[s as usize] as usize == me) {
        let xs = mesh.x(s as usize);
        let balls = node_cells.row(s as usize).iter().filter(|c| ov.cells.binary_search(c).is_ok()).map(|&c| cell_ball(mesh, c, &mut x));
        let reach = node_reach(xs, balls, cloud.rho_max());
        cloud.within(xs, reach * (1.0 + 1e-9), &mut near);
        near.iter().for_each(|&a| keep[a as usize] = true);
    }
}

/// How far from node x_s a particle of R's row s may lie: the farthest
/// reach of the balls of the node's band cells, each's distance + radius +
/// ρ_max (at least ρ_max: φ at the node).
fn node_reach(xs: &[f64; 3], balls: impl Iterator<Item = ([f64; 3], f64)>, rho_max: f64) -> f64 {
    let dist = |m: &[f64; 3]| (0..3).map(|k| (m[k] - xs[k]).powi(2)).sum::<f64>().sqrt();
    balls.map(|(m, r)| dist(&m) + r + rho_max).fold(rho_max, f64::max)
}

/// The band cells rank `me` integrates R on: those it owns in the FE
/// partition, so that each cell is integrated once ([`share_r`] then hands
/// each entry to the ranks whose rows hold it).
pub fn band_cells_of_rank(mesh: &Mesh, ov: &Overlap, fe: &Partition, me: usize) -> Vec<u32> {
    kept_band_cells(mesh, ov).filter(|&c| fe.owns_cell(mesh, c as usize, me)).collect()
}

/// Completes this rank's R (rows: positions in `ov.nodes`, columns:
/// particles) from the others' partial sums: after it, R's entries are
/// whole in the rows of this rank's multipliers (its band nodes) and in the
/// columns of its particles (collective). Each rank sends an entry it
/// integrated to the owner of its node and to the owner of its particle.
pub fn share_r(ctx: &crate::parallel::Ctx, r: &mut Rows, ov: &Overlap, fe: &Partition, mf: &Partition) {
    if ctx.size == 1 {
        return;
    }
    let mut to = vec![Vec::new(); ctx.size];
    for (k, row) in r.rows.iter().enumerate() {
        let ps = fe.node_part[ov.nodes[k] as usize] as usize;
        for &(a, v) in row {
            let pa = mf.node_part[a as usize] as usize;
            // positions and particle ids are exact in f64 (< 2^53)
            let e = [k as f64, a as f64, v];
            if ps != ctx.rank {
                to[ps].extend_from_slice(&e);
            }
            if pa != ctx.rank && pa != ps {
                to[pa].extend_from_slice(&e);
            }
        }
    }
    for e in ctx.exchange(&to).chunks_exact(3) {
        r.add(e[0] as usize, e[1] as u32, e[2]);
    }
}

/// Refuses a crack that cuts a cell of Ξ (the glue would close it).
pub fn check_cracks(mesh: &Mesh, ov: &Overlap, cracks: &crate::crack::Cracks) -> Result<(), CouplingError> {
    let k = mesh.dim + 1;
    let mut x = [[0.0; 3]; 4];
    for &c in &ov.cells {
        mesh.cell_coords(c as usize, &mut x);
        for (index, cr) in cracks.list.iter().enumerate() {
            if cr.cuts(&x[..k]) {
                let mut at = [0.0; 3];
                for v in &x[..k] {
                    for (a, b) in at.iter_mut().zip(v) {
                        *a += b / k as f64;
                    }
                }
                return Err(CouplingError::CrackInOverlap { index, cell: c, at });
            }
        }
    }
    Ok(())
}

/// Visits `f(s, p, ∫_T a ∇ψ_s·∇ψ_p + b ψ_s ψ_p)` for every P1 cell T of
/// `cells` (exact: the P1 mass is |T|/((d+1)(d+2)) (1 + δ_sp)).
pub fn for_each_p1(mesh: &Mesh, cells: impl IntoIterator<Item = u32>, a: f64, b: f64, mut f: impl FnMut(u32, u32, f64)) {
    let d = mesh.dim;
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    for c in cells {
        mesh.cell_coords(c as usize, &mut x);
        let vol = p1_gradients(d, &x, &mut g).expect("validated mesh");
        let k = b * vol / ((d + 1) * (d + 2)) as f64;
        let cell = mesh.cell(c as usize);
        for (i, &s) in cell.iter().enumerate() {
            for (j, &p) in cell.iter().enumerate() {
                let grad = if a == 0.0 { 0.0 } else { a * vol * (0..d).map(|q| g[i][q] * g[j][q]).sum::<f64>() };
                f(s, p, grad + if s == p { 2.0 * k } else { k });
            }
        }
    }
}

/// The band cells `mesh` keeps (all of Ξ on a whole mesh; on a mesh cut to
/// a rank's reads, at least every cell around its own nodes, so that the
/// rows of its own nodes are whole).
fn kept_band_cells<'a>(mesh: &'a Mesh, ov: &'a Overlap) -> impl Iterator<Item = u32> + 'a {
    ov.cells.iter().copied().filter(|&c| mesh.keeps_cell(c as usize))
}

/// Visits the entries of M: `f(s, p, ∫_T ψ_s ψ_p)` per band cell T that
/// `mesh` keeps (`kept_band_cells`), with s and p FE node ids.
pub fn for_each_m(mesh: &Mesh, ov: &Overlap, f: impl FnMut(u32, u32, f64)) {
    for_each_p1(mesh, kept_band_cells(mesh, ov), 0.0, 1.0, f);
}

/// Visits the entries of the H¹(Ξ) Gram of the FE basis on Ξ (method.md
/// §5): `f(s, p, ∫_T ∇ψ_s·∇ψ_p + L⁻² ψ_s ψ_p)` per band cell T that `mesh`
/// keeps.
pub fn for_each_h1(mesh: &Mesh, ov: &Overlap, l: f64, f: impl FnMut(u32, u32, f64)) {
    for_each_p1(mesh, kept_band_cells(mesh, ov), 1.0, 1.0 / (l * l), f);
}

/// The band's mesh size: h with |T| = h^d / d! (the Kuhn cells of a cube of
/// side h), from the mean cell volume (on a whole mesh; kept as
/// [`Overlap::h`]).
fn band_h(mesh: &Mesh, ov: &Overlap) -> f64 {
    let d = mesh.dim;
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    let vol: f64 = ov
        .cells
        .iter()
        .map(|&c| {
            mesh.cell_coords(c as usize, &mut x);
            p1_gradients(d, &x, &mut g).expect("validated mesh")
        })
        .sum();
    let fact = (1..=d).product::<usize>() as f64;
    (fact * vol / ov.cells.len().max(1) as f64).powf(1.0 / d as f64)
}

/// The diameter of Ξ's bounding box (the length L of the H¹(Ξ) norm; on a
/// whole mesh, kept as [`Overlap::diameter`]).
fn band_diameter(mesh: &Mesh, ov: &Overlap) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &s in &ov.nodes {
        for k in 0..mesh.dim {
            lo[k] = lo[k].min(mesh.x(s as usize)[k]);
            hi[k] = hi[k].max(mesh.x(s as usize)[k]);
        }
    }
    (0..mesh.dim).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt()
}

/// The rule R is integrated with on each band cell, for `meshfree.gauss`
/// = `gauss`: ψ_s φ_a is polynomial × rational, so the rule sets R's error
/// (method.md, "Quadrature of R and M"). Up to 3 points per direction, the
/// symmetric degree-5 rule (14 points on a tetrahedron, 7 on a triangle),
/// which is both cheaper and of higher degree than the 27-point (9-point)
/// Duffy rule of degree 3 (4) it replaces; beyond, the Duffy rule of
/// `gauss` points per direction.
pub fn r_rule(dim: usize, gauss: usize) -> Rule {
    match gauss {
        0..=3 => quadrature::degree5(dim),
        n => quadrature::simplex(dim, n),
    }
}

/// Visits the points of `rule` on each of `cells` (band cells): `f(cell
/// nodes, barycentric coordinates (= ψ of the nodes), x, weight × |T|)`.
pub fn for_each_band_point<E>(
    mesh: &Mesh,
    cells: &[u32],
    rule: &Rule,
    mut f: impl FnMut(&[u32], &[f64], &[f64; 3], f64) -> Result<(), E>,
) -> Result<(), E> {
    let d = mesh.dim;
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    for &c in cells {
        mesh.cell_coords(c as usize, &mut x);
        let vol = p1_gradients(d, &x, &mut g).expect("validated mesh");
        let cell = mesh.cell(c as usize);
        for (l, w) in rule.points.iter().zip(&rule.weights) {
            let mut p = [0.0; 3];
            for a in 0..=d {
                for k in 0..3 {
                    p[k] += l[a] * x[a][k];
                }
            }
            f(cell, &l[..=d], &p, w * vol)?;
        }
    }
    Ok(())
}

/// The multipliers' basis on Ξ: the FE space's own ψ_s (the paper's), or
/// the dual basis μ_s = (d + 2) ψ_s − 1 on each cell, biorthogonal to it:
/// ∫_T μ_s ψ_p = δ_sp |T| / (d + 1) (method.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Multipliers {
    Standard,
    Dual,
}

/// Visits every contribution to R: `f(s, a, w μ_s φ_a)` per point of
/// `rule` on each band cell ([`r_rule`]: φ_a is rational, the rule sets the
/// error), s an FE node id, a a particle, μ_s the multipliers' `basis`.
pub fn for_each_r(
    mesh: &Mesh,
    ov: &Overlap,
    efg: &Efg,
    rule: &Rule,
    basis: Multipliers,
    f: impl FnMut(u32, u32, f64),
) -> Result<(), MlsError> {
    for_each_r_on(mesh, &ov.cells, efg, rule, basis, f)
}

/// [`for_each_r`] on some of the band cells: one call per (cell, node,
/// particle), summed over the cell's points first.
pub fn for_each_r_on(
    mesh: &Mesh,
    cells: &[u32],
    efg: &Efg,
    rule: &Rule,
    basis: Multipliers,
    mut f: impl FnMut(u32, u32, f64),
) -> Result<(), MlsError> {
    let k_dual = (mesh.dim + 2) as f64;
    let mut ws = Workspace::default();
    let mut phi = Vec::new();
    // the cell's entries: (particle, ∫_T ψ_s φ_a for the cell's nodes s)
    let mut acc: Vec<(u32, [f64; 4])> = Vec::new();
    let mut slot = vec![u32::MAX; efg.cloud.len()];
    let (mut candidates, mut x) = (Vec::new(), [[0.0; 3]; 4]);
    for &c in cells {
        // one search per cell: the particles whose support may meet it
        let (center, radius) = cell_ball(mesh, c, &mut x);
        efg.cloud.reaching(&center, radius, &mut candidates);
        for_each_band_point(mesh, &[c], rule, |_, psi, p, w| {
            efg.shape_values_among(p, &candidates, &mut ws, &mut phi)?;
            for &(a, v) in &phi {
                let k = match slot[a as usize] {
                    u32::MAX => {
                        slot[a as usize] = acc.len() as u32;
                        acc.push((a, [0.0; 4]));
                        acc.len() - 1
                    }
                    k => k as usize,
                };
                for (e, &l) in acc[k].1.iter_mut().zip(psi) {
                    *e += w * l * v;
                }
            }
            Ok(())
        })?;
        acc.sort_unstable_by_key(|e| e.0);
        if basis == Multipliers::Dual {
            // ∫ μ_s φ_a = (d + 2) ∫ ψ_s φ_a − ∫ φ_a, and Σ_s ψ_s = 1
            for (_, v) in acc.iter_mut() {
                let all: f64 = v[..=mesh.dim].iter().sum();
                v[..=mesh.dim].iter_mut().for_each(|e| *e = k_dual * *e - all);
            }
        }
        for (k, &s) in mesh.cell(c as usize).iter().enumerate() {
            for (a, v) in &acc {
                f(s, *a, v[k]);
            }
        }
        for (a, _) in acc.drain(..) {
            slot[a as usize] = u32::MAX;
        }
    }
    Ok(())
}

/// R by nodal quadrature (`coupling.transfer = "interpolation"`):
/// `f(k, a, W_k φ_a(x_k))` for the nodes of Ξ given as (position in
/// `ov.nodes`, node id), W the lumped mass (M's row sums).
pub fn for_each_r_nodal<'a>(
    mesh: &Mesh,
    nodes: impl Iterator<Item = (usize, &'a u32)>,
    w: &[f64],
    efg: &Efg,
    mut f: impl FnMut(usize, u32, f64),
) -> Result<(), MlsError> {
    let mut ws = Workspace::default();
    let mut phi = Vec::new();
    for (k, &s) in nodes {
        efg.shape_values(mesh.x(s as usize), &mut ws, &mut phi)?;
        for &(a, v) in &phi {
            f(k, a, w[k] * v);
        }
    }
    Ok(())
}

/// M_sp = ∫_Ξ μ_s ψ_p (Ξ nodes × Ξ nodes, indexed by position in
/// `ov.nodes`) for the multipliers' `basis`: the P1 mass, or for the dual
/// basis its row sums on the diagonal (W, exactly).
pub fn mass(mesh: &Mesh, ov: &Overlap, basis: Multipliers) -> Rows {
    assert!(mesh.is_whole(), "the whole M: a whole mesh");
    let mut m = Rows::new(ov.nodes.len());
    let pos = |v: u32| ov.nodes.binary_search(&v).expect("a band node");
    for_each_m(mesh, ov, |s, p, v| m.add(pos(s), pos(if basis == Multipliers::Dual { s } else { p }) as u32, v));
    m
}

/// R (Ξ nodes × particles): ∫_Ξ μ_s φ_a for the multipliers' `basis`, see
/// [`for_each_r`].
pub fn coupling(mesh: &Mesh, ov: &Overlap, efg: &Efg, rule: &Rule, basis: Multipliers) -> Result<Rows, CouplingError> {
    let mut r = Rows::new(ov.nodes.len());
    for_each_r(mesh, ov, efg, rule, basis, |s, a, v| r.add(ov.nodes.binary_search(&s).expect("a band node"), a, v))?;
    Ok(r)
}

/// π u = M⁻¹ (R u): FE nodal values on Ξ of the L² projection of the
/// meshfree field with coefficients `u` (one component).
pub fn transfer(m: &Rows, r: &Rows, u: &[f64]) -> Result<Vec<f64>, CouplingError> {
    project(m, r.mul(u))
}

/// M⁻¹ b (b = R u: see [`transfer`]), by a sparse Cholesky factor of M.
pub fn project(m: &Rows, b: Vec<f64>) -> Result<Vec<f64>, CouplingError> {
    let llt = m.cholesky().ok_or(CouplingError::MassNotSpd { nodes: m.rows.len() })?;
    Ok(llt.solve(b))
}
