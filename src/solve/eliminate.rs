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
//! holds. CG applies Tᵀ A T as the product of T, A and Tᵀ, never formed
//! (dense across Ξ: π couples a node to every particle whose support
//! touches a cell around it); BoomerAMG is built on Tᵀ A T formed with
//! π's small entries dropped ([`truncated`], [`DROP`]).
use std::time::Instant;

use super::{collective, run, SolveTimes};
use crate::assembly::system::System;
use crate::layout::BlockLayout;
use crate::parallel::Ctx;
use crate::petsc::{Int, Ksp, Matrix, SolveReport, Vector};
use crate::Error;

/// The reduced system's figures (summed over the ranks), and how well the
/// recovered (u, λ) solves the whole saddle point.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct Reduced {
    pub rows: usize,
    /// The preconditioner's matrix's nonzeros (the operator Tᵀ A T is
    /// never formed).
    pub pre_nnz: f64,
    /// ‖b − A x‖ / ‖b‖ for the recovered x = (T y, λ) and the saddle
    /// point A x = b as assembled.
    pub saddle_residual: f64,
}

/// A row of π: the particles' reduced columns (sorted) and the values.
type SparseRow = (Vec<Int>, Vec<f64>);

/// Solves the saddle point `sys` by the elimination (collective); the
/// solution (u and λ) is left in `sys.x`. `band_fe_rows`: this rank's
/// local rows of the FE dofs of Ξ's nodes, sorted (the λ rows follow the
/// same order).
pub fn solve(
    ctx: &Ctx,
    sys: &mut System,
    layout: &BlockLayout,
    band_fe_rows: &[usize],
) -> Result<(SolveReport, SolveTimes, Reduced), Error> {
    let t0 = Instant::now();
    let d = layout.dim;
    assert_eq!(band_fe_rows.len(), layout.lm_rows().len(), "one λ row per FE dof of Ξ's nodes");
    let starts = layout.reduced_starts();
    let own = starts[layout.rank]..starts[layout.rank + 1];
    let (pi, m_of) = pi_rows(ctx, &sys.a, layout, &starts, band_fe_rows)?;
    let (t, kept) = map(ctx, layout, band_fe_rows, &own, &pi)?;
    // hypre's own matrix, which PCHYPRE takes as it is
    let p_mat = preconditioner(ctx, &sys.a, layout, band_fe_rows, &own, pi)?;
    let pre_nnz = ctx.sum(collective(ctx, p_mat.local_nnz_by_rows())? as f64);
    let t_t = collective(ctx, t.transpose())?;
    // b_r = Tᵀ b; y from the initial guess (the Dirichlet values)
    let mut b_r = collective(ctx, Vector::mpi(own.len(), d))?;
    collective(ctx, t.mult_transpose(&sys.b, &mut b_r))?;
    let x0 = collective(ctx, sys.x.with_local(|s| kept.iter().map(|&r| s[r]).collect::<Vec<f64>>()))?;
    let mut y = collective(ctx, b_r.duplicate())?;
    collective(ctx, y.with_local_mut(|s| s.copy_from_slice(&x0)))?;
    let op = collective(ctx, Matrix::product(&[&t, &sys.a, &t_t]))?;
    let mut ksp = collective(ctx, Ksp::with_pre(op.matrix(), &p_mat))?;
    collective(ctx, ksp.set_up())?;
    let (report, times) = run(&mut ksp, &b_r, &mut y, t0)?;
    drop(ksp);
    drop(op);
    let t1 = Instant::now();
    let saddle_residual = recover(ctx, sys, layout, &t, &y, band_fe_rows, &m_of)?;
    let times = SolveTimes { setup: times.setup, solve: times.solve + t1.elapsed().as_secs_f64() };
    Ok((report, times, Reduced { rows: starts[layout.ranks()], pre_nnz, saddle_residual }))
}

/// π's rows on this rank's FE dofs of Ξ, read from its λ rows (−scale·R
/// over the FE entry scale·W_s, on the particles' reduced columns), and
/// those FE entries. One row at a time, no collective inside: the ranks'
/// counts differ.
fn pi_rows(
    ctx: &Ctx,
    a: &Matrix,
    layout: &BlockLayout,
    starts: &[usize],
    band_fe_rows: &[usize],
) -> Result<(Vec<SparseRow>, Vec<f64>), Error> {
    let first = layout.first();
    let rows: Result<Vec<_>, _> = layout
        .lm_rows()
        .enumerate()
        .map(|(k, g)| {
            let fe_col = (first + band_fe_rows[k]) as Int;
            a.with_row(g, |cols, vals| {
                let m = cols.iter().zip(vals).find(|(&c, _)| c == fe_col).map(|(_, &v)| v);
                // a Dirichlet condition would have taken the FE column out
                // (cut_held): `problem::settle_solver` refuses such a scene
                let m = m.unwrap_or_else(|| panic!("the FE row {fe_col} of Ξ is held: settle_solver lets no such scene through"));
                let (mut y, mut v) = (Vec::with_capacity(cols.len()), Vec::with_capacity(cols.len()));
                for (&c, &e) in cols.iter().zip(vals).filter(|(&c, _)| c != fe_col) {
                    let col = layout.reduced_mf(starts, c as usize);
                    y.push(col.unwrap_or_else(|| panic!("the λ row {g} couples to an FE column other than {fe_col}: M is not diagonal"))
                        as Int);
                    v.push(-e / m);
                }
                ((y, v), m)
            })
        })
        .collect();
    Ok(collective(ctx, rows)?.into_iter().unzip())
}

/// The preconditioner's matrix: Tᵀ A T with π's entries below [`DROP`]
/// dropped ([`truncated`]), by hypre's product, as hypre's own matrix
/// (MATHYPRE), block size d.
fn preconditioner(
    ctx: &Ctx,
    a: &Matrix,
    layout: &BlockLayout,
    band_fe_rows: &[usize],
    own: &std::ops::Range<usize>,
    pi: Vec<SparseRow>,
) -> Result<Matrix, Error> {
    let pi_pre: Vec<SparseRow> = pi.iter().map(|(c, v)| truncated(c, v, DROP)).collect();
    drop(pi);
    let (t_pre, _) = map(ctx, layout, band_fe_rows, own, &pi_pre)?;
    drop(pi_pre);
    // T as hypre's matrix, so that hypre's product stays hypre's
    // (`-matptap_hypre_outtype hypre`, the preset's): formed as AIJ and
    // converted, Tᵀ A T was held twice at once, the run's peak (the large
    // benchmark: 1.66 → 1.46 GiB per rank)
    let t_pre = collective(ctx, t_pre.into_hypre())?;
    let m = collective(ctx, a.ptap(&t_pre, 2.0))?;
    drop(t_pre);
    let mut m = collective(ctx, m.into_hypre())?;
    collective(ctx, m.set_block_size(layout.dim))?;
    Ok(m)
}

/// u = T y (λ's rows 0), then λ from Ξ's FE rows of b − A u: (K u)_s +
/// scale·W_s λ_s = b_s, `m_of` the scale·W_s; the whole saddle point's
/// residual ‖b − A x‖/‖b‖ at the recovered x.
fn recover(
    ctx: &Ctx,
    sys: &mut System,
    layout: &BlockLayout,
    t: &Matrix,
    y: &Vector,
    band_fe_rows: &[usize],
    m_of: &[f64],
) -> Result<f64, Error> {
    let lm0 = layout.lm_rows().start - layout.first();
    collective(ctx, t.mult(y, &mut sys.x))?;
    let mut au = collective(ctx, sys.x.duplicate())?;
    let residual = |au: &Vector, b: &Vector| {
        au.with_local(|a| b.with_local(|b| b.iter().zip(a).map(|(b, a)| b - a).collect::<Vec<f64>>())).and_then(|r| r)
    };
    collective(ctx, sys.a.mult(&sys.x, &mut au))?;
    let res = collective(ctx, residual(&au, &sys.b))?;
    collective(
        ctx,
        sys.x.with_local_mut(|x| {
            for (k, &r) in band_fe_rows.iter().enumerate() {
                x[lm0 + k] = res[r] / m_of[k];
            }
        }),
    )?;
    collective(ctx, sys.a.mult(&sys.x, &mut au))?;
    let local: f64 = collective(ctx, residual(&au, &sys.b))?.iter().map(|r| r * r).sum();
    let b_norm = collective(ctx, sys.b.norm2())?;
    Ok(ctx.sum(local).sqrt() / b_norm.max(f64::MIN_POSITIVE))
}

/// π's entries below this fraction of the largest in their row are left
/// out of the preconditioner's matrix. Most of π's entries are small
/// (R_sa for a particle whose support just touches a cell around s), and
/// they make Tᵀ A T dense: at K = 4 (dual) 28.7 M nonzeros formed whole,
/// 10.1 M at 0.05, for 31 and 34 CG iterations; 0.1 takes 34 there but 49
/// against 38 on the large benchmark, 0.2 takes 115; 0.02 takes 36 on the
/// large benchmark in the same time, at 78.4 M nonzeros against 68.4 M
/// and 7 % more peak (README "Large coupled runs, twenty-seventh part").
pub const DROP: f64 = 0.05;

/// Row (`cols`, `vals`) of π with its entries below `drop` times its
/// largest left out and the rest scaled to the row's sum (1 where the
/// MLS shape functions sum to 1: rigid translations stay in T's range).
/// A row whose kept entries sum far from the whole is kept whole.
pub fn truncated(cols: &[Int], vals: &[f64], drop: f64) -> SparseRow {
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
    pi: &[SparseRow],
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
    let mut t = collective(ctx, Matrix::aij_rect_in_place(own.clone(), layout.dim, ptr, cols, vals))?;
    collective(ctx, t.assemble())?;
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
