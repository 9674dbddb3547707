//! The coupled saddle point solved iteratively, method.md §6:
//!
//! ```text
//! [ A   Bᵀ ] [u]   [f]        A = blkdiag(K_I, K_II),  B = [M  −R]
//! [ B   0  ] [λ] = [0]
//! ```
//!
//! - **Augmented Lagrangian.** The meshfree patch usually floats, so K_II and
//!   A are singular and a Schur complement on A does not exist. Since B u = 0
//!   at the solution, A_γ = A + γ Bᵀ W⁻¹ B (W the lumped multiplier mass)
//!   gives the same solution and is SPD. Where a zone of another material
//!   crosses Ξ, γ on each multiplier row is scaled by E at its node (γ W
//!   then stands for diag(γ_s W_s) below, and E A_Ξ takes E at the nodes).
//!   With B's rows scaled by E/h_Ξ² (assembly::system), γ = `augment` makes
//!   the added term as stiff as K at the mesh scale; the formulas below hold
//!   in the scaled system unchanged.
//! - **Splits.** u (FE and particles, block size d, rigid-body near-null
//!   space) and λ, index sets from the block layout.
//! - **Schur preconditioner.** S_γ = −B A_γ⁻¹ Bᵀ. By Sherman–Morrison–
//!   Woodbury (B A_γ⁻¹ Bᵀ)⁻¹ = (B A⁻¹ Bᵀ)⁻¹ + γ W⁻¹, and B A⁻¹ Bᵀ behaves
//!   like M (E A_Ξ)⁻¹ M (A_Ξ the H¹(Ξ) Gram, the inf-sup norm of §5). So
//!   S_γ⁻¹ ≈ P = −W⁻¹ (E A_Ξ + γ W) W⁻¹, a sparse matrix that the λ split
//!   applies as its preconditioner (PCMAT): spectrally equivalent under
//!   refinement, unlike `selfp` (A₁₁ = 0 here).
//! - **Matrix kind.** The assembly hands over A_γ, Bᵀ and B as a MatNest
//!   (PCFIELDSPLIT takes its blocks as they are) or joined as one AIJ
//!   (`solver.nest = false`; the split then copies its u block out).
use super::SolveTimes;
use crate::assembly::system::coordinates;
use crate::layout::BlockLayout;
use crate::parallel::Ctx;
use crate::petsc::{IndexSet, Int, Ksp, Matrix, SolveReport, Subdomain, Vector};
use crate::sparse::LocalCsr;
use crate::Error;

/// This rank's part of the saddle point and the data of its preconditioner.
pub struct Saddle<'a> {
    /// The block layout: this rank's u rows (FE, then particles) and λ rows,
    /// and their numbering in the u and λ spaces alone.
    pub layout: &'a BlockLayout,
    /// This rank's FE rows on Ξ (offsets among its u rows, sorted): the
    /// meshfree sub-split takes them too (overlapping Schwarz, below).
    pub band_fe_rows: Vec<usize>,
    /// Positions of this rank's u nodes (FE nodes, then particles), in order.
    pub u_coords: &'a [[f64; 3]],
    /// Lumped multiplier mass ∫_Ξ ψ_s per local λ row.
    pub lumped: &'a [f64],
    /// E at each local λ row's node over the material's (γ follows it).
    pub stiffness: &'a [f64],
    /// E·A_Ξ on this rank's λ rows, with λ-space global columns.
    pub a_xi: LocalCsr,
    /// γ of the augmented Lagrangian.
    pub gamma: f64,
    /// Join the blocks as MatNest (true) or one AIJ (false).
    pub nest: bool,
    /// The auxiliary space of a two-level u split (`-fieldsplit_u_pc_type
    /// mg`), built only when the options ask for one.
    pub aux: Box<dyn FnOnce() -> Result<super::aux::AuxSpace, Error> + 'a>,
    /// The patches of a block smoother on A_γ (`"schur_patch"`'s composite
    /// with femfree's sweep, or a PCASM or a shell PC the options name),
    /// made only when the options ask.
    pub patches: Box<dyn FnOnce() -> Vec<Subdomain> + 'a>,
}

/// What the iterative saddle-point solve did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SaddleReport {
    pub outer: SolveReport,
    /// Total iterations of the u split's and the λ split's solvers.
    pub split_iterations: Vec<usize>,
    pub gamma: f64,
    pub matrix: &'static str,
}

/// Solves the augmented saddle point `a x = b` (assembly::augment: A_γ in
/// the u block, the Dirichlet rows out) with the options in PETSc's
/// database (collective).
pub fn solve(ctx: &Ctx, a: &Matrix, b: &Vector, x: &mut Vector, s: Saddle) -> Result<(SaddleReport, SolveTimes), Error> {
    let t0 = std::time::Instant::now();
    let l = s.layout;
    let d = l.dim;
    let (u_rows, lm_rows) = (l.u_rows(), l.lm_rows());
    let (n_u, n_lm, n_fe) = (u_rows.len(), lm_rows.len(), l.fe_rows().len());
    let (lm_first, u_first) = (l.lm_space_first(), l.u_space_first());
    let is_u = IndexSet::stride(u_rows.start, n_u, d)?;
    let is_lm = IndexSet::stride(lm_rows.start, n_lm, d)?;
    let coords = coordinates(&s.u_coords[..n_u / d], d)?;
    is_u.set_rigid_body_near_null_space(&coords)?;
    // P = −W⁻¹ (E A_Ξ + γ W) W⁻¹ on the λ space
    let LocalCsr { rowptr, cols, mut vals } = s.a_xi;
    for r in 0..n_lm {
        for j in rowptr[r] as usize..rowptr[r + 1] as usize {
            if cols[j] as usize == lm_first + r {
                vals[j] += s.gamma * s.stiffness[r] * s.lumped[r];
            }
            vals[j] = -vals[j];
        }
    }
    let mut p = Matrix::aij_in_place(lm_first, d, rowptr, cols, vals)?;
    p.assemble()?;
    let mut w_inv = Vector::mpi(n_lm, d)?;
    w_inv.with_local_mut(|v| {
        for (o, w) in v.iter_mut().zip(s.lumped) {
            *o = 1.0 / w;
        }
    })?;
    p.scale_rows_columns(&w_inv)?;
    // declared before the solver, which references its matrices
    let aux;
    let mut ksp = super::collective(ctx, Ksp::saddle(a, [("u", &is_u), ("lm", &is_lm)], &p))?;
    super::collective(ctx, ksp.set_up())?;
    if super::collective(ctx, ksp.split_pc_type(0))?.as_deref() == Some("mg") {
        aux = ctx.agree((s.aux)())?;
        super::collective(ctx, ksp.two_level(Some(0), &aux.interp, &aux.op))?;
        // a block smoother's patches, when its options name one
        super::collective(ctx, ksp.patch_smoother(0, s.patches, |p| Box::new(super::patch::PatchSweep::new(p))))?;
    }
    // a fieldsplit on u (the default) splits it into FE and particles
    let is_fe = IndexSet::stride(u_first, n_fe, d)?;
    let mf_rows: Vec<Int> = s.band_fe_rows.iter().copied().chain(n_fe..n_u).map(|r| (u_first + r) as Int).collect();
    let is_mf = IndexSet::general(&mf_rows, d)?;
    is_fe.set_rigid_body_near_null_space(&coordinates(&s.u_coords[..n_fe / d], d)?)?;
    ksp.nest_splits(0, [("fe", &is_fe), ("mf", &is_mf)])?;
    let (rep, times) = super::run(&mut ksp, b, x, t0)?;
    let split_iterations = ksp.split_iterations()?;
    Ok((SaddleReport { outer: rep, split_iterations, gamma: s.gamma, matrix: if s.nest { "nest" } else { "aij" } }, times))
}
