//! This rank's rows of a sparse matrix: the pattern first, then the values,
//! then CSR arrays that PETSc uses in place.
//!
//! - [`BlockPattern`]: the d×d block pattern of a subdomain's own rows (K_I
//!   from the mesh graph, K_II from the quadrature points), computed before
//!   any value, so the values are summed into a preallocated row.
//! - [`LocalCsr`]: rows of scalar CSR with sorted global columns.
//! - [`Rows`]: rows of (column, value): the serial matrices of the coupling
//!   core, and the rows of a block system (coupled), where the blocks K_I,
//!   K_II arrive as `LocalCsr` in their own numbering and the glue M, R as
//!   single entries, each row sorted and merged once at the end.
use crate::petsc::Int;

/// The block sparsity pattern of this rank's rows: block row r holds the
/// sorted block columns `cols[ptr[r]..ptr[r+1]]`.
#[derive(Clone, Debug)]
pub struct BlockPattern {
    pub ptr: Vec<usize>,
    pub cols: Vec<u32>,
}

impl BlockPattern {
    /// Nonzeros (scalar) of this rank's rows.
    pub fn nnz(&self, d: usize) -> usize {
        self.cols.len() * d * d
    }

    /// The scalar CSR of this pattern with d×d blocks, around `vals` laid out
    /// row by row (scalar row r·d+i holds its blocks' row i, block by block).
    pub fn into_csr(&self, d: usize, vals: Vec<f64>) -> LocalCsr {
        let rows = self.ptr.len() - 1;
        let mut rowptr: Vec<Int> = Vec::with_capacity(rows * d + 1);
        let mut cols: Vec<Int> = Vec::with_capacity(vals.len());
        rowptr.push(0);
        for r in 0..rows {
            let row = &self.cols[self.ptr[r]..self.ptr[r + 1]];
            for _ in 0..d {
                for &b in row {
                    for j in 0..d {
                        cols.push((b as usize * d + j) as Int);
                    }
                }
                rowptr.push(cols.len() as Int);
            }
        }
        LocalCsr { rowptr, cols, vals }
    }
}

/// This rank's rows of a matrix in CSR form: local row pointers, sorted
/// global column indices, values.
#[derive(Clone, Debug)]
pub struct LocalCsr {
    pub rowptr: Vec<Int>,
    pub cols: Vec<Int>,
    pub vals: Vec<f64>,
}

impl LocalCsr {
    pub fn rows(&self) -> usize {
        self.rowptr.len() - 1
    }
    /// (column, value) of row r.
    pub fn row(&self, r: usize) -> impl Iterator<Item = (Int, f64)> + '_ {
        let (a, b) = (self.rowptr[r] as usize, self.rowptr[r + 1] as usize);
        self.cols[a..b].iter().copied().zip(self.vals[a..b].iter().copied())
    }
}

/// A sparse matrix as rows of (column, value): the serial matrices of the
/// coupling core and the inf-sup test (kept sorted by [`Rows::add`]), and
/// the rows of a block system being built (appended by [`Rows::push`] and
/// [`Rows::push_csr`], sorted and merged once by [`Rows::into_csr`]).
#[derive(Clone, Debug, Default)]
pub struct Rows {
    pub rows: Vec<Vec<(u32, f64)>>,
}

impl Rows {
    /// n empty rows.
    pub fn new(n: usize) -> Rows {
        Rows { rows: vec![Vec::new(); n] }
    }

    /// Adds v at (r, c), keeping the row sorted.
    pub fn add(&mut self, r: usize, c: u32, v: f64) {
        let row = &mut self.rows[r];
        match row.binary_search_by_key(&c, |e| e.0) {
            Ok(k) => row[k].1 += v,
            Err(k) => row.insert(k, (c, v)),
        }
    }

    /// Appends v at (r, c), unsorted: for [`Rows::into_csr`].
    #[inline]
    pub fn push(&mut self, r: usize, c: usize, v: f64) {
        self.rows[r].push((c as u32, v));
    }

    /// Appends block `m` with its row r at row `first + r` and its column c
    /// at `col(c)`: for [`Rows::into_csr`].
    pub fn push_csr(&mut self, first: usize, m: &LocalCsr, col: impl Fn(usize) -> usize) {
        for r in 0..m.rows() {
            let row = &mut self.rows[first + r];
            row.reserve(m.rowptr[r + 1] as usize - m.rowptr[r] as usize);
            row.extend(m.row(r).map(|(c, v)| (col(c as usize) as u32, v)));
        }
    }

    /// Adds a row of (column, value) sorted by column to row `r` (a merge).
    pub fn add_sorted(&mut self, r: usize, add: &[(u32, f64)]) {
        let old = std::mem::take(&mut self.rows[r]);
        let mut out = Vec::with_capacity(old.len() + add.len());
        let (mut i, mut j) = (0, 0);
        while i < old.len() || j < add.len() {
            if j == add.len() || (i < old.len() && old[i].0 < add[j].0) {
                out.push(old[i]);
                i += 1;
            } else if i == old.len() || add[j].0 < old[i].0 {
                out.push(add[j]);
                j += 1;
            } else {
                out.push((old[i].0, old[i].1 + add[j].1));
                i += 1;
                j += 1;
            }
        }
        self.rows[r] = out;
    }

    pub fn mul(&self, x: &[f64]) -> Vec<f64> {
        self.rows.iter().map(|r| r.iter().map(|&(c, v)| v * x[c as usize]).sum()).collect()
    }

    /// Rowsᵀ x, with `n` columns.
    pub fn mul_t(&self, x: &[f64], n: usize) -> Vec<f64> {
        let mut y = vec![0.0; n];
        for (r, row) in self.rows.iter().enumerate() {
            for &(c, v) in row {
                y[c as usize] += v * x[r];
            }
        }
        y
    }

    /// The sparse Cholesky factor (faer) of these rows, a symmetric square
    /// matrix whose rows are sorted; None if it is not positive definite.
    pub fn cholesky(&self) -> Option<Cholesky> {
        use faer::sparse::{SparseColMat, Triplet};
        let n = self.rows.len();
        let t: Vec<Triplet<usize, usize, f64>> = self
            .rows
            .iter()
            .enumerate()
            .flat_map(|(r, row)| row.iter().filter(move |e| e.0 as usize >= r).map(move |&(c, v)| Triplet::new(c as usize, r, v)))
            .collect();
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t).ok()?;
        m.sp_cholesky(faer::Side::Lower).ok().map(Cholesky)
    }

    /// Sorts and merges every row (duplicates summed): this rank's CSR.
    pub fn into_csr(self) -> LocalCsr {
        let mut rowptr = vec![0 as Int];
        let (mut cols, mut vals) = (Vec::new(), Vec::new());
        for mut row in self.rows {
            row.sort_unstable_by_key(|e| e.0);
            let start = cols.len();
            for (c, v) in row {
                let c = c as Int;
                if cols.len() > start && *cols.last().expect("non-empty") == c {
                    *vals.last_mut().expect("non-empty") += v;
                } else {
                    cols.push(c);
                    vals.push(v);
                }
            }
            rowptr.push(cols.len() as Int);
        }
        LocalCsr { rowptr, cols, vals }
    }
}

/// A sparse Cholesky factor that solves in place.
pub struct Cholesky(faer::sparse::linalg::solvers::Llt<usize, f64>);

impl Cholesky {
    pub fn solve(&self, mut x: Vec<f64>) -> Vec<f64> {
        use faer::linalg::solvers::Solve;
        let n = x.len();
        self.0.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut x, n, 1));
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Requirement: duplicate entries are summed, columns come out sorted,
    // and a block lands at its offset with its columns mapped.
    #[test]
    fn rows_merge_blocks_and_entries() {
        let block = BlockPattern { ptr: vec![0, 2], cols: vec![0, 1] }.into_csr(1, vec![1.0, 2.0]);
        let mut b = Rows::new(2);
        b.push(1, 5, 1.0);
        b.push_csr(1, &block, |c| c + 3);
        b.push(1, 3, 0.5);
        b.push(0, 2, 7.0);
        let m = b.into_csr();
        assert_eq!(m.rowptr, vec![0, 1, 4]);
        assert_eq!(m.cols, vec![2, 3, 4, 5]);
        assert_eq!(m.vals, vec![7.0, 1.5, 2.0, 1.0]);
    }
}
