//! Solving the FE system with PETSc KSP.
//!
//! Solver set-up is data: a preset gives the options below, the scene may add
//! `solver.petsc`, and options on the command line win over both (they are
//! inserted last). The preconditioner sees block size d and the rigid-body
//! near-null space (BoomerAMG nodal coarsening, GAMG's smoothed aggregation).
pub mod saddle;

use crate::petsc::{self, Ksp, Matrix, Options, SolveReport, Vector};
use crate::scene::{Preset, Solver};

#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error("the linear solve did not converge: {reason} after {iterations} iterations (residual {residual:e}, {ksp}/{pc}); try solver.preset = \"direct\", a larger solver.max_it, or check the boundary conditions")]
    Diverged { reason: String, iterations: usize, residual: f64, ksp: String, pc: String },
    #[error(transparent)]
    Petsc(#[from] petsc::PetscError),
}

/// PETSc options of a preset.
pub fn preset_options(p: Preset) -> &'static str {
    match p {
        // BoomerAMG for vector problems: nodal (block) coarsening on the
        // d×d blocks; `-pc_hypre_boomeramg_vec_interp_variant 2` would add the
        // rigid-body interpolation (slower here, see README).
        Preset::Amg => "-ksp_type cg -pc_type hypre -pc_hypre_type boomeramg -pc_hypre_boomeramg_nodal_coarsen 6 -pc_hypre_boomeramg_strong_threshold 0.5 -pc_hypre_boomeramg_coarsen_type HMIS -pc_hypre_boomeramg_interp_type ext+i -pc_hypre_boomeramg_P_max 4 -pc_hypre_boomeramg_agg_nl 1",
        Preset::Gamg => "-ksp_type cg -pc_type gamg -pc_gamg_type agg -pc_gamg_agg_nsmooths 1 -mg_levels_ksp_type chebyshev -mg_levels_pc_type jacobi",
        // ICNTL(14): 100 % more workspace than MUMPS estimates; saddle points
        // with a stiffness contrast delay many pivots (INFOG(1) = -9 at 20 %)
        Preset::Direct => "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type mumps -mat_mumps_icntl_14 100",
        // saddle.rs: splits u and lm, the Schur preconditioner is the matrix
        // P (applied by PCMAT); u is split again: FE by one BoomerAMG V-cycle,
        // the (small, AMG-hostile) meshfree block by MUMPS Cholesky
        Preset::Schur => "-ksp_type fgmres -ksp_gmres_restart 300 -pc_type fieldsplit -pc_fieldsplit_type schur -pc_fieldsplit_schur_fact_type full -fieldsplit_u_ksp_type preonly -fieldsplit_u_pc_type fieldsplit -fieldsplit_u_pc_fieldsplit_type symmetric_multiplicative -fieldsplit_u_fieldsplit_fe_ksp_type preonly -fieldsplit_u_fieldsplit_fe_pc_type hypre -fieldsplit_u_fieldsplit_fe_pc_hypre_type boomeramg -fieldsplit_u_fieldsplit_fe_pc_hypre_boomeramg_nodal_coarsen 6 -fieldsplit_u_fieldsplit_fe_pc_hypre_boomeramg_strong_threshold 0.5 -fieldsplit_u_fieldsplit_fe_pc_hypre_boomeramg_coarsen_type HMIS -fieldsplit_u_fieldsplit_fe_pc_hypre_boomeramg_interp_type ext+i -fieldsplit_u_fieldsplit_fe_pc_hypre_boomeramg_P_max 4 -fieldsplit_u_fieldsplit_fe_pc_hypre_boomeramg_agg_nl 1 -fieldsplit_u_fieldsplit_mf_ksp_type preonly -fieldsplit_u_fieldsplit_mf_pc_type cholesky -fieldsplit_u_fieldsplit_mf_pc_factor_mat_solver_type mumps -fieldsplit_u_fieldsplit_mf_mat_mumps_icntl_14 100 -fieldsplit_lm_ksp_type preonly -fieldsplit_lm_pc_type mat",
    }
}

/// Puts the scene's solver options into an emptied PETSc database, then the
/// command line's again so that they win.
pub fn configure(s: &Solver, command_line: &[String]) -> Result<(), petsc::PetscError> {
    Options::clear()?;
    Options::insert(preset_options(s.preset))?;
    Options::insert(&format!("-ksp_rtol {:e} -ksp_max_it {}", s.rtol, s.max_it))?;
    Options::insert(&s.petsc)?;
    Options::insert(&command_line.join(" "))
}

/// Timings of the two solve phases, in seconds.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveTimes {
    pub setup: f64,
    pub solve: f64,
}

/// Solves A x = b from the initial x. A diverged solve is an error.
pub fn solve(a: &Matrix, b: &Vector, x: &mut Vector) -> Result<(SolveReport, SolveTimes), SolveError> {
    let t0 = std::time::Instant::now();
    let mut ksp = Ksp::new(a)?;
    ksp.set_up()?;
    run(&mut ksp, b, x, t0)
}

/// Solves with a set-up KSP; the set-up time runs from `t0`. A diverged
/// solve is an error.
pub(crate) fn run(ksp: &mut Ksp, b: &Vector, x: &mut Vector, t0: std::time::Instant) -> Result<(SolveReport, SolveTimes), SolveError> {
    let setup = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let rep = ksp.solve(b, x)?;
    let solve = t1.elapsed().as_secs_f64();
    if !rep.converged {
        return Err(SolveError::Diverged {
            reason: rep.reason.clone(),
            iterations: rep.iterations,
            residual: rep.residual,
            ksp: rep.ksp_type.clone(),
            pc: rep.pc_type.clone(),
        });
    }
    Ok((rep, SolveTimes { setup, solve }))
}
