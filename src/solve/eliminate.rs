//! The dual elimination (method.md §4; issue 11, item 2): the coupled
//! saddle point solved without its multipliers.
//!
//! With M diagonal (W: `coupling.transfer = "dual"` or `"interpolation"`)
//! the constraint M u_I − R u_II = 0 gives the FE dofs of Ξ's nodes as
//! u_Ξ = W⁻¹R u_II = π u_II. Let y be every u dof but those (the reduced
//! space, [`BlockLayout::reduced_starts`]) and T the map y ↦ (u, λ): the
//! identity on the dofs y keeps, π on Ξ's FE rows, zero on the λ rows.
//! Then B T = Mπ − R = 0, so
//!
//! ```text
//!   Tᵀ A T y = Tᵀ b,    A = [K B'; B 0] the assembled saddle point,
//! ```
//!
//! is the energy of the blended field on the constrained space, SPD
//! wherever the saddle point is regular (a y with yᵀTᵀATy = 0 has u_I = 0
//! with the Dirichlet conditions, so π u_II = 0 and K_II u_II = 0: a
//! u_II in R's and K_II's kernels, which the saddle point cannot have).
//! CG + BoomerAMG solves it; u = T y, and λ follows from Ξ's FE rows,
//! (K u)_s + (scale W_s) λ_s = b_s.
//!
//! T's rows are read from the assembled λ rows (−scale·R over the FE
//! entry scale·W_s), so π is exactly the constraint the saddle point
//! holds, and PETSc forms Tᵀ A T (MatPtAP).
use std::time::Instant;

use super::{collective, run, SolveTimes};
use crate::assembly::system::{coordinates, System};
use crate::layout::BlockLayout;
use crate::parallel::Ctx;
use crate::petsc::{Int, Ksp, Matrix, SolveReport, Vector};
use crate::Error;

/// The reduced system's figures (summed over the ranks), and how well the
/// recovered (u, λ) solves the whole saddle point.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct Reduced {
    pub rows: usize,
    /// The preconditioner's matrix (the operator is never formed).
    pub nnz: f64,
    /// ‖b − A x‖ / ‖b‖ for the recovered x = (T y, λ) and the saddle
    /// point A x = b as assembled.
    pub saddle_residual: f64,
}

/// Solves the saddle point `sys` by the elimination (collective); the
/// solution (u and λ) is left in `sys.x`. `band_fe_rows`: this rank's
/// local rows of the FE dofs of Ξ's nodes, sorted (the λ rows follow the
/// same order); `positions`: this rank's u rows' nodes (one per d rows).
pub fn solve(
    ctx: &Ctx,
    sys: &mut System,
    layout: &BlockLayout,
    band_fe_rows: &[usize],
    positions: &[[f64; 3]],
) -> Result<(SolveReport, SolveTimes, Reduced), Error> {
    let t0 = Instant::now();
    let (d, first) = (layout.dim, layout.first());
    let lm = layout.lm_rows();
    assert_eq!(band_fe_rows.len(), lm.len(), "one λ row per FE dof of Ξ's nodes");
    let starts = layout.reduced_starts();
    let own = starts[layout.rank]..starts[layout.rank + 1];
    // π's rows from the λ rows: (M's entry, particle columns in y, −entry/M)
    let b_lm = collective(ctx, sys.b.with_local(|s| s[lm.start - first..].to_vec()))?;
    // (one row at a time, no collective inside: the ranks' counts differ)
    let rows: Result<Vec<_>, _> =
        lm.clone()
            .enumerate()
            .map(|(k, g)| {
                let fe_col = (first + band_fe_rows[k]) as Int;
                sys.a.with_row(g, |cols, vals| {
                    let m = cols.iter().zip(vals).find(|(&c, _)| c == fe_col).map(|(_, &v)| v);
                    let (mut y, mut v) = (Vec::with_capacity(cols.len()), Vec::with_capacity(cols.len()));
                    for (&c, &a) in cols.iter().zip(vals).filter(|(&c, _)| c != fe_col) {
                        let at = positions[band_fe_rows[k] / d];
                        let col = layout.reduced_mf(&starts, c as usize);
                        y.push(col.unwrap_or_else(|| {
                            panic!("the λ row at {at:?} couples to an FE column other than its node's: M is not diagonal")
                        }) as Int);
                        v.push(a);
                    }
                    (m, y, v)
                })
            })
            .collect();
    let rows = collective(ctx, rows)?;
    let (mut pi, mut m_of) = (Vec::with_capacity(lm.len()), Vec::with_capacity(lm.len()));
    for (k, (m, y, v)) in rows.into_iter().enumerate() {
        // a Dirichlet condition would have taken the FE column out
        // (cut_held): `problem::settle_solver` refuses such a scene
        let m = m.unwrap_or_else(|| {
            panic!("the FE node of Ξ at {:?} is held: settle_solver lets no such scene through", positions[band_fe_rows[k] / d])
        });
        debug_assert_eq!(b_lm[k], 0.0, "a constraint row without a Dirichlet value has no right-hand side");
        m_of.push(m);
        pi.push((y, v.iter().map(|a| -a / m).collect::<Vec<f64>>()));
    }
    let (t, kept) = map(ctx, layout, band_fe_rows, &own, &pi)?;
    // the preconditioner's matrix: Tᵀ A T with π's small entries dropped
    // ([`truncated`]); the operator is the product of T, A and Tᵀ, never
    // formed
    let p_mat = {
        let pi_pre: Vec<(Vec<Int>, Vec<f64>)> = pi.iter().map(|(c, v)| truncated(c, v, DROP)).collect();
        drop(pi);
        let (t_pre, _) = map(ctx, layout, band_fe_rows, &own, &pi_pre)?;
        drop(pi_pre);
        let points: Vec<[f64; 3]> = kept.iter().step_by(d).map(|&r| positions[r / d]).collect();
        let formed = || -> Result<Matrix, crate::petsc::PetscError> {
            let mut m = sys.a.ptap(&t_pre, 2.0)?;
            m.set_block_size(d)?;
            m.set_rigid_body_near_null_space(&coordinates(&points, d)?)?;
            Ok(m)
        };
        collective(ctx, formed())?
    };
    let nnz = collective(ctx, p_mat.stats())?.nnz;
    // as hypre's own matrix, which PCHYPRE takes as it is (one copy, not
    // two: the large benchmark's peak 1.89 → 1.69 GiB per rank)
    let p_mat = collective(ctx, p_mat.into_hypre())?;
    let t_t = collective(ctx, t.transpose())?;
    // b_r = Tᵀ b; y from the initial guess (the Dirichlet values)
    let mut b_r = collective(ctx, Vector::mpi(own.len(), d))?;
    collective(ctx, t.mult_transpose(&sys.b, &mut b_r))?;
    let x0 = collective(ctx, sys.x.with_local(|s| kept.iter().map(|&r| s[r]).collect::<Vec<f64>>()))?;
    let mut y = collective(ctx, b_r.duplicate())?;
    collective(ctx, y.with_local_mut(|s| s.copy_from_slice(&x0)))?;
    let op = collective(ctx, Matrix::product(&[&t, &sys.a, &t_t]))?;
    let mut ksp = collective(ctx, Ksp::with_pre(&op.m, &p_mat))?;
    collective(ctx, ksp.set_up())?;
    let (report, times) = run(&mut ksp, &b_r, &mut y, t0)?;
    drop(ksp);
    drop(op);
    // u = T y (λ rows 0), then λ from Ξ's FE rows of b − A u
    let t1 = Instant::now();
    collective(ctx, t.mult(&y, &mut sys.x))?;
    let mut au = collective(ctx, sys.x.duplicate())?;
    collective(ctx, sys.a.mult(&sys.x, &mut au))?;
    let res = collective(
        ctx,
        au.with_local(|a| sys.b.with_local(|b| b.iter().zip(a).map(|(b, a)| b - a).collect::<Vec<f64>>())).and_then(|r| r),
    )?;
    collective(
        ctx,
        sys.x.with_local_mut(|x| {
            for (k, &r) in band_fe_rows.iter().enumerate() {
                x[lm.start - first + k] = res[r] / m_of[k];
            }
        }),
    )?;
    // the whole saddle point's residual at the recovered (u, λ)
    collective(ctx, sys.a.mult(&sys.x, &mut au))?;
    let local = collective(
        ctx,
        au.with_local(|a| sys.b.with_local(|b| b.iter().zip(a).map(|(b, a)| (b - a).powi(2)).sum::<f64>())).and_then(|r| r),
    )?;
    let b_norm = collective(ctx, sys.b.norm2())?;
    let saddle_residual = ctx.sum(local).sqrt() / b_norm.max(f64::MIN_POSITIVE);
    let times = SolveTimes { setup: times.setup, solve: times.solve + t1.elapsed().as_secs_f64() };
    Ok((report, times, Reduced { rows: starts[layout.ranks()], nnz, saddle_residual }))
}

/// π's entries below this fraction of the largest in their row are left
/// out of the preconditioner's matrix. Most of π's entries are small
/// (R_sa for a particle whose support just touches a cell around s), and
/// they make Tᵀ A T dense: at K = 4 (dual) 28.7 M nonzeros formed whole,
/// 10.1 M at 0.05, for 31 and 34 CG iterations; 0.1 takes 34 there but 49
/// against 38 on the large benchmark, 0.2 takes 115 (README "Large
/// coupled runs, twenty-seventh part").
pub const DROP: f64 = 0.05;

/// Row (`cols`, `vals`) of π with its entries below `drop` times its
/// largest left out and the rest scaled to the row's sum (1 where the
/// MLS shape functions sum to 1: rigid translations stay in T's range).
/// A row whose kept entries sum far from the whole is kept whole.
pub fn truncated(cols: &[Int], vals: &[f64], drop: f64) -> (Vec<Int>, Vec<f64>) {
    let big = vals.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let keep: Vec<usize> = (0..vals.len()).filter(|&j| vals[j].abs() >= drop * big).collect();
    let (whole, kept): (f64, f64) = (vals.iter().sum(), keep.iter().map(|&j| vals[j]).sum());
    let scale = whole / kept;
    if !(0.5..=2.0).contains(&scale) {
        return (cols.to_vec(), vals.to_vec());
    }
    (keep.iter().map(|&j| cols[j]).collect(), keep.iter().map(|&j| vals[j] * scale).collect())
}

/// T on this rank's block rows (columns: the reduced space, this rank's
/// `own`): the identity on the u rows y keeps, row k of `pi` on
/// `band_fe_rows[k]`, nothing on the λ rows; with the local rows y keeps.
fn map(
    ctx: &Ctx,
    layout: &BlockLayout,
    band_fe_rows: &[usize],
    own: &std::ops::Range<usize>,
    pi: &[(Vec<Int>, Vec<f64>)],
) -> Result<(Matrix, Vec<usize>), Error> {
    let (mut ptr, mut cols, mut vals) = (vec![0 as Int], Vec::new(), Vec::new());
    let mut kept = Vec::with_capacity(own.len());
    let mut band = band_fe_rows.iter().enumerate().peekable();
    for r in 0..layout.u_rows().len() {
        match band.peek() {
            Some(&(k, &b)) if b == r => {
                cols.extend_from_slice(&pi[k].0);
                vals.extend_from_slice(&pi[k].1);
                band.next();
            }
            _ => {
                cols.push((own.start + kept.len()) as Int);
                vals.push(1.0);
                kept.push(r);
            }
        }
        ptr.push(cols.len() as Int);
    }
    assert_eq!(kept.len(), own.len(), "the reduced rows are this rank's u rows less Ξ's FE rows");
    ptr.resize(layout.local_rows() + 1, cols.len() as Int);
    let t = collective(ctx, Matrix::aij_rect_in_place(own.clone(), layout.dim, ptr, cols, vals).and_then(|mut t| t.assemble().map(|_| t)))?;
    Ok((t, kept))
}

#[cfg(test)]
mod tests {
    use super::truncated;

    // Requirement: the preconditioner's π drops the small entries of a row
    // and keeps its sum (a rigid translation is still reproduced).
    #[test]
    fn truncation_drops_small_entries_and_keeps_the_row_sum() {
        let (cols, vals) = ([3, 5, 8, 9, 12], [0.6, 0.01, 0.45, -0.04, -0.02]);
        let (c, v) = truncated(&cols, &vals, 0.05);
        assert_eq!(c, vec![3, 8, 9]);
        let (sum, kept): (f64, f64) = (vals.iter().sum(), v.iter().sum());
        assert!((sum - kept).abs() < 1e-15, "{sum} against {kept}");
        assert!((v[0] / v[1] - 0.6 / 0.45).abs() < 1e-12, "the kept entries scaled alike");
        // nothing dropped at 0; a row whose kept part sums far from the
        // whole is kept whole
        assert_eq!(truncated(&cols, &vals, 0.0).1, vals.to_vec());
        let (c, v) = truncated(&[1, 2, 3], &[1.0, -0.9, 0.001], 0.95);
        assert_eq!((c, v), (vec![1, 2, 3], vec![1.0, -0.9, 0.001]));
    }
}
