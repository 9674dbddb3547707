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

    /// Maps every column by `f`, in place; `f` must keep a row's columns
    /// in order (a block's numbering into the block layout's).
    pub fn map_columns(&mut self, f: impl Fn(usize) -> usize) {
        self.cols.iter_mut().for_each(|c| *c = f(*c as usize) as Int);
        debug_assert!(
            (0..self.rows()).all(|r| self.cols[self.rowptr[r] as usize..self.rowptr[r + 1] as usize].windows(2).all(|w| w[0] < w[1]))
        );
    }

    /// Appends `next`'s rows, then empty rows up to `rows` in all, in these
    /// arrays.
    pub fn append(&mut self, next: LocalCsr, rows: usize) {
        assert!(self.rows() + next.rows() <= rows, "no more rows than asked");
        let end = *self.rowptr.last().expect("rowptr holds 0");
        self.rowptr.extend(next.rowptr[1..].iter().map(|&p| end + p));
        self.rowptr.resize(rows + 1, end + next.cols.len() as Int);
        self.cols.reserve_exact(next.cols.len());
        self.vals.reserve_exact(next.vals.len());
        self.cols.extend_from_slice(&next.cols);
        self.vals.extend_from_slice(&next.vals);
    }

    /// These rows ← themselves + `add`'s (the same rows), by
    /// [`LocalCsr::merge_from_the_back`].
    pub fn merge(&mut self, add: &LocalCsr) {
        self.merge_from_the_back(&mut |r, f| {
            let (c, v) = add.slices(r);
            f(c, v)
        });
    }

    /// These rows (columns sorted) ← themselves + `add` (the same rows,
    /// shared columns summed), in the same arrays: they grow once to the
    /// merged size and each row is merged from its end, last row first, so
    /// an entry is only ever written at or after the place it is read from.
    pub fn merge_from_the_back(&mut self, add: RowOf) {
        let LocalCsr { rowptr, cols, vals } = self;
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
            });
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
            });
            debug_assert_eq!(p, merged[r] as usize);
        }
        rowptr.copy_from_slice(&merged);
    }

    /// The columns and values of row r.
    pub fn slices(&self, r: usize) -> (&[Int], &[f64]) {
        let (a, b) = (self.rowptr[r] as usize, self.rowptr[r + 1] as usize);
        (&self.cols[a..b], &self.vals[a..b])
    }

    /// (column, value) of row r.
    pub fn row(&self, r: usize) -> impl Iterator<Item = (Int, f64)> + '_ {
        let (a, b) = (self.rowptr[r] as usize, self.rowptr[r + 1] as usize);
        self.cols[a..b].iter().copied().zip(self.vals[a..b].iter().copied())
    }
}

/// A sparse matrix's row r as sorted columns and values, handed to the
/// closure it is given.
pub type RowOf<'a> = &'a mut dyn FnMut(usize, &mut dyn FnMut(&[Int], &[f64]));

/// A sparse matrix as rows of (column, value): the serial matrices of the
/// coupling core and the inf-sup test (kept sorted by [`Rows::add`]), and
/// the glue's rows of a block system being built (appended by
/// [`Rows::push`], sorted and merged once by [`Rows::into_csr`]).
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

    // Requirement: duplicate entries are summed and columns come out sorted.
    #[test]
    fn rows_merge_entries() {
        let mut b = Rows::new(2);
        b.push(1, 5, 1.0);
        b.push(1, 3, 0.5);
        b.push(1, 5, 2.0);
        b.push(0, 2, 7.0);
        let m = b.into_csr();
        assert_eq!(m.rowptr, vec![0, 1, 3]);
        assert_eq!(m.cols, vec![2, 3, 5]);
        assert_eq!(m.vals, vec![7.0, 0.5, 3.0]);
    }

    // Requirement: the join is the blocks' rows, in order, each the sorted
    // union with the glue's row, whatever the rows' lengths (empty ones,
    // rows past both blocks, a glue row that is empty).
    #[test]
    fn joined_rows_are_the_blocks_merged_with_the_glue() {
        let mut k1 = BlockPattern { ptr: vec![0, 2, 3], cols: vec![0, 1, 1] }.into_csr(1, vec![1.0, 2.0, 3.0]);
        k1.map_columns(|c| 2 * c);
        let k2 = LocalCsr { rowptr: vec![0, 0, 2], cols: vec![4, 8], vals: vec![4.0, 5.0] };
        let mut glue = Rows::new(6);
        for (r, c, v) in [(0, 1, 10.0), (0, 9, 11.0), (2, 3, 12.0), (3, 6, 13.0), (3, 2, 14.0), (4, 0, 15.0), (5, 7, 16.0)] {
            glue.push(r, c, v);
        }
        let glue = glue.into_csr();
        let mut m = k1;
        m.append(k2, glue.rows());
        m.merge(&glue);
        assert_eq!(m.rowptr, vec![0, 4, 5, 6, 10, 11, 12]);
        assert_eq!(m.cols, vec![0, 1, 2, 9, 2, 3, 2, 4, 6, 8, 0, 7]);
        assert_eq!(m.vals, vec![1.0, 10.0, 2.0, 11.0, 3.0, 12.0, 14.0, 4.0, 13.0, 5.0, 15.0, 16.0]);
    }

    // Requirement: the merge in place gives the sorted union of both rows,
    // shared columns summed, whatever the rows' lengths (empty ones too).
    #[test]
    fn rows_merged_from_the_back_are_the_sorted_union() {
        let (rowptr, cols, vals) = (vec![0, 2, 2, 5, 6], vec![1, 4, 0, 2, 9, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let add = LocalCsr { rowptr: vec![0, 1, 3, 5, 5], cols: vec![4, 0, 7, 1, 9], vals: vec![10.0, 20.0, 30.0, 40.0, 50.0] };
        let mut row = |r: usize, f: &mut dyn FnMut(&[Int], &[f64])| {
            let (c, v) = add.slices(r);
            f(c, v);
        };
        let mut m = LocalCsr { rowptr, cols, vals };
        m.merge_from_the_back(&mut row);
        let LocalCsr { rowptr, cols, vals } = m;
        assert_eq!(rowptr, vec![0, 2, 4, 8, 9]);
        assert_eq!(cols, vec![1, 4, 0, 7, 0, 1, 2, 9, 3]);
        assert_eq!(vals, vec![1.0, 12.0, 20.0, 30.0, 3.0, 40.0, 4.0, 55.0, 6.0]);
    }
}
