//! Distributed sparse matrices (MPIAIJ with a block size).
use super::error::chk;
use super::vec::Vector;
use super::{comm_world, Int, Result};
use femfree_ffi as ffi;

/// An owned PETSc `Mat` of type AIJ with block size `bs`.
pub struct Matrix {
    pub(crate) raw: ffi::Mat,
    /// CSR arrays PETSc works on in place (see [`Matrix::aij_in_place`]);
    /// dropped after `MatDestroy` (fields drop after `Drop::drop`), and
    /// shared with a transpose made of this matrix ([`Matrix::transpose`]).
    _storage: Option<std::rc::Rc<CsrStorage>>,
    /// The blocks a MatNest made by [`Matrix::nest`] references, whose
    /// in-place storage must outlive it (dropped after `MatDestroy` too).
    _blocks: Vec<Matrix>,
}

/// The diagonal ("d") and off-diagonal ("o") CSR blocks of this rank's rows.
struct CsrStorage {
    di: Vec<Int>,
    dj: Vec<Int>,
    da: Vec<f64>,
    oi: Vec<Int>,
    oj: Vec<Int>,
    oa: Vec<f64>,
}

/// Storage figures of an assembled matrix, summed over ranks.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct MatStats {
    pub nnz: f64,
    pub nnz_allocated: f64,
    pub mallocs: f64,
    pub memory_bytes: f64,
}

impl Matrix {
    /// A square AIJ matrix on this rank's rows given in CSR form: `rowptr`
    /// (local, from 0), sorted global column indices `cols`, values `vals`;
    /// `first` is the global index of the first local row. PETSc works on the
    /// arrays in place, without a copy (`MatCreateSeqAIJWithArrays` on one
    /// rank; on several, `MatCreateMPIAIJWithSplitArrays` after splitting the
    /// rows into their diagonal and off-diagonal blocks). The pattern is
    /// exactly the given one.
    pub fn aij_in_place(first: usize, bs: usize, rowptr: Vec<Int>, cols: Vec<Int>, vals: Vec<f64>) -> Result<Matrix> {
        let local = rowptr.len() - 1;
        Matrix::aij_rect_in_place(first..first + local, bs, rowptr, cols, vals)
    }

    /// A rectangular AIJ matrix, as [`Matrix::aij_in_place`]: this rank's
    /// rows (the ranks' rows follow each other), and its columns `own_cols`
    /// (the diagonal block's; the ranks' ranges follow each other too).
    pub fn aij_rect_in_place(
        own_cols: std::ops::Range<usize>,
        bs: usize,
        rowptr: Vec<Int>,
        cols: Vec<Int>,
        vals: Vec<f64>,
    ) -> Result<Matrix> {
        let local = rowptr.len() - 1;
        assert_eq!(cols.len(), vals.len(), "one value per column index");
        assert_eq!(*rowptr.last().unwrap_or(&0) as usize, cols.len(), "rowptr ends at nnz");
        let mut size = 0;
        // SAFETY: writes the communicator size.
        unsafe { ffi::MPI_Comm_size(comm_world(), &mut size) };
        let (lo, hi) = (own_cols.start as Int, own_cols.end as Int);
        let st = if size == 1 {
            CsrStorage { di: rowptr, dj: cols, da: vals, oi: Vec::new(), oj: Vec::new(), oa: Vec::new() }
        } else {
            // split in place: the diagonal block's entries move forward in
            // the given arrays (never past where they are read), the few
            // off-diagonal ones (columns of other ranks) go to their own
            let (mut di, mut dj, mut da) = (rowptr, cols, vals);
            let (mut oi, mut oj, mut oa) = (Vec::with_capacity(local + 1), Vec::new(), Vec::new());
            oi.push(0);
            let (mut w, mut start) = (0, 0);
            for r in 0..local {
                let end = di[r + 1] as usize;
                for k in start..end {
                    let c = dj[k];
                    if (lo..hi).contains(&c) {
                        dj[w] = c - lo;
                        da[w] = da[k];
                        w += 1;
                    } else {
                        oj.push(c);
                        oa.push(da[k]);
                    }
                }
                di[r + 1] = w as Int;
                oi.push(oj.len() as Int);
                start = end;
            }
            dj.truncate(w);
            da.truncate(w);
            CsrStorage { di, dj, da, oi, oj, oa }
        };
        let mut st = Box::new(st);
        let mut raw: ffi::Mat = std::ptr::null_mut();
        let (m, n) = (local as Int, own_cols.len() as Int);
        // SAFETY: PETSc keeps pointers into the boxed arrays, which live in
        // the returned Matrix until after MatDestroy and are never touched
        // from Rust again; their lengths match the row pointers (built above).
        unsafe {
            if size == 1 {
                chk!(MatCreateSeqAIJWithArrays(comm_world(), m, n, st.di.as_mut_ptr(), st.dj.as_mut_ptr(), st.da.as_mut_ptr(), &mut raw))?;
            } else {
                chk!(MatCreateMPIAIJWithSplitArrays(
                    comm_world(),
                    m,
                    n,
                    ffi::PETSC_DETERMINE,
                    ffi::PETSC_DETERMINE,
                    st.di.as_mut_ptr(),
                    st.dj.as_mut_ptr(),
                    st.da.as_mut_ptr(),
                    st.oi.as_mut_ptr(),
                    st.oj.as_mut_ptr(),
                    st.oa.as_mut_ptr(),
                    &mut raw
                ))?;
            }
            let m = Matrix { raw, _storage: Some(std::rc::Rc::from(st)), _blocks: Vec::new() };
            chk!(MatSetBlockSize(m.raw, bs as Int))?;
            chk!(MatSetOption(m.raw, ffi::MAT_NEW_NONZERO_ALLOCATION_ERR, ffi::PETSC_TRUE))?;
            Ok(m)
        }
    }

    /// Final assembly (collective).
    pub fn assemble(&mut self) -> Result<()> {
        // SAFETY: valid handle; Begin/End paired.
        unsafe {
            chk!(MatAssemblyBegin(self.raw, ffi::MAT_FINAL_ASSEMBLY))?;
            chk!(MatAssemblyEnd(self.raw, ffi::MAT_FINAL_ASSEMBLY))
        }
    }

    /// y = A x.
    pub fn mult(&self, x: &Vector, y: &mut Vector) -> Result<()> {
        // SAFETY: handles valid, layouts checked by PETSc.
        unsafe { chk!(MatMult(self.raw, x.raw, y.raw)) }
    }

    /// y = Aᵀ x.
    pub fn mult_transpose(&self, x: &Vector, y: &mut Vector) -> Result<()> {
        // SAFETY: handles valid, layouts checked by PETSc.
        unsafe { chk!(MatMultTranspose(self.raw, x.raw, y.raw)) }
    }

    /// The product `mats[n−1] ⋯ mats[1] mats[0]`, applied without being
    /// formed (MATCOMPOSITE, multiplicative; collective): each product by
    /// one matrix after the other. PETSc references the matrices, which
    /// must outlive the product (their in-place arrays are Rust's): the
    /// borrow says so.
    pub fn product<'a>(mats: &[&'a Matrix]) -> Result<Product<'a>> {
        let raws: Vec<ffi::Mat> = mats.iter().map(|m| m.raw).collect();
        let mut raw: ffi::Mat = std::ptr::null_mut();
        // SAFETY: valid handles whose layouts chain (PETSc checks); the
        // composite takes a reference to each, and the borrow keeps their
        // storage alive for as long as it lives.
        unsafe {
            chk!(MatCreateComposite(comm_world(), raws.len() as Int, raws.as_ptr(), &mut raw))?;
            let m = Matrix::owned(raw);
            chk!(MatCompositeSetType(m.raw, ffi::MAT_COMPOSITE_MULTIPLICATIVE))?;
            chk!(MatAssemblyBegin(m.raw, ffi::MAT_FINAL_ASSEMBLY))?;
            chk!(MatAssemblyEnd(m.raw, ffi::MAT_FINAL_ASSEMBLY))?;
            Ok(Product { m, _of: std::marker::PhantomData })
        }
    }

    /// Hands global row `g` (one of this rank's) to `f` as global columns
    /// and values (MatGetRow): sorted for AIJ, hypre's order (the diagonal
    /// first) for MATHYPRE.
    pub fn with_row<R>(&self, g: usize, f: impl FnOnce(&[Int], &[f64]) -> R) -> Result<R> {
        let (mut n, mut cols, mut vals): (Int, *const Int, *const f64) = (0, std::ptr::null(), std::ptr::null());
        // SAFETY: a local row of an assembled matrix with MatGetRow (AIJ or
        // MATHYPRE); PETSc's arrays
        // hold n entries until MatRestoreRow, after `f` has read them.
        unsafe {
            chk!(MatGetRow(self.raw, g as Int, &mut n, &mut cols, &mut vals))?;
            let r = if n == 0 {
                f(&[], &[])
            } else {
                f(std::slice::from_raw_parts(cols, n as usize), std::slice::from_raw_parts(vals, n as usize))
            };
            chk!(MatRestoreRow(self.raw, g as Int, &mut n, &mut cols, &mut vals))?;
            Ok(r)
        }
    }

    /// Pᵀ A P, a new matrix (MatPtAP; collective): A square, P's rows
    /// laid out as A's columns. `fill` is PETSc's guess of the product's
    /// nonzeros over A's and P's. AIJ for an AIJ P; for a MATHYPRE P,
    /// hypre's product, kept as hypre's own matrix (no copy) under the
    /// option `-matptap_hypre_outtype hypre`, as AIJ otherwise.
    pub fn ptap(&self, p: &Matrix, fill: f64) -> Result<Matrix> {
        let mut raw: ffi::Mat = std::ptr::null_mut();
        // SAFETY: both handles valid and assembled; the product is a new
        // matrix that PETSc owns the storage of.
        unsafe { chk!(MatPtAP(self.raw, p.raw, ffi::MAT_INITIAL_MATRIX, fill, &mut raw))? };
        Ok(Matrix::owned(raw))
    }

    /// Attaches the rigid-body modes of the nodes in `coords` (block size =
    /// dimension, same layout as the rows) as near-null space for AMG.
    pub fn set_rigid_body_near_null_space(&mut self, coords: &Vector) -> Result<()> {
        let mut nsp: ffi::MatNullSpace = std::ptr::null_mut();
        // SAFETY: the Mat takes a reference to nsp, so our reference is dropped.
        unsafe {
            chk!(MatNullSpaceCreateRigidBody(coords.raw, &mut nsp))?;
            let r = chk!(MatSetNearNullSpace(self.raw, nsp));
            ffi::MatNullSpaceDestroy(&mut nsp);
            r
        }
    }

    /// A matrix PETSc made and owns the storage of.
    fn owned(raw: ffi::Mat) -> Matrix {
        Matrix { raw, _storage: None, _blocks: Vec::new() }
    }

    /// Rows scaled: A ← diag(l) A.
    pub fn scale_rows(&mut self, l: &Vector) -> Result<()> {
        // SAFETY: handles valid; a null right vector means no column scaling.
        unsafe { chk!(MatDiagonalScale(self.raw, l.raw, std::ptr::null_mut())) }
    }

    /// Rows and columns scaled: A ← diag(l) A diag(l).
    pub fn scale_rows_columns(&mut self, l: &Vector) -> Result<()> {
        // SAFETY: handles valid; the same vector scales both sides.
        unsafe { chk!(MatDiagonalScale(self.raw, l.raw, l.raw)) }
    }

    /// The 2×2 block matrix [a00 a01; a10 a11] (MatNest; a missing block is
    /// zero). Each rank's rows are its rows of block row 0, then of block row
    /// 1: the layout of the monolithic matrix. PETSc references the blocks,
    /// and the nest owns them (ours in place among them), so they live as
    /// long as it does.
    pub fn nest(blocks: [[Option<Matrix>; 2]; 2]) -> Result<Matrix> {
        let mats: Vec<ffi::Mat> = blocks.iter().flatten().map(|b| b.as_ref().map_or(std::ptr::null_mut(), |m| m.raw)).collect();
        let mut raw: ffi::Mat = std::ptr::null_mut();
        // SAFETY: four handles (or null) in row-major order; null IS lists
        // make the contiguous per-rank layout; the blocks are kept in the
        // returned Matrix, dropped after its MatDestroy.
        unsafe { chk!(MatCreateNest(comm_world(), 2, std::ptr::null(), 2, std::ptr::null(), mats.as_ptr(), &mut raw))? };
        let mut m = Matrix::owned(raw);
        m._blocks = blocks.into_iter().flatten().flatten().collect();
        Ok(m)
    }

    /// Mᵀ, applied without being formed (MATTRANSPOSEVIRTUAL: products by
    /// MatMultTranspose of this matrix). It references this matrix, whose
    /// in-place arrays it shares, so either may be dropped first. For an
    /// AIJ matrix (not a nest).
    pub fn transpose(&self) -> Result<Matrix> {
        assert!(self._blocks.is_empty(), "the transpose of an AIJ matrix");
        let mut raw: ffi::Mat = std::ptr::null_mut();
        // SAFETY: handle valid; PETSc takes a reference to it, and the
        // arrays it works on are kept alive by the shared storage.
        unsafe { chk!(MatCreateTranspose(self.raw, &mut raw))? };
        Ok(Matrix { raw, _storage: self._storage.clone(), _blocks: Vec::new() })
    }

    /// The same operator as one AIJ matrix (collective).
    pub fn to_aij(&self) -> Result<Matrix> {
        let mut raw: ffi::Mat = std::ptr::null_mut();
        // SAFETY: handle valid; MATAIJ is a NUL-terminated static string.
        unsafe { chk!(MatConvert(self.raw, ffi::MATAIJ.as_ptr().cast(), ffi::MAT_INITIAL_MATRIX, &mut raw))? };
        Ok(Matrix::owned(raw))
    }

    /// The same operator as hypre's ParCSR matrix (MATHYPRE; collective),
    /// this one dropped: PCHYPRE then uses it as it is, where it would
    /// otherwise keep a converted copy beside the AIJ matrix. The block
    /// size (BoomerAMG's nodal coarsening) is kept. One that is already
    /// hypre's is returned as it is.
    pub fn into_hypre(self) -> Result<Matrix> {
        if self.is_hypre()? {
            return Ok(self);
        }
        let (mut raw, mut bs): (ffi::Mat, Int) = (std::ptr::null_mut(), 0);
        // SAFETY: handle valid; MATHYPRE is a NUL-terminated static string;
        // the new matrix holds copies, so `self` may be dropped after.
        unsafe {
            chk!(MatGetBlockSize(self.raw, &mut bs))?;
            chk!(MatConvert(self.raw, ffi::MATHYPRE.as_ptr().cast(), ffi::MAT_INITIAL_MATRIX, &mut raw))?;
        }
        let mut m = Matrix::owned(raw);
        m.set_block_size(bs as usize)?;
        Ok(m)
    }

    /// Whether this is hypre's own matrix (MATHYPRE).
    pub fn is_hypre(&self) -> Result<bool> {
        let mut same = ffi::PETSC_FALSE;
        // SAFETY: handle valid (a Mat is a PetscObject); MATHYPRE is a
        // NUL-terminated static string; writes one PetscBool.
        unsafe { chk!(PetscObjectTypeCompare(self.raw as ffi::PetscObject, ffi::MATHYPRE.as_ptr().cast(), &mut same))? };
        Ok(same == ffi::PETSC_TRUE)
    }

    /// The nonzeros of this rank's rows, counted row by row (MatGetRow:
    /// for a matrix without MatGetInfo, such as MATHYPRE).
    pub fn local_nnz_by_rows(&self) -> Result<usize> {
        let mut n = 0;
        for r in self.row_range()? {
            n += self.with_row(r, |cols, _| cols.len())?;
        }
        Ok(n)
    }

    /// This rank's rows, as global row indices.
    pub fn row_range(&self) -> Result<std::ops::Range<usize>> {
        let (mut lo, mut hi) = (0, 0);
        // SAFETY: valid handle; writes the ownership range.
        unsafe { chk!(MatGetOwnershipRange(self.raw, &mut lo, &mut hi))? };
        Ok(lo as usize..hi as usize)
    }

    /// Sets the block size (rows and columns).
    pub fn set_block_size(&mut self, bs: usize) -> Result<()> {
        // SAFETY: valid handle.
        unsafe { chk!(MatSetBlockSize(self.raw, bs as Int)) }
    }

    /// Storage statistics summed over ranks (collective).
    pub fn stats(&self) -> Result<MatStats> {
        let mut info = std::mem::MaybeUninit::<ffi::MatInfo>::zeroed();
        // SAFETY: MatGetInfo fills the whole struct.
        let info = unsafe {
            chk!(MatGetInfo(self.raw, ffi::MAT_GLOBAL_SUM, info.as_mut_ptr()))?;
            info.assume_init()
        };
        Ok(MatStats { nnz: info.nz_used, nnz_allocated: info.nz_allocated, mallocs: info.mallocs, memory_bytes: info.memory })
    }
}

/// A product of matrices it borrows ([`Matrix::product`]): the matrix is
/// lent, never given, so that it cannot outlive them.
pub struct Product<'a> {
    m: Matrix,
    _of: std::marker::PhantomData<&'a Matrix>,
}

impl Product<'_> {
    /// The product, as an operator.
    pub fn matrix(&self) -> &Matrix {
        &self.m
    }
}

impl Drop for Matrix {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::MatDestroy(&mut self.raw) };
    }
}
