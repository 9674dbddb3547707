//! Index sets.
use super::error::chk;
use super::{comm_self, comm_world, Int, Result};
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

impl IndexSet {
    /// A parallel index set of this rank's (sorted) global indices, copied,
    /// in blocks of `bs`.
    pub fn general(idx: &[Int], bs: usize) -> Result<IndexSet> {
        let mut raw: ffi::IS = std::ptr::null_mut();
        // SAFETY: PETSc copies `idx`; one handle written.
        unsafe {
            chk!(ISCreateGeneral(comm_world(), idx.len() as Int, idx.as_ptr(), ffi::PETSC_COPY_VALUES, &mut raw))?;
            let is = IndexSet { raw };
            chk!(ISSetBlockSize(is.raw, bs as Int))?;
            Ok(is)
        }
    }

    /// A parallel index set: this rank's part of a split, `len` consecutive
    /// global indices from `first`, in blocks of `bs` (the layout of a
    /// [`crate::petsc::Ksp`] field split).
    pub fn stride(first: usize, len: usize, bs: usize) -> Result<IndexSet> {
        let mut raw: ffi::IS = std::ptr::null_mut();
        // SAFETY: creates one IS; the block size divides len (callers' layouts).
        unsafe {
            chk!(ISCreateStride(comm_world(), len as Int, first as Int, 1, &mut raw))?;
            let is = IndexSet { raw };
            chk!(ISSetBlockSize(is.raw, bs as Int))?;
            Ok(is)
        }
    }
}

impl IndexSet {
    /// Attaches the rigid-body modes of the nodes in `coords` (block size =
    /// dimension, this split's layout) as near-null space: PCFIELDSPLIT hands
    /// it to the split's block, where AMG finds it.
    pub fn set_rigid_body_near_null_space(&self, coords: &super::Vector) -> Result<()> {
        let mut nsp: ffi::MatNullSpace = std::ptr::null_mut();
        // SAFETY: the IS takes a reference to nsp, so ours is dropped.
        unsafe {
            chk!(MatNullSpaceCreateRigidBody(coords.raw, &mut nsp))?;
            let r = chk!(PetscObjectCompose(self.raw.cast(), c"nearnullspace".as_ptr(), nsp.cast()));
            ffi::MatNullSpaceDestroy(&mut nsp);
            r
        }
    }
}

impl Drop for IndexSet {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::ISDestroy(&mut self.raw) };
    }
}
