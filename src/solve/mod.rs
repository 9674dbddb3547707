//! Solving the FE system with PETSc KSP.
//!
//! Solver set-up is data: a preset gives the options below, the scene may add
//! `solver.petsc`, and options on the command line win over both (they are
//! inserted last). The preconditioner sees block size d and the rigid-body
//! near-null space (BoomerAMG nodal coarsening, GAMG's smoothed aggregation).
pub mod aux;
pub mod eliminate;
pub mod patch;
pub mod saddle;

use crate::assembly::system::System;
use crate::layout::BlockLayout;
use crate::parallel::Ctx;
use crate::petsc::{self, Ksp, Matrix, Options, SolveReport, Vector};
use crate::problem::{Parts, Problem};
use crate::scene::{Preset, Scene, Solver};
use crate::Error;

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum SolveError {
    #[error("the linear solve did not converge: {reason} after {iterations} iterations (residual {residual:e}, {ksp}/{pc}); try solver.preset = \"direct\", a larger solver.max_it, or check the boundary conditions")]
    Diverged { reason: String, iterations: usize, residual: f64, ksp: String, pc: String },
    /// The elimination (solver.preset = "eliminate") cannot hold where Ξ's
    /// FE nodes hold a Dirichlet condition.
    #[error("solver.preset = \"eliminate\": the FE node of Ξ at {at:?} holds a Dirichlet condition (component {comp}), so u_I = π u_II cannot hold there; take solver.preset = \"schur_aux\", \"schur_patch\" or \"direct\", or keep the meshfree region and its band off the Dirichlet boundary")]
    HeldOnOverlap { at: [f64; 3], comp: u8 },
    #[error(transparent)]
    Petsc(#[from] petsc::PetscError),
}

/// The BoomerAMG options of every preset that uses it, for the options
/// prefix `$p` ("" or a split's "fieldsplit_…_"): nodal (block) coarsening
/// on the d×d blocks, HMIS, ext+i interpolation, one aggressive level.
macro_rules! boomeramg {
    ($p:literal) => {
        concat!(
            "-",
            $p,
            "pc_type hypre -",
            $p,
            "pc_hypre_type boomeramg -",
            $p,
            "pc_hypre_boomeramg_nodal_coarsen 6 -",
            $p,
            "pc_hypre_boomeramg_strong_threshold 0.5 -",
            $p,
            "pc_hypre_boomeramg_coarsen_type HMIS -",
            $p,
            "pc_hypre_boomeramg_interp_type ext+i -",
            $p,
            "pc_hypre_boomeramg_P_max 4 -",
            $p,
            "pc_hypre_boomeramg_agg_nl 1"
        )
    };
}

/// The auxiliary space's BoomerAMG interpolates the rigid-body modes that
/// A_aux carries as its near-null space, which it does only where the
/// Dirichlet conditions leave the body free and springs hold it
/// ([`aux::build`]); without those vectors the option changes nothing
/// (the same residuals, bit for bit). On soft springs (k = 50 per unit
/// area on one face, E = 1000; README "Large coupled runs, eighteenth
/// part") it takes `coupled_mms_3d` on 24³ cells from 407 to 90 outer
/// iterations (`"schur_aux"`), and `crack_block_3d` from 218 to 86
/// (`"schur_patch"`).
/// Held by Dirichlet conditions, the modes cost set-up time and save no
/// iteration (K = 4: 57 and 57), so they are not attached there.
macro_rules! aux_rigid_modes {
    () => {
        " -fieldsplit_u_mg_coarse_pc_hypre_boomeramg_vec_interp_variant 1"
    };
}

/// The Schur fieldsplit on (u, λ) with the factorisation `$fact` (full or
/// upper), P as λ's preconditioner (PCMAT), and u's preconditioner `$u`
/// (options of the prefix fieldsplit_u_). Every split is `preonly`, so the
/// preconditioner is one fixed linear operator and right-preconditioned
/// GMRES takes the iterations FGMRES would, keeping one basis vector per
/// iteration instead of two (FGMRES also keeps the preconditioned ones).
/// Options that put a Krylov solver inside a split make the
/// preconditioner vary: `configure` then makes the outer solver FGMRES
/// (configs/solvers/schur_inner_gmres.opts).
macro_rules! schur {
    ($fact:literal, $u:expr) => {
        concat!(
            "-ksp_type gmres -ksp_pc_side right -ksp_gmres_restart 300 -pc_type fieldsplit -pc_fieldsplit_type schur -pc_fieldsplit_schur_fact_type ",
            $fact,
            " -fieldsplit_u_ksp_type preonly ",
            $u,
            " -fieldsplit_lm_ksp_type preonly -fieldsplit_lm_pc_type mat"
        )
    };
}

/// PETSc options of a preset.
pub fn preset_options(p: Preset) -> &'static str {
    match p {
        // BoomerAMG for vector problems: nodal (block) coarsening on the
        // d×d blocks; `-pc_hypre_boomeramg_vec_interp_variant 2` would add the
        // rigid-body interpolation (slower here, see README).
        Preset::Amg => concat!("-ksp_type cg ", boomeramg!("")),
        Preset::Gamg => "-ksp_type cg -pc_type gamg -pc_gamg_type agg -pc_gamg_agg_nsmooths 1 -mg_levels_ksp_type chebyshev -mg_levels_pc_type jacobi",
        // ICNTL(14): 100 % more workspace than MUMPS estimates; saddle points
        // with a stiffness contrast delay many pivots (INFOG(1) = -9 at 20 %)
        Preset::Direct => "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type mumps -mat_mumps_icntl_14 100",
        // saddle.rs: splits u and lm, the Schur preconditioner is the matrix
        // P (applied by PCMAT); u is split again: FE by one BoomerAMG V-cycle,
        // the (small, AMG-hostile) meshfree block by MUMPS Cholesky
        Preset::Schur => schur!("full", concat!(
            "-fieldsplit_u_pc_type fieldsplit -fieldsplit_u_pc_fieldsplit_type symmetric_multiplicative -fieldsplit_u_fieldsplit_fe_ksp_type preonly ",
            boomeramg!("fieldsplit_u_fieldsplit_fe_"),
            " -fieldsplit_u_fieldsplit_mf_ksp_type preonly -fieldsplit_u_fieldsplit_mf_pc_type cholesky -fieldsplit_u_fieldsplit_mf_pc_factor_mat_solver_type mumps -fieldsplit_u_fieldsplit_mf_mat_mumps_icntl_14 100"
        )),
        // the same Schur fieldsplit, u (FE, particles and the augmented
        // Ξ coupling) by one nodal BoomerAMG V-cycle: no factorisation
        Preset::SchurAmg => schur!("upper", boomeramg!("fieldsplit_u_")),
        // the same, u by two levels (aux.rs): one symmetric SOR sweep on
        // A_γ before and after P1 on the full mesh, by one V-cycle
        Preset::SchurAux => schur!("upper", concat!(
            "-fieldsplit_u_pc_type mg -fieldsplit_u_pc_mg_levels 2 -fieldsplit_u_pc_mg_galerkin none -fieldsplit_u_mg_levels_ksp_type richardson -fieldsplit_u_mg_levels_ksp_max_it 1 -fieldsplit_u_mg_levels_pc_type sor -fieldsplit_u_mg_coarse_ksp_type preonly ",
            boomeramg!("fieldsplit_u_mg_coarse_"),
            aux_rigid_modes!()
        )),
        // the same, with the smoother SOR, then the patches (femfree's
        // sweep, patch.rs: one after the other within a rank, a dense
        // factor each), before and after the coarse level; the composite's
        // two PCs are femfree's (Ksp::patch_smoother), so the options name
        // none. Multiplicative, not symmetric multiplicative (SOR, patches,
        // SOR): the outer GMRES needs no symmetric smoother, and one SOR
        // sweep and one residual fewer per smoothing cost 3–20 % more outer
        // iterations but 5–25 % less solve time in the cases measured (a
        // graded cloud, which femfree keeps on MUMPS, 41 % more and slower;
        // README "Large coupled runs, nineteenth part")
        Preset::SchurPatch => schur!("upper", concat!(
            "-fieldsplit_u_pc_type mg -fieldsplit_u_pc_mg_levels 2 -fieldsplit_u_pc_mg_galerkin none -fieldsplit_u_mg_levels_ksp_type richardson -fieldsplit_u_mg_levels_ksp_max_it 1 ",
            "-fieldsplit_u_mg_levels_pc_type composite -fieldsplit_u_mg_levels_pc_composite_type multiplicative ",
            "-fieldsplit_u_mg_coarse_ksp_type preonly ",
            boomeramg!("fieldsplit_u_mg_coarse_"),
            aux_rigid_modes!()
        )),
        // an all-meshfree K_II by the two levels of "schur_aux" (aux.rs,
        // build_meshfree): one symmetric SOR sweep around P1 on the
        // background cells by one V-cycle. (The patch smoother of
        // "schur_patch", a patch per background node, takes 2.3–3 times
        // fewer iterations but 1.4–1.9 times the time: README, twentieth
        // part.)
        Preset::Aux => concat!(
            "-ksp_type gmres -ksp_pc_side right -ksp_gmres_restart 100 -pc_type mg -pc_mg_levels 2 -pc_mg_galerkin none -mg_levels_ksp_type richardson -mg_levels_ksp_max_it 1 ",
            "-mg_levels_pc_type sor -mg_coarse_ksp_type preonly ",
            boomeramg!("mg_coarse_"),
            " -mg_coarse_pc_hypre_boomeramg_vec_interp_variant 1"
        ),
        // the reduced SPD system of the dual elimination (eliminate.rs):
        // FE nodes and particles, one BoomerAMG hierarchy, as "amg"; its
        // preconditioner's matrix by hypre's product (K = 4: set-up 0.65 s
        // and a peak of 293 MiB per rank, against 2.95 s and 431 MiB by
        // PETSc's scalable PtAP)
        Preset::Eliminate => concat!("-ksp_type cg -matptap_hypre_outtype hypre ", boomeramg!("")),
    }
}

/// The outer GMRES restart of the factorisation-free Schur presets in 3D,
/// the presets of large runs: the basis, one vector per iteration, was the
/// last large item of the large run's solve (93 outer iterations, 0.47 GB
/// per rank at 1.28 M dofs), and restarts cost few iterations at that size
/// (94 against 93 at 1.28 M dofs, 57 against 56 at 135 k; 70 against 64 at
/// 19 k). In 2D they cost more (106 against 89 at k = 8), the vectors are
/// small, and "schur" (MUMPS inside) does not run large: the presets' 300
/// stays there.
pub const RESTART_3D: usize = 30;

/// Puts the scene's solver options into an emptied PETSc database, then the
/// command line's again so that they win. `dim` picks the outer restart of
/// the factorisation-free Schur presets ([`RESTART_3D`]; the elimination's
/// CG has none).
pub fn configure(s: &Solver, dim: usize, command_line: &[String]) -> Result<(), petsc::PetscError> {
    Options::clear()?;
    Options::insert(preset_options(s.preset))?;
    if s.preset.is_schur() && s.preset.is_factorisation_free() && dim == 3 {
        Options::insert(&format!("-ksp_gmres_restart {RESTART_3D}"))?;
    }
    Options::insert(&format!("-ksp_rtol {:e} -ksp_max_it {}", s.rtol, s.max_it))?;
    Options::insert(&s.petsc)?;
    Options::insert(&command_line.join(" "))?;
    // a Krylov solver inside a split makes the preconditioner vary from one
    // application to the next, which right-preconditioned GMRES cannot take
    if needs_flexible(&Options::all()?) {
        Options::insert("-ksp_type fgmres")?;
    }
    Ok(())
}

/// Whether the options (as [`Options::all`] prints them) ask for GMRES
/// outside and for a Krylov solver, not `preonly`, inside some split
/// (`-fieldsplit_u_ksp_type gmres`): the outer solver must then be FGMRES.
fn needs_flexible(options: &str) -> bool {
    let words: Vec<&str> = options.split_whitespace().collect();
    let outer = words.windows(2).rev().find(|w| w[0] == "-ksp_type").map(|w| w[1]);
    // a smoother's fixed number of Richardson or Chebyshev steps is linear
    let fixed = ["preonly", "richardson", "chebyshev"];
    // (a split's, or a multigrid level's: "aux")
    let nested = |o: &str| o.starts_with("-fieldsplit_") || o.starts_with("-mg_");
    let inner = words.windows(2).any(|w| nested(w[0]) && w[0].ends_with("_ksp_type") && !fixed.contains(&w[1]));
    outer == Some("gmres") && inner
}

/// Timings of the two solve phases, in seconds.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveTimes {
    pub setup: f64,
    pub solve: f64,
}

/// Solves A x = b from the initial x. A diverged solve is an error.
pub fn solve(ctx: &Ctx, a: &Matrix, b: &Vector, x: &mut Vector) -> Result<(SolveReport, SolveTimes), Error> {
    let t0 = std::time::Instant::now();
    let mut ksp = collective(ctx, Ksp::new(a))?;
    collective(ctx, ksp.set_up())?;
    Ok(run(&mut ksp, b, x, t0)?)
}

/// Solves A x_k = b_k on the kept rows of b and x (this rank's local rows
/// `kept`, which A alone holds) and writes x_k back into x; the other rows
/// of x keep their Dirichlet values.
fn solve_kept(ctx: &Ctx, a: &Matrix, b: &Vector, x: &mut Vector, kept: &[usize], d: usize) -> Result<(SolveReport, SolveTimes), Error> {
    let sub = |v: &Vector| -> Result<Vector, petsc::PetscError> {
        let mut k = Vector::mpi(kept.len(), d)?;
        let vals = v.with_local(|s| kept.iter().map(|&r| s[r]).collect::<Vec<f64>>())?;
        k.with_local_mut(|s| s.copy_from_slice(&vals))?;
        Ok(k)
    };
    let (bk, mut xk) = (collective(ctx, sub(b))?, collective(ctx, sub(x))?);
    let out = solve(ctx, a, &bk, &mut xk)?;
    let vals = xk.with_local(|s| s.to_vec()).map_err(SolveError::from)?;
    x.with_local_mut(|s| kept.iter().zip(&vals).for_each(|(&r, &v)| s[r] = v)).map_err(SolveError::from)?;
    Ok(out)
}

/// A PETSc error of the solver's set-up (a bad option, an unknown type):
/// every rank raises it, so every rank agrees on it and rank 0 reports it
/// once, with no abort.
pub(crate) fn collective<T>(ctx: &Ctx, r: Result<T, petsc::PetscError>) -> Result<T, Error> {
    ctx.agree(r.map_err(|e| Error::from(SolveError::from(e))))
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

/// What the solve stage did.
pub struct Solution {
    /// The outer solve (GMRES for the saddle point, else the one KSP).
    pub report: SolveReport,
    pub times: SolveTimes,
    /// The fieldsplit/Schur solve of a coupled problem (preset "schur").
    pub saddle: Option<saddle::SaddleReport>,
    /// The reduced system of the dual elimination (preset "eliminate").
    pub reduced: Option<eliminate::Reduced>,
}

impl Solution {
    /// One line for the progress output.
    pub fn describe(&self) -> String {
        let r = &self.report;
        let line = match &self.saddle {
            Some(s) => format!(
                "{} iterations of {}/{} ({} inner: {:?}), {} (residual {:.2e})",
                r.iterations, r.ksp_type, r.pc_type, s.matrix, s.split_iterations, r.reason, r.residual
            ),
            None => format!("{} iterations of {}/{}, {} (residual {:.2e})", r.iterations, r.ksp_type, r.pc_type, r.reason, r.residual),
        };
        match &self.reduced {
            Some(e) => format!(
                "{line}; the constraint eliminated: {} rows, {:.0} nonzeros in the preconditioner's matrix, saddle point's residual {:.2e}",
                e.rows, e.pre_nnz, e.saddle_residual
            ),
            None => line,
        }
    }
}

/// The solve stage (collective): the scene's solver options, then the
/// fieldsplit/Schur solve of a coupled problem or one KSP. The solution is
/// left in `sys.x`.
pub fn solve_problem(
    ctx: &Ctx,
    scene: &Scene,
    command_line: &[String],
    problem: &Problem,
    parts: &Parts,
    layout: &BlockLayout,
    sys: &mut System,
) -> Result<Solution, Error> {
    collective(ctx, configure(&scene.solver, layout.dim, command_line))?;
    match (problem, &sys.glue) {
        (Problem::Coupled(c), Some(g)) if scene.solver.preset.is_schur() => {
            let band_fe_rows = band_fe_rows(c, parts, layout);
            let spec = saddle::Saddle {
                layout,
                band_fe_rows,
                u_coords: g.u_coords.as_deref().expect("kept by the assembly for the schur presets"),
                lumped: &g.lumped,
                stiffness: &g.stiffness,
                a_xi: g.a_xi.clone().expect("assembled for the schur preset"),
                // γ = augment · E/h² in the unscaled system
                gamma: scene.solver.augment,
                nest: scene.solver.nest,
                aux: Box::new(|| aux::build(ctx, scene, c, parts, layout)),
                patches: Box::new(|| aux::patches(c, parts, layout)),
            };
            let (rep, times) = saddle::solve(ctx, &sys.a, &sys.b, &mut sys.x, spec)?;
            Ok(Solution { report: rep.outer.clone(), times, saddle: Some(rep), reduced: None })
        }
        (Problem::Coupled(c), Some(_)) if scene.solver.preset == Preset::Eliminate => {
            let rows = band_fe_rows(c, parts, layout);
            let (report, times, reduced) = eliminate::solve(ctx, sys, layout, &rows)?;
            Ok(Solution { report, times, saddle: None, reduced: Some(reduced) })
        }
        (Problem::Mf(mf), _) if scene.solver.preset == Preset::Aux => {
            let part = parts.mf.as_ref().expect("MF");
            let t0 = std::time::Instant::now();
            // declared before the solver, which references its matrices;
            // built only when the options leave the PC a multigrid (one
            // named on the command line wins)
            let aux;
            let mut ksp = collective(ctx, Ksp::new(&sys.a))?;
            if collective(ctx, ksp.own_pc_type())? == "mg" {
                aux = ctx.agree(aux::build_meshfree(ctx, scene, mf, part, layout))?;
                collective(ctx, ksp.two_level(None, &aux.interp, &aux.op))?;
            }
            collective(ctx, ksp.set_up())?;
            let (report, times) = run(&mut ksp, &sys.b, &mut sys.x, t0)?;
            Ok(Solution { report, times, saddle: None, reduced: None })
        }
        _ => {
            let (report, times) = match &sys.kept {
                None => solve(ctx, &sys.a, &sys.b, &mut sys.x)?,
                Some(kept) => solve_kept(ctx, &sys.a, &sys.b, &mut sys.x, kept, layout.dim)?,
            };
            Ok(Solution { report, times, saddle: None, reduced: None })
        }
    }
}

/// This rank's local rows of the FE dofs of Ξ's nodes, sorted (the order
/// of its λ rows, which follow their FE node's new id).
fn band_fe_rows(c: &crate::problem::Coupled, parts: &Parts, layout: &BlockLayout) -> Vec<usize> {
    let d = layout.dim;
    let part = parts.fe.as_ref().expect("FE");
    let own = part.owned_nodes(layout.rank);
    let mut rows: Vec<usize> = c
        .glue
        .ov
        .nodes
        .iter()
        .filter_map(|&v| {
            let p = part.new_of_old[v as usize] as usize;
            own.contains(&p).then(|| (p - own.start) * d)
        })
        .flat_map(|r0| r0..r0 + d)
        .collect();
    rows.sort_unstable();
    rows
}

#[cfg(test)]
mod tests {
    use super::needs_flexible;

    #[test]
    fn a_krylov_solver_inside_a_split_needs_a_flexible_outer_one() {
        let schur = "-ksp_type gmres -ksp_pc_side right -pc_type fieldsplit -fieldsplit_u_ksp_type preonly -fieldsplit_lm_ksp_type preonly";
        assert!(!needs_flexible(schur));
        assert!(needs_flexible(&format!("{schur} -fieldsplit_u_ksp_type gmres -fieldsplit_u_ksp_rtol 1e-2")));
        assert!(needs_flexible(&format!("{schur} -fieldsplit_u_fieldsplit_mf_ksp_type cg")));
        // a multigrid's smoothers take a fixed number of steps
        assert!(!needs_flexible(&format!("{schur} -fieldsplit_u_pc_type mg -fieldsplit_u_mg_levels_ksp_type richardson")));
        assert!(!needs_flexible(&format!("{schur} -fieldsplit_u_mg_levels_ksp_type chebyshev")));
        // already flexible, or no split at all
        assert!(!needs_flexible(&format!("{schur} -fieldsplit_u_ksp_type gmres -ksp_type fgmres")));
        assert!(!needs_flexible("-ksp_type cg -pc_type hypre -fieldsplit_u_ksp_type gmres"));
        // "aux": a multigrid's coarse solver by a Krylov method varies too
        let aux = "-ksp_type gmres -pc_type mg -mg_levels_ksp_type richardson -mg_coarse_ksp_type preonly";
        assert!(!needs_flexible(aux));
        assert!(needs_flexible(&format!("{aux} -mg_coarse_ksp_type cg")));
    }
}
