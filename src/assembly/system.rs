//! The assemble stage: a [`Problem`]'s matrix and right-hand side in the
//! [`BlockLayout`], owner computes, the Dirichlet conditions removed.
//!
//! Each subdomain contributes its own block through the same code whatever
//! the problem: K_I and f_I (P1, pattern first, weighted by α_I when
//! coupled), K_II and f_II (EFG, weighted by α_II when coupled). A plain
//! problem hands its one block to PETSc as it is; a coupled one merges both
//! with the glue
//!
//! ```text
//!   [ K_I   0     Mᵀ ] [u_I ]   [f_I ]
//!   [ 0     K_II −Rᵀ ] [u_II] = [f_II]
//!   [ M    −R     0  ] [λ   ]   [0   ]
//! ```
//!
//! The constraint rows are scaled by E/h_Ξ² so that both block rows carry
//! stiffness units (λ = scale · the unknowns of its rows): residual norms
//! then weigh both, and units drop out of the iteration counts.
use crate::coupling::{self, Rows};
use crate::effects::Effects;
use crate::efg;
use crate::layout::{BlockLayout, Layout};
use crate::parallel::Ctx;
use crate::partition::Partition;
use crate::petsc::{MatStats, Matrix, Vector};
use crate::problem::{Coupled, FeDomain, MfDomain, Parts, Problem};
use crate::scene::Scene;
use crate::sparse::LocalCsr;
use crate::Error;
use std::time::Instant;

/// What the glue leaves for the solver and the post-processing.
pub struct GlueSystem {
    /// λ = scale · the unknowns of the constraint rows.
    pub scale: f64,
    /// The lumped multiplier mass ∫_Ξ ψ_s (scaled) per local λ row.
    pub lumped: Vec<f64>,
    /// E at each local λ row's node over the material's E (1 without
    /// zones): the augmented Lagrangian's γ and the Schur preconditioner
    /// follow the stiffness the band crosses.
    pub stiffness: Vec<f64>,
    /// E·A_Ξ (the H¹(Ξ) Gram) on this rank's λ rows, λ-space columns: the
    /// Schur preconditioner's (the Schur presets only).
    pub a_xi: Option<LocalCsr>,
    /// The scalar M and R as integrated on this rank (rows: band nodes),
    /// for the π reproduction check.
    pub m_xi: Rows,
    pub r_xi: Rows,
    /// The positions of this rank's u rows' nodes ([`owned_positions`]),
    /// for the u split's near-null space (the Schur presets only).
    pub u_coords: Option<Vec<[f64; 3]>>,
}

/// The assembled system of this rank.
pub struct System {
    pub a: Matrix,
    pub b: Vector,
    /// The initial guess, holding the Dirichlet values.
    pub x: Vector,
    /// The local rows of b and x that `a` keeps, when nodes held in every
    /// component have left it (plain FE); None when `a` has every row.
    pub kept: Option<Vec<usize>>,
    /// The rows left out of `a`, over all ranks.
    pub held: usize,
    pub stats: MatStats,
    /// EFG quadrature points, summed over the ranks (0 without Ω_II).
    pub quadrature_points: u64,
    pub glue: Option<GlueSystem>,
    /// Where the stage's time went, on this rank.
    pub times: AssemblyTimes,
}

/// The assemble stage's parts on one rank, in seconds: K_I and f_I, the
/// glue (M, R, W and A_Ξ), K_II and f_II, and the matrix (a coupled
/// problem's rows merged, the PETSc matrix and vectors made, the Dirichlet
/// rows, the near-null space).
#[derive(Clone, Copy, Debug, Default)]
pub struct AssemblyTimes {
    pub fe: f64,
    pub glue: f64,
    pub efg: f64,
    pub matrix: f64,
}

/// The assemble stage (collective).
pub fn assemble(
    ctx: &Ctx,
    scene: &Scene,
    problem: &Problem,
    parts: &Parts,
    layout: &BlockLayout,
    fx: &mut Effects,
) -> Result<System, Error> {
    let d = layout.dim;
    let mut rhs = vec![0.0; layout.local_rows()];
    let mut qp = 0;
    let mut glue = None;
    let mut times = AssemblyTimes::default();
    let since = |t: Instant| t.elapsed().as_secs_f64();
    let t = Instant::now();
    // one block straight into PETSc, or blocks merged with the glue
    let csr = match problem {
        Problem::Fe(fe) => {
            let (k, f) = fe_block(ctx, scene, fe, parts.fe.as_ref().expect("FE"), None, fx)?;
            rhs.copy_from_slice(&f);
            times.fe = since(t);
            k
        }
        Problem::Mf(mf) => {
            let (k, f, q) = mf_block(ctx, scene, mf, parts.mf.as_ref().expect("MF"), None, fx)?;
            rhs.copy_from_slice(&f);
            qp = q;
            times.efg = since(t);
            k
        }
        Problem::Coupled(c) => {
            let (fe_part, mf_part) = (parts.fe.as_ref().expect("FE"), parts.mf.as_ref().expect("MF"));
            let mut glue_rows = Rows::new(layout.local_rows());
            let cell_alpha = |cell: usize, l: &[f64]| c.glue.cell_alpha(&c.fe.mesh, cell, l);
            let alpha_i = |x: &[f64; 3]| c.glue.alpha_i(x);
            let (mut k_i, f_i) = fe_block(ctx, scene, &c.fe, fe_part, Some((&cell_alpha, &alpha_i)), fx)?;
            k_i.map_columns(|col| layout.fe(col / d, col % d));
            rhs[..f_i.len()].copy_from_slice(&f_i);
            times.fe = since(t);
            let t = Instant::now();
            glue = Some(glue_block(ctx, scene, c, fe_part, mf_part, layout, &mut glue_rows, fx)?);
            times.glue = since(t);
            let t = Instant::now();
            let alpha_ii = |x: &[f64; 3]| c.glue.alpha_ii(x);
            let (mut k_ii, f_ii, q) = mf_block(ctx, scene, &c.mf, mf_part, Some(&alpha_ii), fx)?;
            k_ii.map_columns(|col| layout.mf(col / d, col % d));
            let off = layout.nodes_of(ctx.rank)[0] * d;
            rhs[off..off + f_ii.len()].copy_from_slice(&f_ii);
            qp = q;
            times.efg = since(t);
            let t = Instant::now();
            // K_I's rows, then K_II's, then the λ rows, each with its glue
            // entries, in K_I's arrays
            let glue_csr = glue_rows.into_csr();
            let mut csr = k_i;
            csr.append(k_ii, glue_csr.rows());
            csr.merge(&glue_csr);
            // the glue rows' many small allocations freed: back to the
            // system before PETSc's arrays are mapped
            crate::petsc::release_free_heap();
            times.matrix = since(t);
            csr
        }
    };
    let t = Instant::now();
    let mut x0 = vec![0.0; layout.local_rows()];
    let (mut csr, first, kept) = match problem {
        Problem::Fe(fe) if !fe.constraints.is_empty() => {
            let e = super::eliminate(ctx.rank, |x| ctx.sum(x), csr, &mut rhs, &mut x0, &fe.constraints, parts.fe.as_ref().expect("FE"), d);
            (e.csr, e.first, Some(e.kept))
        }
        _ => (csr, layout.first(), None),
    };
    if let Problem::Coupled(c) = problem {
        let mut held = vec![f64::NAN; layout.global_rows()];
        for (g, v) in held_dofs(&c.fe, parts.fe.as_ref().expect("FE"), layout) {
            held[g] = v;
        }
        let held = |g: usize| Some(held[g]).filter(|v| !v.is_nan());
        super::cut_held(|x| ctx.sum(x), layout.global_rows(), &mut csr, first, held, &mut rhs, &mut x0);
    }
    // the iterative Schur solvers take the augmented blocks
    if let (Problem::Coupled(_), Some(g)) = (problem, glue.as_mut()) {
        if scene.solver.preset.is_schur() {
            let u_coords = g.u_coords.insert(owned_positions(problem, parts, layout));
            let spec = super::augment::Augment {
                lumped: &g.lumped,
                stiffness: &g.stiffness,
                gamma: scene.solver.augment,
                nest: scene.solver.nest,
                u_coords,
            };
            let aug = super::augment::augment(ctx, layout, csr, rhs, x0, spec)?;
            times.matrix += since(t);
            let quadrature_points = ctx.sum(qp as f64) as u64;
            return Ok(System { a: aug.a, b: aug.b, x: aug.x, kept: None, held: 0, stats: aug.stats, quadrature_points, glue, times });
        }
    }
    let mut a = Matrix::aij_in_place(first, d, csr.rowptr, csr.cols, csr.vals)?;
    a.assemble()?;
    let mut b = Vector::mpi(layout.local_rows(), d)?;
    b.with_local_mut(|s| s.copy_from_slice(&rhs))?;
    let mut x = b.duplicate()?;
    x.with_local_mut(|s| s.copy_from_slice(&x0))?;
    if !matches!(problem, Problem::Coupled(_)) {
        // the solver of a coupled problem sets the near-null space on its u split
        let positions = owned_positions(problem, parts, layout);
        let kept_points: Vec<[f64; 3]> = match &kept {
            Some(k) => k.iter().step_by(d).map(|&r| positions[r / d]).collect(),
            None => positions,
        };
        a.set_rigid_body_near_null_space(&coordinates(&kept_points, d)?)?;
    }
    let stats = a.stats()?;
    times.matrix += since(t);
    let held = layout.global_rows() - ctx.sum(kept.as_ref().map_or(layout.local_rows(), |k| k.len()) as f64) as usize;
    Ok(System { a, b, x, kept, held, stats, quadrature_points: ctx.sum(qp as f64) as u64, glue, times })
}

/// Points as a vector of block size d (the rigid-body near-null space's
/// input), this rank's part.
pub fn coordinates(points: &[[f64; 3]], d: usize) -> Result<Vector, crate::petsc::PetscError> {
    let mut v = Vector::mpi(points.len() * d, d)?;
    v.with_local_mut(|s| {
        for (i, p) in points.iter().enumerate() {
            s[i * d..(i + 1) * d].copy_from_slice(&p[..d]);
        }
    })?;
    Ok(v)
}

/// The global rows and values of the FE Dirichlet conditions, all ranks'.
fn held_dofs<'a>(fe: &'a FeDomain, part: &'a Partition, layout: &'a BlockLayout) -> impl Iterator<Item = (usize, f64)> + 'a {
    fe.constraints.iter().map(|c| (layout.fe(part.new_of_old[c.node as usize] as usize, c.comp as usize), c.value))
}

/// The positions of this rank's u rows' nodes: its FE nodes, then its
/// particles, in the order of the block layout.
pub fn owned_positions(problem: &Problem, parts: &Parts, layout: &BlockLayout) -> Vec<[f64; 3]> {
    let mut p = Vec::with_capacity(layout.local_rows() / layout.dim);
    if let (Some(fe), Some(part)) = (problem.fe(), parts.fe.as_ref()) {
        p.extend(part.owned_nodes(layout.rank).map(|n| *fe.mesh.x(part.old_of_new[n] as usize)));
    }
    if let (Some(mf), Some(part)) = (problem.mf(), parts.mf.as_ref()) {
        p.extend(part.owned_nodes(layout.rank).map(|n| *mf.cloud.x(part.old_of_new[n])));
    }
    p
}

/// K_I (own rows, FE numbering, pattern first) and f_I (own rows), with the
/// weight α_I of a coupled problem: in a cell at barycentric coordinates
/// (K_e at the centroid, the body force at its points), and at a point (the
/// tractions).
fn fe_block(
    ctx: &Ctx,
    scene: &Scene,
    fe: &FeDomain,
    part: &Partition,
    alpha: Option<crate::fe::Weights>,
    fx: &mut Effects,
) -> Result<(LocalCsr, Vec<f64>), Error> {
    let d = fe.mesh.dim;
    let own = Layout::of(d, part, ctx.rank);
    let pattern = super::fe_pattern(&fe.graph, part, &own);
    let mut k = match alpha {
        None => super::stiffness_csr(&fe.mesh, part, &own, &pattern, &fe.node_cells, &fe.materials, |_| 1.0)?,
        Some((cell, _)) => {
            let centroid = [1.0 / (d + 1) as f64; 4];
            super::stiffness_csr(&fe.mesh, part, &own, &pattern, &fe.node_cells, &fe.materials, |c| cell(c, &centroid[..=d]))?
        }
    };
    if !fe.springs.is_empty() {
        let at_point = |x: &[f64; 3]| alpha.map_or(1.0, |a| a.1(x));
        crate::springs::add_fe(&fe.mesh, &fe.node_cells, part, ctx.rank, &fe.springs, own.nodes.start * d, &at_point, &mut k)
            .map_err(crate::assembly::AssemblyError::from)?;
    }
    fe_terms(scene, fe, fx);
    let mut b = Vector::mpi(own.local_dofs(), d)?;
    b.set_all(0.0)?;
    let cells = super::owned_cells(&fe.mesh, part, ctx.rank);
    super::assemble_loads(scene, &fe.mesh, &fe.node_cells, &fe.materials, part, ctx.rank, &cells, alpha, &mut b)?;
    let f = b.with_local(|s| s.to_vec())?;
    Ok((k, f))
}

/// K_II and f_II (own rows, particle numbering), all terms weighted by
/// α_II(x) when given; with the quadrature points of this rank.
fn mf_block(
    ctx: &Ctx,
    scene: &Scene,
    mf: &MfDomain,
    part: &Partition,
    alpha: Option<&efg::Weight>,
    fx: &mut Effects,
) -> Result<(LocalCsr, Vec<f64>, usize), Error> {
    let own = Layout::of(mf.spec.dim, part, ctx.rank);
    let bc = mf.bc(scene, alpha);
    let local = ctx.agree(efg::assemble(&mf.efg(), &bc, part, &own).map_err(Error::from))?;
    mf_terms(mf, &bc, fx);
    Ok((local.k, local.f, local.quadrature_points))
}

/// M and −R (scaled) into the constraint rows and their transposes into the
/// u rows; the lumped W and, for the Schur preconditioner, E·A_Ξ.
#[allow(clippy::too_many_arguments)]
fn glue_block(
    ctx: &Ctx,
    scene: &Scene,
    c: &Coupled,
    fe_part: &Partition,
    mf_part: &Partition,
    layout: &BlockLayout,
    rows: &mut Rows,
    fx: &mut Effects,
) -> Result<GlueSystem, Error> {
    let (mesh, ov, d, me) = (&c.fe.mesh, &c.glue.ov, layout.dim, ctx.rank);
    glue_terms(&c.glue, fx);
    let pos = |v: u32| ov.nodes.binary_search(&v).expect("band node");
    let h = ov.h;
    let scale = c.fe.material.young / (h * h);
    let lm0 = layout.lm_rows().start - layout.first();
    let mut lumped = vec![0.0; layout.lm_rows().len()];
    let (mut m_xi, mut r_xi) = (Rows::new(ov.nodes.len()), Rows::new(ov.nodes.len()));
    // M (exact P1 mass on Ξ): rows of owned multipliers (M) and owned FE
    // nodes (Mᵀ); by nodal quadrature, its row sums on the diagonal
    // (dual multipliers: M is W exactly, ∫ μ_s ψ_p = δ_sp W_s)
    let diagonal = c.glue.transfer.m_diagonal();
    coupling::for_each_m(mesh, ov, |s, p, v| {
        let p = if diagonal { s } else { p };
        m_xi.add(pos(s), pos(p) as u32, v);
        let pn = fe_part.new_of_old[p as usize] as usize;
        for i in 0..d {
            let (lm_row, fe_col) = (layout.lm(pos(s), i), layout.fe(pn, i));
            if let Some(r) = layout.local(lm_row) {
                rows.push(r, fe_col, scale * v);
                lumped[r - lm0] += scale * v;
            }
            if let Some(r) = layout.local(fe_col) {
                rows.push(r, lm_row, scale * v);
            }
        }
    });
    let r_res = if c.glue.transfer == crate::scene::Transfer::Interpolation {
        // R_sa = W_s φ_a(x_s) at this rank's nodes of Ξ, W = M's row sums
        let w = m_xi.mul(&vec![1.0; ov.nodes.len()]);
        let mine = ov.nodes.iter().enumerate().filter(|(_, &s)| fe_part.node_part[s as usize] as usize == me);
        coupling::for_each_r_nodal(mesh, mine, &w, &c.mf.efg(), |k, a, v| r_xi.add(k, a, v))
    } else {
        // −R and −Rᵀ: each band cell integrated by its owner, the entries
        // then handed to the ranks whose rows hold them; φ is rational and
        // δ may be below h: the rule follows meshfree.gauss
        let mine = coupling::band_cells_of_rank(mesh, ov, fe_part, me);
        let (rule, basis) = (coupling::r_rule(mesh.dim, c.mf.spec.gauss), c.glue.multipliers());
        coupling::for_each_r_on(mesh, &mine, &c.mf.efg(), &rule, basis, |s, a, v| r_xi.add(pos(s), a, v))
    };
    ctx.agree(r_res.map_err(Error::from))?;
    coupling::share_r(ctx, &mut r_xi, ov, fe_part, mf_part);
    for (k, row) in r_xi.rows.iter().enumerate() {
        for &(a, v) in row {
            let an = mf_part.new_of_old[a as usize] as usize;
            for i in 0..d {
                let (lm_row, mf_col) = (layout.lm(k, i), layout.mf(an, i));
                if let Some(r) = layout.local(lm_row) {
                    rows.push(r, mf_col, -scale * v);
                }
                if let Some(r) = layout.local(mf_col) {
                    rows.push(r, lm_row, -scale * v);
                }
            }
        }
    }
    // a zone across Ξ: E at each band node, over the material's (a zone's
    // material is on both sides; zones and meshfree.E exclude each other)
    let materials = scene.materials();
    // (at the nodes this rank keeps: its own multipliers' and their
    // neighbours', all that the rows below read)
    let of_node: Vec<f64> = ov
        .nodes
        .iter()
        .map(|&v| if mesh.keeps_node(v as usize) { materials.at(mesh.x(v as usize), d).young / c.fe.material.young } else { f64::NAN })
        .collect();
    let mut stiffness = vec![1.0; lumped.len()];
    for (k, &f) in of_node.iter().enumerate() {
        for i in 0..d {
            if let Some(r) = layout.local(layout.lm(k, i)) {
                stiffness[r - lm0] = f;
            }
        }
    }
    let a_xi = scene.solver.preset.is_schur().then(|| {
        // the Schur preconditioner's stiffness: S ~ (1/E_I + 1/E_II) M A⁻¹ M / 2,
        // across a zone E at the two nodes (their geometric mean)
        let (e1, e2) = (c.fe.material.young, c.mf.material.young);
        let e_schur = 2.0 * e1 * e2 / (e1 + e2);
        let mut ax = Rows::new(lumped.len());
        coupling::for_each_h1(mesh, ov, ov.diameter, |s, p, v| {
            let (ks, kp) = (pos(s), pos(p));
            // (× 1.0 without zones: exact, the same bits)
            let e = e_schur * (of_node[ks] * of_node[kp]).sqrt();
            for i in 0..d {
                if let Some(r) = layout.local(layout.lm(ks, i)) {
                    ax.push(r - lm0, layout.lm_space(kp, i), e * v);
                }
            }
        });
        ax.into_csr()
    });
    Ok(GlueSystem { scale, lumped, stiffness, a_xi, m_xi, r_xi, u_coords: None })
}

/// The terms that the assembly of `problem` runs, in order: what `femfree
/// check` lists without assembling. The stages register the same terms
/// through the same functions as they assemble them.
pub fn terms(scene: &Scene, problem: &Problem) -> Effects {
    let mut fx = Effects::default();
    if let Some(fe) = problem.fe() {
        fe_terms(scene, fe, &mut fx);
    }
    if let Some(g) = problem.glue() {
        glue_terms(g, &mut fx);
    }
    if let Some(mf) = problem.mf() {
        let alpha = |_: &[f64; 3]| 1.0;
        mf_terms(mf, &mf.bc(scene, problem.glue().map(|_| &alpha as &efg::Weight)), &mut fx);
    }
    fx
}

fn fe_terms(scene: &Scene, fe: &FeDomain, fx: &mut Effects) {
    fx.add("fe_elasticity");
    if !fe.constraints.is_empty() {
        fx.add("dirichlet");
    }
    if fe.materials.of_cell.iter().any(|&m| m != 0) {
        fx.add("material_zones");
    }
    if scene.body_force.is_some() {
        fx.add("body_force");
    }
    if scene.thermal.is_some() && fe.materials.list.iter().any(|m| m.expansion != 0.0) {
        fx.add("thermal_strain");
    }
    if !scene.neumann.is_empty() {
        fx.add("traction");
    }
    if !fe.springs.is_empty() {
        fx.add("springs");
    }
}

fn mf_terms(mf: &MfDomain, bc: &efg::Bc, fx: &mut Effects) {
    fx.add("mls_elasticity");
    match mf.spec.placement {
        crate::particles::Placement::Jittered { .. } => fx.add("jittered_particles"),
        crate::particles::Placement::Clustered { .. } => fx.add("clustered_particles"),
        _ => {}
    }
    if !bc.materials.zones.is_empty() {
        fx.add("material_zones");
    }
    if !bc.dirichlet.is_empty() {
        fx.add("nitsche_dirichlet");
    }
    if bc.body_force.is_some() {
        fx.add("body_force");
    }
    if bc.thermal.is_some() {
        fx.add("thermal_strain");
    }
    if !bc.neumann.is_empty() {
        fx.add("traction");
    }
    if !bc.springs.is_empty() {
        fx.add("springs");
    }
    for c in &mf.cracks.list {
        fx.add(match c.criterion {
            crate::crack::Criterion::Visibility => "crack_visibility",
            crate::crack::Criterion::Diffraction => "crack_diffraction",
        });
    }
}

fn glue_terms(glue: &crate::problem::Glue, fx: &mut Effects) {
    fx.add(match glue.weights {
        crate::scene::Weights::Ramp => "coupling_ramp",
        crate::scene::Weights::Half => "coupling_half",
        crate::scene::Weights::None => "coupling_unweighted",
    });
}
