//! Distributed sparse matrices (MPIAIJ with a block size).
use super::error::chk;
use super::vec::Vector;
use super::{comm_world, Int, Result};
use femfree_ffi as ffi;

/// An owned PETSc `Mat` of type AIJ with block size `bs`.
pub struct Matrix {
    pub(crate) raw: ffi::Mat,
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
    /// A square AIJ matrix built at once from this rank's rows in CSR form:
    /// `rowptr` (local, from 0), sorted global column indices `cols`, values
    /// `vals`. The pattern is exactly the given one; values are copied.
    pub fn aij_from_csr(local: usize, bs: usize, rowptr: &[Int], cols: &[Int], vals: &[f64]) -> Result<Matrix> {
        assert_eq!(rowptr.len(), local + 1, "one row pointer per local row, plus one");
        assert_eq!(cols.len(), vals.len(), "one value per column index");
        assert_eq!(*rowptr.last().unwrap_or(&0) as usize, cols.len(), "rowptr ends at nnz");
        let mut raw: ffi::Mat = std::ptr::null_mut();
        // SAFETY: creates a new Mat; PETSc copies rowptr/cols/vals (sizes
        // asserted above). Only the call matching the type (seq or mpi) acts.
        unsafe {
            chk!(MatCreate(comm_world(), &mut raw))?;
            let m = Matrix { raw };
            let n = local as Int;
            chk!(MatSetSizes(m.raw, n, n, ffi::PETSC_DETERMINE, ffi::PETSC_DETERMINE))?;
            chk!(MatSetBlockSize(m.raw, bs as Int))?;
            chk!(MatSetType(m.raw, ffi::MATAIJ.as_ptr().cast()))?;
            chk!(MatSeqAIJSetPreallocationCSR(m.raw, rowptr.as_ptr(), cols.as_ptr(), vals.as_ptr()))?;
            chk!(MatMPIAIJSetPreallocationCSR(m.raw, rowptr.as_ptr(), cols.as_ptr(), vals.as_ptr()))?;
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

    /// Symmetric elimination of Dirichlet rows (global scalar indices, owned by
    /// this rank): rows and columns zeroed, `diag` on the diagonal, and
    /// `b -= A x` for the columns, `b[rows] = diag·x[rows]`.
    pub fn zero_rows_columns(&mut self, rows: &[Int], diag: f64, x: &Vector, b: &mut Vector) -> Result<()> {
        // SAFETY: all handles valid; rows read during the call (collective).
        unsafe { chk!(MatZeroRowsColumns(self.raw, rows.len() as Int, rows.as_ptr(), diag, x.raw, b.raw)) }
    }

    /// y = A x.
    pub fn mult(&self, x: &Vector, y: &mut Vector) -> Result<()> {
        // SAFETY: handles valid, layouts checked by PETSc.
        unsafe { chk!(MatMult(self.raw, x.raw, y.raw)) }
    }

    /// The diagonal into `d` (same row layout).
    pub fn diagonal(&self, d: &mut Vector) -> Result<()> {
        // SAFETY: handles valid, layouts checked by PETSc.
        unsafe { chk!(MatGetDiagonal(self.raw, d.raw)) }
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

impl Drop for Matrix {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::MatDestroy(&mut self.raw) };
    }
}
