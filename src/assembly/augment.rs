//! The coupled system as the blocks of its augmented saddle point, for the
//! iterative Schur solvers (solve::saddle):
//!
//! ```text
//!   [ A_γ  Bᵀ ] [u]   [f + γ Bᵀ W⁻¹ g]      A_γ = A + γ Bᵀ W⁻¹ B
//!   [ B    0  ] [λ] = [g             ]
//! ```
//!
//! The assembled rows (one CSR, the block layout's global columns, the
//! Dirichlet rows and columns already out: [`super::cut_held`], which
//! makes g = −B x_held) are cut into the u block and B in place, and
//! γ Bᵀ W⁻¹ B = CᵀC (C = (γ/W)^{1/2} B; γ per multiplier row, scaled by E
//! at its node where a zone crosses Ξ) is merged into the u block's rows
//! from the back, row by row, in the same arrays. So the system is never
//! held twice: neither a monolithic matrix beside its blocks nor A beside
//! A_γ. The right-hand side gains γ Bᵀ W⁻¹ g, so the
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

/// What the cut needs besides the rows: the lumped W of this rank's λ
/// rows, γ, the matrix kind and the u rows' positions (the near-null
/// space).
pub struct Augment<'a> {
    pub lumped: &'a [f64],
    /// E at each λ row's node over the material's: γ follows it (a zone
    /// across Ξ), so the penalty is as stiff as the cells it ties.
    pub stiffness: &'a [f64],
    pub gamma: f64,
    pub nest: bool,
    pub u_coords: &'a [[f64; 3]],
}

/// The blocks of `csr` (this rank's rows of the assembled system, its
/// Dirichlet conditions out), `rhs` and the initial `x0`, γ Bᵀ W⁻¹ B in
/// (collective).
pub fn augment(
    ctx: &Ctx,
    layout: &BlockLayout,
    csr: LocalCsr,
    mut rhs: Vec<f64>,
    x0: Vec<f64>,
    g: Augment,
) -> Result<Augmented, PetscError> {
    let d = layout.dim;
    let (n_u, n_lm) = (layout.u_rows().len(), layout.lm_rows().len());
    let u_first = layout.u_space_first();
    let u_index = |c: usize| match layout.space(c) {
        Space::U(j) => j as Int,
        Space::Lm(_) => unreachable!("the λλ block is zero"),
    };
    // B: the λ rows
    let (mut b_ptr, mut b_cols, mut b_vals) = (vec![0 as Int], Vec::new(), Vec::new());
    for r in n_u..n_u + n_lm {
        for (c, v) in csr.row(r) {
            b_cols.push(u_index(c as usize));
            b_vals.push(v);
        }
        b_ptr.push(b_cols.len() as Int);
    }
    // the u rows cut in place: their u columns stay (moving forward, never
    // past where they are read), their λ columns are Bᵀ's pattern (the rows
    // of C each CᵀC row reads); a held row has its diagonal alone
    let LocalCsr { mut rowptr, mut cols, mut vals } = csr;
    let (mut bt_ptr, mut bt_cols) = (vec![0 as Int], Vec::new());
    let (mut w, mut start) = (0, 0);
    for r in 0..n_u {
        let end = rowptr[r + 1] as usize;
        for k in start..end {
            let (c, v) = (cols[k] as usize, vals[k]);
            match layout.space(c) {
                Space::U(j) => {
                    cols[w] = j as Int;
                    vals[w] = v;
                    w += 1;
                }
                Space::Lm(j) => bt_cols.push(j as Int),
            }
        }
        rowptr[r + 1] = w as Int;
        bt_ptr.push(bt_cols.len() as Int);
        start = end;
    }
    rowptr.truncate(n_u + 1);
    cols.truncate(w);
    vals.truncate(w);
    let mut u = LocalCsr { rowptr, cols, vals };
    // CᵀC with C = (γ/W)^{1/2} B, row by row into this rank's u rows
    // (× 1.0 without zones: exact, the same bits)
    let gamma = |r: usize| g.gamma * g.stiffness[r];
    let scale: Vec<f64> = g.lumped.iter().enumerate().map(|(r, w)| (gamma(r) / w).sqrt()).collect();
    let c_vals: Vec<f64> =
        (0..n_lm).flat_map(|r| (b_ptr[r]..b_ptr[r + 1]).map(move |k| (r, k as usize))).map(|(r, k)| scale[r] * b_vals[k]).collect();
    {
        let c = CRows::gather(ctx, layout, &b_ptr, &b_cols, c_vals);
        let mut gram = Gram::new(&c, &bt_ptr, &bt_cols, u_first, *layout.u_space_starts().last().expect("ranks + 1"), d);
        u.merge_from_the_back(&mut |r, f| gram.row(r, f));
    }
    crate::petsc::release_free_heap();
    let mut k = Matrix::aij_rect_in_place(u_first..u_first + n_u, d, u.rowptr, u.cols, u.vals)?;
    k.assemble()?;
    k.set_rigid_body_near_null_space(&super::system::coordinates(g.u_coords, d)?)?;
    let mut bb = Matrix::aij_rect_in_place(u_first..u_first + n_u, d, b_ptr, b_cols, b_vals)?;
    bb.assemble()?;
    // Bᵀ through B: the assembled u rows' λ columns hold the same
    // entries, summed in another order; one copy, exactly symmetric
    drop((bt_ptr, bt_cols));
    let bt = bb.transpose()?;
    // b_u += γ Bᵀ W⁻¹ g
    let mut t = Vector::mpi(n_lm, d)?;
    t.with_local_mut(|s| s.iter_mut().zip(&rhs[n_u..]).zip(g.lumped).enumerate().for_each(|(r, ((o, gl), w))| *o = gamma(r) / w * gl))?;
    let mut y = Vector::mpi(n_u, d)?;
    bt.mult(&t, &mut y)?;
    y.with_local(|s| rhs[..n_u].iter_mut().zip(s).for_each(|(o, v)| *o += v))?;
    let mut b = Vector::mpi(layout.local_rows(), d)?;
    b.with_local_mut(|s| s.copy_from_slice(&rhs))?;
    let mut x = b.duplicate()?;
    x.with_local_mut(|s| s.copy_from_slice(&x0))?;
    // the system's nonzeros count Bᵀ's, stored once, in B
    let (sk, sb) = (k.stats()?, bb.stats()?);
    let stats = MatStats {
        nnz: sk.nnz + 2.0 * sb.nnz,
        nnz_allocated: sk.nnz_allocated + 2.0 * sb.nnz_allocated,
        mallocs: sk.mallocs + sb.mallocs,
        memory_bytes: sk.memory_bytes + sb.memory_bytes,
    };
    let nest = Matrix::nest([[Some(k), Some(bt)], [Some(bb), None]])?;
    let a = if g.nest { nest } else { nest.to_aij()? };
    Ok(Augmented { a, b, x, stats })
}

/// The rows of C = (γ/W)^{1/2} B that this rank's rows of CᵀC read: its
/// own λ rows, and the other ranks' λ rows with a column among its u rows
/// (sent by their owners, one exchange). Columns are u-space indices.
struct CRows<'a> {
    /// This rank's rows: λ-space indices `first..first + ptr.len() - 1`.
    first: usize,
    ptr: &'a [Int],
    cols: &'a [Int],
    vals: Vec<f64>,
    /// The other ranks' rows, by increasing λ-space index.
    ghost: Vec<usize>,
    ghost_rows: LocalCsr,
    /// The block size, and per λ node (local) or per ghost row whether its
    /// node's d rows are shifts of one another ([`CRows::shifts`]).
    d: usize,
    local_shifts: Vec<bool>,
    ghost_shifts: Vec<bool>,
}

impl<'a> CRows<'a> {
    /// This rank's rows (`ptr`, `cols`, the scaled `vals`) and the others'
    /// (collective).
    fn gather(ctx: &Ctx, layout: &BlockLayout, ptr: &'a [Int], cols: &'a [Int], vals: Vec<f64>) -> CRows<'a> {
        let first = layout.lm_space_first();
        let starts = layout.u_space_starts();
        let owner = |c: Int| starts.partition_point(|&s| s <= c as usize) - 1;
        let mut to = vec![Vec::new(); ctx.size];
        for r in 0..ptr.len() - 1 {
            let (a, b) = (ptr[r] as usize, ptr[r + 1] as usize);
            // the columns are sorted, so their owners come in order
            let mut last = None;
            for &c in &cols[a..b] {
                let q = owner(c);
                if q != ctx.rank && last != Some(q) {
                    // integers below 2^53 travel exactly as f64
                    let m = &mut to[q];
                    m.extend([(first + r) as f64, (b - a) as f64]);
                    m.extend(cols[a..b].iter().map(|&c| c as f64));
                    m.extend_from_slice(&vals[a..b]);
                }
                last = Some(q);
            }
        }
        let got = if ctx.size > 1 { ctx.exchange(&to) } else { Vec::new() };
        let d = layout.dim;
        drop(to);
        // in rank order, each rank's rows in order: by increasing index
        let mut ghost = Vec::new();
        let mut g = LocalCsr { rowptr: vec![0], cols: Vec::new(), vals: Vec::new() };
        let mut at = 0;
        while at < got.len() {
            let (j, n) = (got[at] as usize, got[at + 1] as usize);
            ghost.push(j);
            g.cols.extend(got[at + 2..at + 2 + n].iter().map(|&c| c as Int));
            g.vals.extend_from_slice(&got[at + 2 + n..at + 2 + 2 * n]);
            g.rowptr.push(g.cols.len() as Int);
            at += 2 + 2 * n;
        }
        debug_assert!(ghost.windows(2).all(|w| w[0] < w[1]));
        let mut c = CRows { first, ptr, cols, vals, ghost, ghost_rows: g, d, local_shifts: Vec::new(), ghost_shifts: Vec::new() };
        c.local_shifts = (0..(c.ptr.len() - 1) / d).map(|s| c.shifts((first + s * d..first + s * d + d).map(|j| c.row(j)))).collect();
        let mut ghost_shifts = vec![false; c.ghost.len()];
        for i in 0..c.ghost.len() {
            let j = c.ghost[i];
            if j.is_multiple_of(d) && c.ghost.get(i + d - 1) == Some(&(j + d - 1)) && c.shifts((i..i + d).map(|k| c.ghost_rows.slices(k))) {
                ghost_shifts[i..i + d].fill(true);
            }
        }
        c.ghost_shifts = ghost_shifts;
        c
    }

    /// Whether the d rows of one λ node (component 0 first) are the first
    /// row shifted by the component: row 0 has columns of component 0
    /// alone, and row k has column q + k where row 0 has q, with the same
    /// value. C = c ⊗ I_d makes it so, except where a
    /// held column is out of some components' rows.
    fn shifts<'b>(&self, mut rows: impl Iterator<Item = (&'b [Int], &'b [f64])>) -> bool {
        let Some((c0, v0)) = rows.next() else { return false };
        // row 0 in component 0's columns alone (u-space index mod d)
        let d = self.d as Int;
        c0.iter().all(|&q| q % d == 0)
            && rows.zip(1 as Int..).all(|((c, v), k)| c.len() == c0.len() && c.iter().zip(c0).all(|(&a, &b)| a == b + k) && v == v0)
    }

    /// Whether λ row j's node is shifted ([`CRows::shifts`]).
    fn node_shifts(&self, j: usize) -> bool {
        if j >= self.first && j + 1 < self.first + self.ptr.len() {
            return self.local_shifts[(j - self.first) / self.d];
        }
        self.ghost.binary_search(&j).is_ok_and(|i| self.ghost_shifts[i])
    }

    /// The columns and values of row j (λ-space index).
    fn row(&self, j: usize) -> (&[Int], &[f64]) {
        if j >= self.first && j + 1 < self.first + self.ptr.len() {
            let r = j - self.first;
            let (a, b) = (self.ptr[r] as usize, self.ptr[r + 1] as usize);
            return (&self.cols[a..b], &self.vals[a..b]);
        }
        let r = self.ghost.binary_search(&j).expect("a λ row with a column here was sent here");
        self.ghost_rows.slices(r)
    }
}

/// Rows of CᵀC, one at a time: (CᵀC)_{r·} = Σ_j C_{jr} C_{j·} over the λ
/// rows j of Bᵀ's row r (B's pattern is symmetric to Bᵀ's, and C_{jr} is
/// read from row j, so CᵀC is symmetric to the last bit), summed in a
/// dense accumulator over the u space.
///
/// C = c ⊗ I_d: the d rows of a u node are then one scalar row shifted by
/// the component, so a node's first row is computed once and the others
/// are its shifts, the same sums in the same order (bit for bit). A node
/// where that fails (a held column or row near it) has each row computed.
struct Gram<'a> {
    c: &'a CRows<'a>,
    bt_ptr: &'a [Int],
    bt_cols: &'a [Int],
    u_first: usize,
    d: usize,
    acc: Vec<f64>,
    stamp: Vec<u32>,
    now: u32,
    touched: Vec<Int>,
    vals: Vec<f64>,
    /// The node whose first row `touched`, `vals` hold, if its rows shift.
    cached: Option<usize>,
    shifted: Vec<Int>,
}

impl<'a> Gram<'a> {
    fn new(c: &'a CRows<'a>, bt_ptr: &'a [Int], bt_cols: &'a [Int], u_first: usize, u_dofs: usize, d: usize) -> Gram<'a> {
        Gram {
            c,
            bt_ptr,
            bt_cols,
            u_first,
            d,
            acc: vec![0.0; u_dofs],
            stamp: vec![0; u_dofs],
            now: 0,
            touched: Vec::new(),
            vals: Vec::new(),
            cached: None,
            shifted: Vec::new(),
        }
    }

    fn bt_row(&self, r: usize) -> &'a [Int] {
        &self.bt_cols[self.bt_ptr[r] as usize..self.bt_ptr[r + 1] as usize]
    }

    /// Whether the rows of local node n are its first row shifted: each
    /// component's Bᵀ row is the first's shifted, through λ nodes whose
    /// rows shift.
    fn node_shifts(&self, n: usize) -> bool {
        let first = self.bt_row(n * self.d);
        !first.is_empty()
            && (1..self.d).all(|k| {
                let row = self.bt_row(n * self.d + k);
                row.len() == first.len() && row.iter().zip(first).all(|(&a, &b)| a == b + k as Int)
            })
            && first.iter().all(|&j| self.c.node_shifts(j as usize))
    }

    /// Row r (a local u row) of CᵀC into `touched`, `vals`, sorted.
    fn compute(&mut self, r: usize) {
        self.now += 1;
        self.touched.clear();
        let me = (self.u_first + r) as Int;
        for &j in self.bt_row(r) {
            let (cols, vals) = self.c.row(j as usize);
            // held columns are out of C and their rows have no Bᵀ entries
            let Ok(at) = cols.binary_search(&me) else { continue };
            let cjr = vals[at];
            for (&q, &v) in cols.iter().zip(vals) {
                let q_ = q as usize;
                if self.stamp[q_] != self.now {
                    self.stamp[q_] = self.now;
                    self.acc[q_] = 0.0;
                    self.touched.push(q);
                }
                self.acc[q_] += cjr * v;
            }
        }
        self.touched.sort_unstable();
        self.vals.clear();
        self.vals.extend(self.touched.iter().map(|&q| self.acc[q as usize]));
    }

    /// Row r (a local u row) of CᵀC, sorted, handed to `f`.
    fn row(&mut self, r: usize, f: &mut dyn FnMut(&[Int], &[f64])) {
        let (n, k) = (r / self.d, r % self.d);
        if self.d > 1 && (self.cached == Some(n) || self.node_shifts(n)) {
            if self.cached != Some(n) {
                self.compute(n * self.d);
                self.cached = Some(n);
            }
            self.shifted.clear();
            self.shifted.extend(self.touched.iter().map(|&q| q + k as Int));
            f(&self.shifted, &self.vals);
        } else {
            self.cached = None;
            self.compute(r);
            f(&self.touched, &self.vals);
        }
    }
}
