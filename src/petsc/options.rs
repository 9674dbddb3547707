//! The PETSc options database.
use super::error::chk;
use super::{cstring, Result};
use femfree_ffi as ffi;

/// Global PETSc options (the database `-ksp_type` and friends are read from).
pub struct Options;

impl Options {
    /// Empties the database: each solve of a study starts from its own
    /// scene's and command line's options only.
    pub fn clear() -> Result<()> {
        // SAFETY: the global database (NULL).
        unsafe { chk!(PetscOptionsClear(std::ptr::null_mut())) }
    }

    /// Inserts options written as on a command line (`-ksp_rtol 1e-8 -pc_type gamg`).
    /// A later insertion of the same option wins.
    pub fn insert(text: &str) -> Result<()> {
        if text.trim().is_empty() {
            return Ok(());
        }
        let c = cstring(text);
        // SAFETY: the global database (NULL) and a NUL-terminated string.
        unsafe { chk!(PetscOptionsInsertString(std::ptr::null_mut(), c.as_ptr())) }
    }
}
