//! Index sets.
use super::error::chk;
use super::{comm_self, Int, Result};
use femfree_ffi as ffi;

/// An owned PETSc `IS`.
pub struct IndexSet {
    pub(crate) raw: ffi::IS,
}

impl IndexSet {
    /// A sequential (this rank's) list of global indices, copied.
    pub fn seq(idx: &[Int]) -> Result<IndexSet> {
        let mut raw: ffi::IS = std::ptr::null_mut();
        // SAFETY: PETSc copies `idx` (PETSC_COPY_VALUES); one handle written.
        unsafe { chk!(ISCreateGeneral(comm_self(), idx.len() as Int, idx.as_ptr(), ffi::PETSC_COPY_VALUES, &mut raw))? };
        Ok(IndexSet { raw })
    }
}

impl Drop for IndexSet {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::ISDestroy(&mut self.raw) };
    }
}
