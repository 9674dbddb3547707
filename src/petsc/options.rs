//! The PETSc options database.
use super::error::chk;
use super::ksp::petsc_free;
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

    /// Every option in the database, as PETSc prints them
    /// (`-ksp_type gmres -pc_type fieldsplit …`).
    pub fn all() -> Result<String> {
        let mut p: *mut std::os::raw::c_char = std::ptr::null_mut();
        // SAFETY: the global database (NULL); PETSc allocates a
        // NUL-terminated copy, which is copied here and freed.
        unsafe {
            chk!(PetscOptionsGetAll(std::ptr::null_mut(), &mut p))?;
            let text = std::ffi::CStr::from_ptr(p).to_string_lossy().into_owned();
            petsc_free(p.cast())?;
            Ok(text)
        }
    }
}
