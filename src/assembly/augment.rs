//! The coupled system as the blocks of its augmented saddle point, for the
//! iterative Schur solvers (solve::saddle):
//!
//! ```text
//!   [ A_γ  Bᵀ ] [u]   [f + γ Bᵀ W⁻¹ g]      A_γ = A + γ Bᵀ W⁻¹ B
//!   [ B    0  ] [λ] = [g             ]
//! ```
//!
//! The assembled rows (one CSR, the block layout's global columns) are cut
//! into the u block, Bᵀ and B in place, the Dirichlet rows and columns taken
//! out on the way (as MatZeroRowsColumns would: a held row keeps the mean
//! |diagonal|, its column moves to the right-hand side, which makes g = −B
//! x_held), and γ Bᵀ W⁻¹ B = CᵀC (C = (γ/W)^{1/2} B, PETSc's product) is
//! merged into the u block's rows from the back, in the same arrays. So the
//! system is never held twice: neither a monolithic matrix beside its
//! blocks nor A beside A_γ. The right-hand side gains γ Bᵀ W⁻¹ g, so the
//! multipliers are the saddle point's own (g is nonzero where the band meets
//! a prescribed displacement).
use crate::layout::{BlockLayout, Space};
use crate::parallel::Ctx;
use crate::petsc::{Int, MatStats, Matrix, PetscError, Vector};
use crate::sparse::LocalCsr;

/// The augmented saddle point of this rank: the matrix (a MatNest of the
/// blocks, or one AIJ), b and x in the block layout.
pub struct Augmented {
    pub a: Matrix,
    pub b: Vector,
    pub x: Vector,
    pub stats: MatStats,
}

/// What the cut needs besides the rows: the held values of all ranks'
/// rows (NaN where free), the lumped W of this rank's λ rows, γ, the
/// matrix kind and the u rows' positions (the near-null space).
pub struct Augment<'a> {
    pub held: Vec<f64>,
    pub lumped: &'a [f64],
    pub gamma: f64,
    pub nest: bool,
    pub u_coords: &'a [[f64; 3]],
}

/// The blocks of `csr` (this rank's rows of the assembled system) and
/// `rhs`, Dirichlet conditions out and γ Bᵀ W⁻¹ B in (collective).
pub fn augment(ctx: &Ctx, layout: &BlockLayout, csr: LocalCsr, mut rhs: Vec<f64>, g: Augment) -> Result<Augmented, PetscError> {
    let d = layout.dim;
    let first = layout.first();
    let (n_u, n_lm) = (layout.u_rows().len(), layout.lm_rows().len());
    let (u_first, lm_first) = (layout.u_space_first(), layout.lm_space_first());
    let held = |c: usize| Some(g.held[c]).filter(|v| !v.is_nan());
    let u_index = |c: usize| match layout.space(c) {
        Space::U(j) => j as Int,
        Space::Lm(_) => unreachable!("the λλ block is zero"),
    };
    // the held rows' diagonal: the mean |diagonal| of the whole system
    let diag: f64 = (0..n_u).map(|r| csr.row(r).find(|&(c, _)| c as usize == first + r).map_or(0.0, |(_, v)| v.abs())).sum();
    let dscale = (ctx.sum(diag) / layout.global_rows() as f64).max(f64::MIN_POSITIVE);
    let mut x0 = vec![0.0; layout.local_rows()];
    // B: the λ rows, held columns to the right-hand side
    let (mut b_ptr, mut b_cols, mut b_vals) = (vec![0 as Int], Vec::new(), Vec::new());
    for r in n_u..n_u + n_lm {
        for (c, v) in csr.row(r) {
            match held(c as usize) {
                Some(x) => rhs[r] -= v * x,
                None => {
                    b_cols.push(u_index(c as usize));
                    b_vals.push(v);
                }
            }
        }
        b_ptr.push(b_cols.len() as Int);
    }
    // the u rows cut in place: their u columns stay (moving forward, never
    // past where they are read), their λ columns go to Bᵀ
    let LocalCsr { mut rowptr, mut cols, mut vals } = csr;
    let (mut bt_ptr, mut bt_cols, mut bt_vals) = (vec![0 as Int], Vec::new(), Vec::new());
    let (mut w, mut start) = (0, 0);
    for r in 0..n_u {
        let end = rowptr[r + 1] as usize;
        if let Some(x) = held(first + r) {
            // its one entry goes where the row's first was read (w ≤ start)
            assert!(w < end, "a held FE row is not empty (it holds its stiffness)");
            cols[w] = u_index(first + r);
            vals[w] = dscale;
            w += 1;
            rhs[r] = dscale * x;
            x0[r] = x;
        } else {
            for k in start..end {
                let (c, v) = (cols[k] as usize, vals[k]);
                match (layout.space(c), held(c)) {
                    (Space::U(_), Some(x)) => rhs[r] -= v * x,
                    (Space::U(j), None) => {
                        cols[w] = j as Int;
                        vals[w] = v;
                        w += 1;
                    }
                    (Space::Lm(j), _) => {
                        bt_cols.push(j as Int);
                        bt_vals.push(v);
                    }
                }
            }
        }
        rowptr[r + 1] = w as Int;
        bt_ptr.push(bt_cols.len() as Int);
        start = end;
    }
    rowptr.truncate(n_u + 1);
    cols.truncate(w);
    vals.truncate(w);
    // CᵀC with C = (γ/W)^{1/2} B, on this rank's u rows
    let scale: Vec<f64> = g.lumped.iter().map(|w| (g.gamma / w).sqrt()).collect();
    let c_vals: Vec<f64> =
        (0..n_lm).flat_map(|r| (b_ptr[r]..b_ptr[r + 1]).map(move |k| (r, k as usize))).map(|(r, k)| scale[r] * b_vals[k]).collect();
    let ctc = {
        let mut c = Matrix::aij_rect_in_place(u_first..u_first + n_u, d, b_ptr.clone(), b_cols.clone(), c_vals)?;
        c.assemble()?;
        c.gram()?
    };
    let lo = ctc.row_range()?.start;
    assert_eq!(ctc.row_range()?.len(), n_u, "CᵀC has the u rows");
    merge_from_the_back(&mut rowptr, &mut cols, &mut vals, &|r, f| ctc.with_row(lo + r, |c, v| f(c, v)))?;
    drop(ctc);
    crate::petsc::release_free_heap();
    let mut k = Matrix::aij_rect_in_place(u_first..u_first + n_u, d, rowptr, cols, vals)?;
    k.assemble()?;
    k.set_rigid_body_near_null_space(&super::system::coordinates(g.u_coords, d)?)?;
    let mut bt = Matrix::aij_rect_in_place(lm_first..lm_first + n_lm, d, bt_ptr, bt_cols, bt_vals)?;
    bt.assemble()?;
    let mut bb = Matrix::aij_rect_in_place(u_first..u_first + n_u, d, b_ptr, b_cols, b_vals)?;
    bb.assemble()?;
    // b_u += γ Bᵀ W⁻¹ g
    let mut t = Vector::mpi(n_lm, d)?;
    t.with_local_mut(|s| s.iter_mut().zip(&rhs[n_u..]).zip(g.lumped).for_each(|((o, gl), w)| *o = g.gamma / w * gl))?;
    let mut y = Vector::mpi(n_u, d)?;
    bt.mult(&t, &mut y)?;
    y.with_local(|s| rhs[..n_u].iter_mut().zip(s).for_each(|(o, v)| *o += v))?;
    let mut b = Vector::mpi(layout.local_rows(), d)?;
    b.with_local_mut(|s| s.copy_from_slice(&rhs))?;
    let mut x = b.duplicate()?;
    x.with_local_mut(|s| s.copy_from_slice(&x0))?;
    let stats = [&k, &bt, &bb].iter().map(|m| m.stats()).try_fold(MatStats::default(), |s, m| {
        m.map(|m| MatStats {
            nnz: s.nnz + m.nnz,
            nnz_allocated: s.nnz_allocated + m.nnz_allocated,
            mallocs: s.mallocs + m.mallocs,
            memory_bytes: s.memory_bytes + m.memory_bytes,
        })
    })?;
    let nest = Matrix::nest([[Some(k), Some(bt)], [Some(bb), None]])?;
    let a = if g.nest { nest } else { nest.to_aij()? };
    Ok(Augmented { a, b, x, stats })
}

/// A sparse matrix's row r as sorted columns and values, handed to the
/// closure it is given.
type RowOf<'a, E> = &'a dyn Fn(usize, &mut dyn FnMut(&[Int], &[f64])) -> Result<(), E>;

/// Rows (`rowptr`, `cols`, `vals`, columns sorted) ← themselves + `add`
/// (the same rows), in the same arrays: they grow to the merged size and
/// each row is merged from its end, last row first, so an entry is only
/// ever written at or after the place it is read from.
fn merge_from_the_back<E>(rowptr: &mut [Int], cols: &mut Vec<Int>, vals: &mut Vec<f64>, add: RowOf<E>) -> Result<(), E> {
    let rows = rowptr.len() - 1;
    let mut merged = vec![0 as Int; rows + 1];
    for r in 0..rows {
        let a = &cols[rowptr[r] as usize..rowptr[r + 1] as usize];
        let mut n = 0;
        add(r, &mut |b, _| {
            let (mut i, mut j) = (0, 0);
            while i < a.len() || j < b.len() {
                match (a.get(i), b.get(j)) {
                    (Some(x), Some(y)) if x == y => (i, j) = (i + 1, j + 1),
                    (Some(x), Some(y)) if x < y => i += 1,
                    (Some(_), None) => i += 1,
                    _ => j += 1,
                }
                n += 1;
            }
        })?;
        merged[r + 1] = merged[r] + n;
    }
    let total = merged[rows] as usize;
    cols.reserve_exact(total - cols.len());
    vals.reserve_exact(total - vals.len());
    cols.resize(total, 0);
    vals.resize(total, 0.0);
    for r in (0..rows).rev() {
        let (i0, mut i) = (rowptr[r] as usize, rowptr[r + 1] as usize);
        let mut p = merged[r + 1] as usize;
        add(r, &mut |bc, bv| {
            let mut j = bc.len();
            while i > i0 || j > 0 {
                p -= 1;
                if i > i0 && j > 0 && cols[i - 1] == bc[j - 1] {
                    (cols[p], vals[p]) = (cols[i - 1], vals[i - 1] + bv[j - 1]);
                    (i, j) = (i - 1, j - 1);
                } else if j == 0 || (i > i0 && cols[i - 1] > bc[j - 1]) {
                    (cols[p], vals[p]) = (cols[i - 1], vals[i - 1]);
                    i -= 1;
                } else {
                    (cols[p], vals[p]) = (bc[j - 1], bv[j - 1]);
                    j -= 1;
                }
            }
        })?;
        debug_assert_eq!(p, merged[r] as usize);
    }
    rowptr.copy_from_slice(&merged);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    // Requirement: the merge in place gives the sorted union of both rows,
    // shared columns summed, whatever the rows' lengths (empty ones too).
    #[test]
    fn rows_merged_from_the_back_are_the_sorted_union() {
        let (mut rowptr, mut cols, mut vals) = (vec![0, 2, 2, 5, 6], vec![1, 4, 0, 2, 9, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let add = LocalCsr { rowptr: vec![0, 1, 3, 5, 5], cols: vec![4, 0, 7, 1, 9], vals: vec![10.0, 20.0, 30.0, 40.0, 50.0] };
        let row = |r: usize, f: &mut dyn FnMut(&[Int], &[f64])| -> Result<(), ()> {
            let (a, b) = (add.rowptr[r] as usize, add.rowptr[r + 1] as usize);
            f(&add.cols[a..b], &add.vals[a..b]);
            Ok(())
        };
        merge_from_the_back(&mut rowptr, &mut cols, &mut vals, &row).unwrap();
        assert_eq!(rowptr, vec![0, 2, 4, 8, 9]);
        assert_eq!(cols, vec![1, 4, 0, 7, 0, 1, 2, 9, 3]);
        assert_eq!(vals, vec![1.0, 12.0, 20.0, 30.0, 3.0, 40.0, 4.0, 55.0, 6.0]);
    }
}
