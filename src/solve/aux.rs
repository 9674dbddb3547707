//! The auxiliary space of the u split: P1 on the full mesh, and the
//! patches of its block smoother.
//!
//! One BoomerAMG V-cycle on A_γ (FE nodes and particles together) takes 1.5
//! to 3 times more outer iterations when the particles sit off the FE nodes
//! (README, "What the outer count of schur_amg depends on"): the penalty
//! γBᵀW⁻¹B ties each particle to the nodes of its cell with weights that
//! change from particle to particle, and AMG's strong connections cross
//! between the two point sets. A two-level method keeps them apart
//! (auxiliary-space preconditioning, Xu 1996; Hiptmair–Xu 2007):
//!
//! ```text
//!   B⁻¹ = S ∘ (P A_aux⁻¹ Pᵀ) ∘ S      (PCMG, two levels, multiplicative)
//! ```
//!
//! - **The auxiliary space** V_aux is P1 on the full mesh (the meshfree core
//!   not cut out), with the scene's Dirichlet conditions.
//! - **P : V_aux → u** is the identity on the FE nodes and P1 interpolation
//!   at the particles: MLS reproduces linear fields, so Pv is, on both
//!   sides, the field v_h up to O(h²), and B(Pv) = M v − R I_h v is small.
//!   The penalty vanishes on the coarse space, which is the smooth part
//!   of the error.
//! - **A_aux** is the plain P1 stiffness of the full mesh (α_I + α_II = 1
//!   on Ξ) in the scene's materials (with a `meshfree.E` of its own, α_I
//!   C_I + α_II C_II on each cell, α at its centroid), with the
//!   scene's springs on the full mesh's facets (and, where the springs
//!   alone hold the body in some rigid mode, the rigid-body modes as its
//!   near-null space for BoomerAMG's interpolation), not the
//!   Galerkin PᵀA_γP: that product couples nodes up to 2ρ +
//!   2h apart through the EFG rows and would be denser than K_II. A_aux is
//!   spectrally equivalent to it on smooth fields and is what BoomerAMG
//!   solves best (plain FE: 30 CG iterations at 1 M dofs).
//! - **S** is a smoother on A_γ itself (options of the prefix
//!   `fieldsplit_u_mg_levels_`): it takes what P cannot represent, the
//!   particles' misfit against the interpolant, which the penalty makes
//!   stiff. Where many particles share an FE cell of Ξ a point sweep does
//!   not reach that misfit: `"schur_patch"` puts a block smoother after
//!   the SOR sweep, each FE node of Ξ solved together with the particles
//!   around it ([`patches`]; README "Large coupled runs, sixteenth part"),
//!   and where the supports are wide each node of the core with its
//!   particles (seventeenth part).
//!
//! Ownership: an FE node stays with its FE owner, a node of the core alone
//! goes to the owner of the particle nearest to it: each rank claims those
//! whose nearest particle is its own, on the particles it keeps, and the
//! claims are summed, so every rank holds the same partition. The full mesh
//! is made again from the scene for the build and freed after it (the
//! coupled problem keeps Ω_I's mesh and the box's cells of the full one);
//! a rank lists the cells and the neighbours of its own nodes only.
use crate::assembly::{fe_pattern, stiffness_csr};
use crate::constraints;
use crate::coupling::{self, Locator};
use crate::layout::{BlockLayout, Layout};
use crate::material::PerCell;
use crate::mesh::Mesh;
use crate::parallel::Ctx;
use crate::particles::Cloud;
use crate::partition::{self, Partition};
use crate::petsc::{Int, Matrix, Subdomain};
use crate::problem::{Coupled, MfDomain, Parts};
use crate::scene::Scene;
use crate::sparse::LocalCsr;
use crate::Error;

/// The coarse level of the u split: P (u rows, V_aux columns) and A_aux.
pub struct AuxSpace {
    pub interp: Matrix,
    pub op: Matrix,
}

/// The rank that owns the particle nearest each point (collective): each
/// rank claims the points whose nearest particle is one of its own
/// ([`Cloud::nearest_within`] ρ_max, exact on a cut cloud, which keeps the
/// particles within 2ρ_max of its own), and the claims are summed. A point
/// that no particle lies within ρ_max of goes to rank 0.
fn nearest_owners<'a>(ctx: &Ctx, cloud: &Cloud, part: &Partition, points: impl Iterator<Item = &'a [f64; 3]>) -> Vec<u32> {
    let claims: Vec<f64> = points
        .map(|x| match cloud.nearest_within(x, cloud.rho_max()) {
            Some(a) if part.node_part[a as usize] as usize == ctx.rank => (ctx.rank + 1) as f64,
            _ => 0.0,
        })
        .collect();
    ctx.sum_vec(&claims).into_iter().map(|r| (r as u32).saturating_sub(1)).collect()
}

/// The nodes of the full mesh over the ranks (collective): FE nodes with
/// their FE owner, core nodes with the owner of their nearest particle.
fn aux_partition(ctx: &Ctx, full: &Mesh, c: &Coupled, parts: &Parts, reduced: &[u32]) -> Partition {
    let (fe_part, mf_part) = (parts.fe.as_ref().expect("FE"), parts.mf.as_ref().expect("MF"));
    let core: Vec<usize> = (0..full.n_nodes()).filter(|&v| reduced[v] == u32::MAX).collect();
    let core_part = nearest_owners(ctx, &c.mf.cloud, mf_part, core.iter().map(|&v| full.x(v)));
    let mut node_part: Vec<u32> = reduced.iter().map(|&r| if r == u32::MAX { 0 } else { fe_part.node_part[r as usize] }).collect();
    core.iter().zip(core_part).for_each(|(&v, p)| node_part[v] = p);
    // (its edge cut is not counted: nothing reads it)
    partition::from_parts(ctx.size, node_part, 0)
}

/// What the build of A_aux on a P1 mesh of the auxiliary space needs, on
/// this rank's rows of the partition `aux`.
struct AuxRows {
    own: Layout,
    /// The cells of this rank's nodes only.
    node_cells: crate::mesh::Csr,
    aux_dofs: std::ops::Range<usize>,
    /// The scene's Dirichlet conditions on the mesh, by dof of `aux`.
    held: Vec<bool>,
    /// The springs alone hold the body in some rigid mode: soft springs
    /// leave those modes nearly free of energy, which BoomerAMG's coarse
    /// spaces then need to hold (the presets' `vec_interp_variant`).
    on_springs: bool,
    /// A_aux's pattern on this rank's rows.
    pattern: crate::sparse::BlockPattern,
}

impl AuxRows {
    fn new(scene: &Scene, mesh: &Mesh, aux: &Partition, d: usize, rank: usize) -> Result<AuxRows, Error> {
        let own = Layout::of(d, aux, rank);
        let node_cells = mesh.node_cells_where(|v| aux.node_part[v] as usize == rank);
        let graph = mesh.node_graph(&node_cells);
        let aux_dofs = own.nodes.start * d..own.nodes.end * d;
        let mut held = vec![false; mesh.n_nodes() * d];
        let dirichlet = constraints::dirichlet_constraints(scene, mesh)?;
        for k in &dirichlet {
            held[aux.new_of_old[k.node as usize] as usize * d + k.comp as usize] = true;
        }
        let on_springs = constraints::free_rigid_modes(mesh, &dirichlet) > 0;
        drop(dirichlet);
        let pattern = fe_pattern(&graph, aux, &own);
        Ok(AuxRows { own, node_cells, aux_dofs, held, on_springs, pattern })
    }
}

/// P and A_aux on this rank's rows (collective: the matrices are made).
pub fn build(ctx: &Ctx, scene: &Scene, c: &Coupled, parts: &Parts, layout: &BlockLayout) -> Result<AuxSpace, Error> {
    let d = layout.dim;
    let rank = layout.rank;
    // the full mesh again (the problem keeps Ω_I's mesh and the box's
    // cells only), for as long as the build takes
    // (agreed before the collective partition below: no rank waits there)
    let full = &crate::problem::read_mesh(ctx, scene)?;
    assert_eq!(full.n_cells(), c.glue.ov_full.removed.len(), "the full mesh made again is the one Ξ was found on");
    let reduced = coupling::kept_nodes(full, &c.glue.ov_full.removed);
    let aux = aux_partition(ctx, full, c, parts, &reduced);
    // A_aux: the P1 stiffness of the full mesh, held rows and columns
    // removed (the row keeps its diagonal)
    let AuxRows { own, node_cells, aux_dofs, held, on_springs, pattern } = AuxRows::new(scene, full, &aux, d, rank)?;
    let cell = |e: usize| (full.centroid(e), full.group_of(e));
    let fe_materials = PerCell::new(&scene.materials(), d, full.n_cells(), cell);
    // Ω_II's own E (`meshfree.E`): each cell takes α_I C_I + α_II C_II, α at
    // its centroid, as the two sides share Ξ's energy. ν is shared (and a
    // zone's cell has its material on both sides), so that is C_I scaled
    // by α_I + α_II E_II/E_I: one pass. α is kept for the cells of this
    // rank's nodes in the box; the core's cells are Ω_II's alone, as in
    // the system, which has no Ω_I cell there (α_I is 1 in the core
    // without weights); α_I = 1 and α_II = 0 elsewhere
    let two_e = (c.mf.material.young != scene.material.young).then(|| {
        let (lo, hi) = (&c.mf.spec.min, &c.mf.spec.max);
        let removed = &c.glue.ov_full.removed;
        let mut alpha = std::collections::HashMap::new();
        for v in own.nodes.clone().map(|n| aux.old_of_new[n] as usize) {
            for &e in node_cells.row(v) {
                if removed[e as usize] {
                    alpha.insert(e, (0.0, 1.0));
                    continue;
                }
                let x = full.centroid(e as usize);
                if (0..d).all(|k| x[k] > lo[k] && x[k] < hi[k]) {
                    alpha.entry(e).or_insert_with(|| (c.glue.alpha_i(&x), c.glue.alpha_ii(&x)));
                }
            }
        }
        (alpha, PerCell::new(&c.mf.materials, d, full.n_cells(), cell))
    });
    let weight = |e: usize| match &two_e {
        None => 1.0,
        Some((alpha, mf_materials)) => {
            let (a_i, a_ii) = alpha.get(&(e as u32)).copied().unwrap_or((1.0, 0.0));
            a_i + a_ii * mf_materials.of(e).young / fe_materials.of(e).young
        }
    };
    let mut k = stiffness_csr(full, &aux, &own, &pattern, &node_cells, &fe_materials, weight)?;
    drop(two_e);
    drop(pattern);
    // the scene's springs on the full mesh's facets (on both sides: they
    // hold A_aux where the Dirichlet conditions alone leave it floating)
    crate::springs::add_fe(full, &node_cells, &aux, rank, &scene.springs, aux_dofs.start, &|_| 1.0, &mut k)?;
    let rigid = on_springs.then(|| own.nodes.clone().map(|n| *full.x(aux.old_of_new[n] as usize)).collect::<Vec<_>>());
    let op = coarse_operator(k, &held, aux_dofs.start, d, rigid.as_deref())?;
    // P: the identity on this rank's FE nodes, P1 interpolation at its
    // particles (in the u space's numbering); nothing to or from a held dof
    let (fe_part, mf_part) = (parts.fe.as_ref().expect("FE"), parts.mf.as_ref().expect("MF"));
    let mut full_of_reduced = vec![0u32; fe_part.node_part.len()];
    for (v, &r) in reduced.iter().enumerate().filter(|(_, &r)| r != u32::MAX) {
        full_of_reduced[r as usize] = v as u32;
    }
    let mut fe_held = vec![false; fe_part.node_part.len() * d];
    for k in &c.fe.constraints {
        fe_held[k.node as usize * d + k.comp as usize] = true;
    }
    let (mut rowptr, mut cols, mut vals) = (vec![0 as Int], Vec::new(), Vec::new());
    for p in fe_part.owned_nodes(rank) {
        let old = fe_part.old_of_new[p] as usize;
        let col = aux.new_of_old[full_of_reduced[old] as usize] as usize * d;
        for k in 0..d {
            if !fe_held[old * d + k] && !held[col + k] {
                cols.push((col + k) as Int);
                vals.push(1.0);
            }
            rowptr.push(cols.len() as Int);
        }
    }
    // particles in cells that the box's faces cut (Ω_I's, α_I = 1) are
    // found among the cells whose ball meets the box
    let mine = mf_part.owned_nodes(rank);
    let pos = |a: usize| c.mf.cloud.x(mf_part.old_of_new[a]);
    let outside = mine.clone().any(|a| c.glue.locate_in_box(pos(a)).is_none());
    let around = outside.then(|| around_box(full, &c.mf.spec.min, &c.mf.spec.max));
    let mut entries: Vec<(Int, f64)> = Vec::with_capacity(4);
    for a in mine {
        let x = pos(a);
        let at = c.glue.locate_in_box(x).or_else(|| around.as_ref().and_then(|l| l.find(full, x)));
        interpolated((full, &aux, &held), at, &mut entries, (&mut rowptr, &mut cols, &mut vals));
    }
    let mut interp = Matrix::aij_rect_in_place(aux_dofs, d, rowptr, cols, vals)?;
    interp.assemble()?;
    Ok(AuxSpace { interp, op })
}

/// The d rows of P at a point located in cell `at` of the auxiliary
/// space's mesh (with its barycentric coordinates; no entry where it was
/// not found): P1 interpolation, columns in the partition `aux`'s
/// numbering, none to a held dof. `entries` is scratch.
fn interpolated(
    (mesh, aux, held): (&Mesh, &Partition, &[bool]),
    at: Option<(u32, [f64; 4])>,
    entries: &mut Vec<(Int, f64)>,
    (rowptr, cols, vals): (&mut Vec<Int>, &mut Vec<Int>, &mut Vec<f64>),
) {
    let d = mesh.dim as Int;
    entries.clear();
    if let Some((cell, l)) = at {
        for (&v, &w) in mesh.cell(cell as usize).iter().zip(&l).filter(|(_, w)| w.abs() > 1e-14) {
            entries.push((aux.new_of_old[v as usize] as Int * d, w));
        }
        entries.sort_unstable_by_key(|e| e.0);
    }
    for k in 0..d {
        for &(col, w) in entries.iter().filter(|e| !held[(e.0 + k) as usize]) {
            cols.push(col + k);
            vals.push(w);
        }
        rowptr.push(cols.len() as Int);
    }
}

/// A_aux from its stiffness rows (this rank's, from global row `first`):
/// the held rows and columns removed (a held row keeps its diagonal), as
/// BoomerAMG's own matrix, with the rigid-body modes at this rank's nodes
/// `rigid` as its near-null space where springs alone hold the body.
fn coarse_operator(k: LocalCsr, held: &[bool], first: usize, d: usize, rigid: Option<&[[f64; 3]]>) -> Result<Matrix, Error> {
    let (mut rowptr, mut cols, mut vals) = (vec![0 as Int], Vec::with_capacity(k.cols.len()), Vec::with_capacity(k.cols.len()));
    for r in 0..k.rows() {
        let g = first + r;
        for (col, v) in k.row(r) {
            let keep = if held[g] { col as usize == g } else { !held[col as usize] };
            if keep {
                cols.push(col);
                vals.push(v);
            }
        }
        rowptr.push(cols.len() as Int);
    }
    drop(k);
    let mut op = Matrix::aij_in_place(first, d, rowptr, cols, vals)?;
    op.assemble()?;
    // BoomerAMG's own matrix: no AIJ kept beside it
    let mut op = op.into_hypre()?;
    if let Some(xs) = rigid {
        op.set_rigid_body_near_null_space(&crate::assembly::system::coordinates(xs, d)?)?;
    }
    Ok(op)
}

/// The background cells of an all-meshfree scene as a P1 mesh: its one
/// box, Kuhn simplices on its grid (by default a cell per lattice
/// spacing, so that a lattice's particles are its nodes).
fn background_mesh(mf: &MfDomain) -> Mesh {
    // (an all-meshfree scene's region is one box: scene::meshfree_region)
    debug_assert_eq!(mf.spec.patches.len(), 1);
    let p = &mf.spec.patches[0];
    crate::mesh::box_mesh(p.min, p.max, &p.cells)
}

/// The background nodes over the ranks (collective): each with the owner
/// of the particle nearest to it.
fn background_partition(ctx: &Ctx, grid: &Mesh, mf: &MfDomain, part: &Partition) -> Partition {
    partition::from_parts(ctx.size, nearest_owners(ctx, &mf.cloud, part, grid.coords().iter()), 0)
}

/// The auxiliary space of an all-meshfree scene (`"aux"`; collective):
/// V_aux is P1 on the background cells with the scene's Dirichlet
/// conditions held, A_aux its stiffness in the scene's materials with its
/// springs, and P interpolates V_aux at the particles (the identity on a
/// lattice, whose particles are the grid's nodes). MLS reproduces linear
/// fields, so P carries the smooth part of the error as in the coupled
/// case; what it cannot carry is the SOR sweep's.
pub fn build_meshfree(ctx: &Ctx, scene: &Scene, mf: &MfDomain, part: &Partition, layout: &BlockLayout) -> Result<AuxSpace, Error> {
    let d = layout.dim;
    let rank = layout.rank;
    let grid = background_mesh(mf);
    let aux = background_partition(ctx, &grid, mf, part);
    let AuxRows { own, node_cells, aux_dofs, held, on_springs, pattern } = AuxRows::new(scene, &grid, &aux, d, rank)?;
    let materials = PerCell::new(&mf.materials, d, grid.n_cells(), |e| (grid.centroid(e), None));
    let mut k = stiffness_csr(&grid, &aux, &own, &pattern, &node_cells, &materials, |_| 1.0)?;
    drop(pattern);
    crate::springs::add_fe(&grid, &node_cells, &aux, rank, &scene.springs, aux_dofs.start, &|_| 1.0, &mut k)?;
    let rigid = on_springs.then(|| own.nodes.clone().map(|n| *grid.x(aux.old_of_new[n] as usize)).collect::<Vec<_>>());
    let op = coarse_operator(k, &held, aux_dofs.start, d, rigid.as_deref())?;
    // P at this rank's particles, in their rows' order; nothing to a held dof
    let at = Locator::new(&grid, (0..grid.n_cells() as u32).collect());
    let (mut rowptr, mut cols, mut vals) = (vec![0 as Int], Vec::new(), Vec::new());
    let mut entries: Vec<(Int, f64)> = Vec::with_capacity(4);
    for a in part.owned_nodes(rank) {
        let x = mf.cloud.x(part.old_of_new[a]);
        interpolated((&grid, &aux, &held), at.find(&grid, x), &mut entries, (&mut rowptr, &mut cols, &mut vals));
    }
    let mut interp = Matrix::aij_rect_in_place(aux_dofs, d, rowptr, cols, vals)?;
    interp.assemble()?;
    Ok(AuxSpace { interp, op })
}

/// A locator of the full mesh's cells whose bounding ball meets the box
/// `min..max`.
fn around_box(full: &Mesh, min: &[f64; 3], max: &[f64; 3]) -> Locator {
    let d = full.dim;
    let mut x = [[0.0; 3]; 4];
    let cells = (0..full.n_cells() as u32)
        .filter(|&e| {
            let (m, r) = coupling::cell_ball(full, e, &mut x);
            let gap: f64 = (0..d).map(|k| (min[k] - m[k]).max(m[k] - max[k]).max(0.0).powi(2)).sum();
            gap <= r * r
        })
        .collect();
    Locator::new(full, cells)
}

/// The patch radius, in the node's nearest FE neighbour's distance h, of
/// the nodes of Ξ on Ω_II's artificial boundary when the particles are
/// finer than [`OUTER_SPACING`] of h. The ramp takes α_II to 0 there, so
/// the particles near that boundary have little EFG energy of their own,
/// and the penalty holds only their projection on the FE space: many
/// nearly free particles per FE node, which a patch of radius h does not
/// hold together. With constant weights (`coupling.weights = "half"`,
/// which fails the patch test) the count is flat where the ramp's is not:
/// at h/2 off the nodes 22 outer iterations against 609 (README "Large
/// coupled runs, twenty-third part"). `coupled_mms_3d`, 16³ cells, 2
/// layers, jittered 0.3, 2 ranks, outer iterations and whole run against
/// the outer nodes' radius:
///
/// | δ/h | h | 1.3 h | 1.6 h |
/// |---|---|---|---|
/// | 0.8 | 28, 1.51 s | 26, 1.76 s | 26, 2.03 s |
/// | 2/3 | 39, 3.58 s | 29, 2.81 s | 28, 4.38 s |
/// | 0.62 | 56, 5.98 s | 31, 3.74 s | 29, 4.34 s |
/// | 0.55 | 97, 13.7 s | 36, 7.53 s | 32, 10.4 s |
/// | 0.5 | 609, 91.9 s | 118, 20.9 s | 48, 13.0 s |
/// | 0.47 | 178, 31.7 s | 108, 24.4 s | 82, 29.4 s |
///
/// At 1 layer, 0.55 h and 0.62 h: 68 → 30 and 44 → 28 (7.93 → 5.30 s,
/// 4.43 → 3.31 s). Not where the supports are wide (dilatation above
/// [`crate::scene::AMG_DILATATION`]): at 2.2 the counts fall (0.55 h, 2
/// layers 69 → 52; `crack_block_3d` 77 → 59; `crack_penny_3d` 79 → 73) but
/// the time does not (16.7 → 17.1 s; 6.8 → 6.5 s; the penny 25 % slower);
/// nor with a crack: `crack_block_3d` at dilatation 1.8 takes 58 → 53
/// outer iterations but 3.8–4.0 → 4.5–4.7 s.
pub const OUTER_RADIUS: f64 = 1.3;

/// The particle spacing, in FE cells, below which the outer nodes of Ξ
/// take patches of [`OUTER_RADIUS`] (at 0.8 of a cell they save 2 outer
/// iterations of 28 and cost 17 % of the time).
pub const OUTER_SPACING: f64 = 0.75;

/// Whether Ξ's outer nodes take patches of [`OUTER_RADIUS`] where the
/// particles are finer than [`OUTER_SPACING`]: under the ramp, in 3D (where
/// it is measured), supports not wide (they reach deeper into Ξ, where α_II
/// is larger, and the core has patches of its own) and no crack (its
/// patches lose by them). The build ([`patches`]) and the memory model ask
/// the same.
pub fn widens_outer(dim: usize, weights: crate::scene::Weights, dilatation: f64, cracked: bool) -> bool {
    dim == 3 && weights == crate::scene::Weights::Ramp && dilatation <= crate::scene::AMG_DILATATION && !cracked
}

/// Marks in `keep` (natural ids) the particles that [`patches`] reads on
/// `rank` (on a whole cloud): those within the widest patch radius, or
/// ρ_max for the nearest one, of its nodes of Ξ, and within h of the core
/// nodes whose nearest particle it owns.
pub fn reads(c: &Coupled, parts: &Parts, rank: usize, keep: &mut [bool]) {
    let (fe_part, mf_part) = (parts.fe.as_ref().expect("FE"), parts.mf.as_ref().expect("MF"));
    let cloud = &c.mf.cloud;
    let mut near = Vec::new();
    let mut mark = |x: &[f64; 3], r: f64| {
        cloud.within(x, r * (1.0 + 1e-6), &mut near);
        near.iter().for_each(|&a| keep[a as usize] = true);
    };
    for &v in c.glue.ov.nodes.iter().filter(|&&v| fe_part.node_part[v as usize] as usize == rank) {
        mark(c.fe.mesh.x(v as usize), (OUTER_RADIUS * patch_h(c, v)).max(cloud.rho_max()));
    }
    for (x, h, _) in core_patch_nodes(c).filter(|&(_, _, a)| mf_part.node_part[a as usize] as usize == rank) {
        mark(&x, h);
    }
}

/// The distance from FE node v of Ξ to its nearest FE neighbour: the h its
/// patch's radius is measured in (an own node's row of the graph is kept).
fn patch_h(c: &Coupled, v: u32) -> f64 {
    let mesh = &c.fe.mesh;
    let x = mesh.x(v as usize);
    let dist = |y: &[f64; 3]| (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f64>().sqrt();
    c.fe.graph.row(v as usize).iter().map(|&w| dist(mesh.x(w as usize))).fold(f64::INFINITY, f64::min)
}

/// The nodes of the meshfree core that take patches (wide supports only):
/// each with its h and the particle nearest it, where one lies within ρ_max
/// (exact on a cut cloud: [`Cloud::nearest_within`]), whose owner builds the
/// patch.
fn core_patch_nodes(c: &Coupled) -> impl Iterator<Item = ([f64; 3], f64, u32)> + '_ {
    let cloud = &c.mf.cloud;
    let wide = c.mf.spec.dilatation > crate::scene::AMG_DILATATION;
    let nodes = if wide { c.glue.core_nodes() } else { Vec::new() };
    nodes.into_iter().filter_map(move |(x, h)| cloud.nearest_within(&x, cloud.rho_max()).map(|a| (x, h, a)))
}

/// The patches of `"schur_patch"`'s block smoother on A_γ (the sweep's of
/// [`super::patch`], or a PCASM's subdomains; in the u space's rows): each
/// of this rank's FE nodes on Ξ with the particles within its nearest FE
/// neighbour's distance (h on a box mesh), all d components. Particles of
/// other ranks are in it, its correction is kept on this rank's rows:
/// without them a rank's border cuts the patches (`coupled_mms_3d`, 16³,
/// δ = h/2: 640 outer iterations against 143 with them, 116 on one rank).
/// The radius, on `crack_block_3d` (δ = 0.55h, dilatation 1.8, each
/// rank's own particles only): 0.7, 1 and 1.3 times it take 147, 105 and
/// 96 outer iterations in 7.6, 6.4 and 8.3 s. What the point smoother
/// cannot reach is there: many particles tied by the penalty γBᵀW⁻¹B to
/// few FE nodes.
///
/// Where the supports are wide (dilatation above
/// [`crate::scene::AMG_DILATATION`]), each node of the meshfree core has a
/// patch too: its particles within the same distance, the patch of the
/// rank that owns the particle nearest to it. A wide support makes
/// coefficient vectors that oscillate from particle to particle nearly
/// free of energy, and a point sweep does not damp them anywhere in the
/// cloud. Measured on 2 ranks (outer iterations, set-up + solve; README
/// "Large coupled runs, seventeenth part"): `crack_penny_3d` 190 → 73,
/// 30.5 → 14.7 s; `crack_block_3d` 94 → 67; at dilatation 1.6 and 1.8 the
/// counts do not move (25 → 25, 45 → 44) and the patches cost 5–23 %.
///
/// In 3D, where the particles are finer than [`OUTER_SPACING`] of a cell,
/// the supports are not wide and no crack is in the cloud, the nodes on
/// Ω_II's artificial boundary (Ξ's
/// outer layer, α_II = 0 under the ramp) take their particles within
/// [`OUTER_RADIUS`] times that distance.
pub fn patches(c: &Coupled, parts: &Parts, layout: &BlockLayout) -> Vec<Subdomain> {
    let d = layout.dim;
    let rank = layout.rank;
    let (fe_part, mf_part) = (parts.fe.as_ref().expect("FE"), parts.mf.as_ref().expect("MF"));
    let (fe_own, mf_own) = (fe_part.owned_nodes(rank), mf_part.owned_nodes(rank));
    let u_first = layout.u_space_first();
    let mut near = Vec::new();
    // a patch: `rows` and those of the particles within `radius` of x,
    // this rank's and other ranks'; none unless particle `holding` (if
    // given) is among them
    let mut patch = |x: &[f64; 3], radius: f64, mut rows: Vec<Int>, holding: Option<u32>| {
        // (the particles a lattice puts at just that distance are in)
        c.mf.cloud.within(x, radius * (1.0 + 1e-9), &mut near);
        if holding.is_some_and(|a| !near.contains(&a)) {
            return None;
        }
        for &a in &near {
            let q = mf_part.new_of_old[a as usize] as usize;
            rows.extend((0..d).map(|k| match layout.space(layout.mf(q, k)) {
                crate::layout::Space::U(i) => i as Int,
                crate::layout::Space::Lm(_) => unreachable!("a particle's row is in the u space"),
            }));
        }
        rows.sort_unstable();
        Some(Subdomain { rows })
    };
    // the particles' own spacing near x: the nearest one's support over the
    // dilatation (a graded cloud's is local)
    // (on a cut cloud exact within ρ_max: Cloud::nearest_within; a node no
    // particle is as near has no particles to widen a patch for)
    let cloud = &c.mf.cloud;
    let particle_spacing =
        |x: &[f64; 3]| cloud.nearest_within(x, cloud.rho_max()).map_or(f64::INFINITY, |a| cloud.rho(a) / c.mf.spec.dilatation);
    let outer = widens_outer(d, c.glue.weights, c.mf.spec.dilatation, !c.mf.cracks.is_empty());
    let mut out = Vec::new();
    for &v in &c.glue.ov.nodes {
        let p = fe_part.new_of_old[v as usize] as usize;
        if !fe_own.contains(&p) {
            continue;
        }
        let (x, h) = (c.fe.mesh.x(v as usize), patch_h(c, v));
        let radius =
            if outer && c.glue.ov.alpha_fe[v as usize] == 1.0 && particle_spacing(x) < OUTER_SPACING * h { OUTER_RADIUS * h } else { h };
        out.extend(patch(x, radius, (0..d).map(|k| (u_first + (p - fe_own.start) * d + k) as Int).collect(), None));
    }
    for (x, h, a) in core_patch_nodes(c).filter(|&(_, _, a)| mf_own.contains(&(mf_part.new_of_old[a as usize] as usize))) {
        // (none where the nearest particle is farther than h: a cloud
        // coarser than the cells, where patches do not pay)
        out.extend(patch(&x, h, Vec::new(), Some(a)));
    }
    out
}
