//! The multiplicative patch sweep of `"schur_patch"`'s smoother: each patch
//! ([`super::aux::patches`]) solved exactly, one after the other on this
//! rank, against the residual its predecessors left.
//!
//! ```text
//!   r = x;  y = 0
//!   for each patch P:  δ = A_PP⁻¹ r_P;  y_k += δ_k, r −= A e_k δ_k   (k ∈ P)
//!   return y on this rank's rows
//! ```
//!
//! This is PCASM's multiplicative local type with restricted corrections
//! (PETSc's `PCApply_ASM`), written for what the sweep needs to keep:
//!
//! - **A_PP** as one dense Cholesky factor per patch (faer; Bunch–Kaufman
//!   where a block is not SPD), made from the operator's blocks and the
//!   sparse copies freed. PCASM keeps, per patch, the sparse block, its LU,
//!   a KSP, scatters and work vectors, and for its residual the patch's rows
//!   against the union of all patches (`lmats`).
//! - **The residual** r on the patches' rows (this rank's and the ghost
//!   rows: other ranks' rows in this rank's patches), updated after each
//!   patch by the columns of the rows it corrected. A_γ is symmetric, so a
//!   column is read as its row: this rank's rows from its own part of the
//!   matrix, the ghost rows fetched once, each restricted to the patches'
//!   rows. The ghost rows' corrections count during the sweep and are
//!   dropped at its end, as PCASM's are.
//!
//! The answer is PCASM's in exact arithmetic: the same corrections in the
//! same order.
use faer::linalg::solvers::{Lblt, Llt, Solve};
use faer::{Mat, MatMut, Side};

use crate::petsc::{Int, Operator, PetscError, Smoother, Subdomain};

/// A patch: its rows (indices into the sweep's rows: this rank's first,
/// then the ghosts) and A_PP factored.
struct Patch {
    rows: Vec<u32>,
    factor: Factor,
}

enum Factor {
    Llt(Llt<f64>),
    Lblt(Lblt<f64>),
}

impl Factor {
    fn new(a: &Mat<f64>) -> Factor {
        match a.llt(Side::Lower) {
            Ok(l) => Factor::Llt(l),
            Err(_) => Factor::Lblt(a.lblt(Side::Lower)),
        }
    }

    fn solve(&self, rhs: MatMut<'_, f64>) {
        match self {
            Factor::Llt(f) => f.solve_in_place(rhs),
            Factor::Lblt(f) => f.solve_in_place(rhs),
        }
    }
}

/// The sweep over this rank's patches.
pub struct PatchSweep {
    /// Each patch's rows (global indices), kept for a second set-up.
    sets: Vec<Vec<Int>>,
    /// This rank's rows of the operator.
    first: Int,
    n_own: usize,
    ghosts: Vec<Int>,
    patches: Vec<Patch>,
    /// This rank's rows (empty where no patch holds one), then the ghost
    /// rows, restricted to the patches' rows (local indices).
    rowptr: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
    residual: Vec<f64>,
    correction: Vec<f64>,
    rhs: Vec<f64>,
}

impl PatchSweep {
    pub fn new(subdomains: Vec<Subdomain>) -> PatchSweep {
        PatchSweep {
            sets: subdomains.into_iter().map(|s| s.rows).collect(),
            first: 0,
            n_own: 0,
            ghosts: Vec::new(),
            patches: Vec::new(),
            rowptr: vec![0],
            cols: Vec::new(),
            vals: Vec::new(),
            residual: Vec::new(),
            correction: Vec::new(),
            rhs: Vec::new(),
        }
    }

    /// The local index of global row g among this rank's rows and the
    /// ghosts, if the patches hold it.
    fn local(&self, g: Int, held: &[bool]) -> Option<u32> {
        let own = g - self.first;
        if (0..self.n_own as Int).contains(&own) {
            held[own as usize].then_some(own as u32)
        } else {
            self.ghosts.binary_search(&g).ok().map(|k| (self.n_own + k) as u32)
        }
    }
}

impl Smoother for PatchSweep {
    fn set_up(&mut self, op: &Operator) -> Result<(), PetscError> {
        let rows = op.rows()?;
        (self.first, self.n_own) = (rows.start, (rows.end - rows.start) as usize);
        // (a second set-up frees the first's before it builds)
        (self.patches, self.rowptr, self.cols, self.vals) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut ghosts: Vec<Int> = self.sets.iter().flatten().copied().filter(|g| !rows.contains(g)).collect();
        ghosts.sort_unstable();
        ghosts.dedup();
        self.ghosts = ghosts;
        let mut held = vec![false; self.n_own];
        for s in &self.sets {
            for &g in s.iter().filter(|g| rows.contains(g)) {
                held[(g - self.first) as usize] = true;
            }
        }
        // the rows of the patches, this rank's and the ghosts, against
        // the same columns (local indices)
        let (mut rowptr, mut cols, mut vals) = (Vec::with_capacity(self.n_own + self.ghosts.len() + 1), Vec::new(), Vec::new());
        rowptr.push(0);
        for r in 0..self.n_own {
            if held[r] {
                op.row(self.first + r as Int, |c, v| {
                    for (&c, &v) in c.iter().zip(v) {
                        if let Some(k) = self.local(c, &held) {
                            cols.push(k);
                            vals.push(v);
                        }
                    }
                })?;
            }
            rowptr.push(cols.len());
        }
        let mut all: Vec<Int> =
            (0..self.n_own).filter(|&r| held[r]).map(|r| self.first + r as Int).chain(self.ghosts.iter().copied()).collect();
        all.sort_unstable();
        let local_of: Vec<u32> = all.iter().map(|&g| self.local(g, &held).expect("held")).collect();
        op.rows_against(&self.ghosts, &all, |_, pos, v| {
            for (&p, &v) in pos.iter().zip(v) {
                cols.push(local_of[p as usize]);
                vals.push(v);
            }
            rowptr.push(cols.len());
        })?;
        (self.rowptr, self.cols, self.vals) = (rowptr, cols, vals);
        // the patches' blocks, factored (the sparse copies freed by rounds;
        // the rows kept: PETSc sets the PC up again when its operator
        // changes)
        let sets = &self.sets;
        let mut patches = Vec::with_capacity(sets.len());
        op.blocks(sets, |i, dense| {
            let n = sets[i].len();
            let a = Mat::from_fn(n, n, |r, c| dense[r * n + c]);
            let rows = sets[i].iter().map(|&g| self.local(g, &held).expect("a patch's row is held")).collect();
            patches.push(Patch { rows, factor: Factor::new(&a) });
        })?;
        self.patches = patches;
        let n = self.n_own + self.ghosts.len();
        (self.residual, self.correction) = (vec![0.0; n], vec![0.0; n]);
        Ok(())
    }

    fn ghosts(&self) -> &[Int] {
        &self.ghosts
    }

    fn apply(&mut self, x: &[f64], ghost: &[f64], y: &mut [f64]) {
        let n_own = self.n_own;
        self.residual[..n_own].copy_from_slice(x);
        self.residual[n_own..].copy_from_slice(ghost);
        self.correction.fill(0.0);
        for p in &self.patches {
            self.rhs.clear();
            self.rhs.extend(p.rows.iter().map(|&k| self.residual[k as usize]));
            let n = self.rhs.len();
            p.factor.solve(MatMut::from_column_major_slice_mut(&mut self.rhs, n, 1));
            for (&c, &delta) in p.rows.iter().zip(&self.rhs) {
                let c = c as usize;
                self.correction[c] += delta;
                for j in self.rowptr[c]..self.rowptr[c + 1] {
                    self.residual[self.cols[j] as usize] -= self.vals[j] * delta;
                }
            }
        }
        y.copy_from_slice(&self.correction[..n_own]);
    }
}
