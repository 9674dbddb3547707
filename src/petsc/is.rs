//! Index sets.
use super::error::chk;
use super::{comm_world, Int, Result};
use femfree_ffi as ffi;

/// An owned PETSc `IS` on the world communicator.
pub struct IndexSet {
    pub(crate) raw: ffi::IS,
}

impl IndexSet {
    /// A blocked index set: block indices `idx`, block size `bs` (copied).
    pub fn block(bs: usize, idx: &[Int]) -> Result<IndexSet> {
        let mut raw: ffi::IS = std::ptr::null_mut();
        // SAFETY: PETSc copies `idx` (PETSC_COPY_VALUES); one handle written.
        unsafe { chk!(ISCreateBlock(comm_world(), bs as Int, idx.len() as Int, idx.as_ptr(), ffi::PETSC_COPY_VALUES, &mut raw))? };
        Ok(IndexSet { raw })
    }
}

impl Drop for IndexSet {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::ISDestroy(&mut self.raw) };
    }
}
