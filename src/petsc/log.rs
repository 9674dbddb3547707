//! Log stages, so `-log_view` reports femfree's phases by name.
use super::error::chk;
use super::{cstring, Result};
use femfree_ffi as ffi;

/// A registered PETSc log stage.
#[derive(Clone, Copy, Debug)]
pub struct Stage(ffi::PetscLogStage);

impl Stage {
    /// Registers a stage, or finds it when an earlier run of this process
    /// (a study) registered it (collective; same order on every rank).
    pub fn register(name: &str) -> Result<Stage> {
        let c = cstring(name);
        let mut s: ffi::PetscLogStage = -1;
        // SAFETY: PETSc copies the name; one int written each call.
        unsafe {
            chk!(PetscLogStageGetId(c.as_ptr(), &mut s))?;
            if s < 0 {
                chk!(PetscLogStageRegister(c.as_ptr(), &mut s))?;
            }
        }
        Ok(Stage(s))
    }

    /// Enters the stage until the guard is dropped.
    pub fn enter(self) -> Result<StageGuard> {
        // SAFETY: the stage was registered.
        unsafe { chk!(PetscLogStagePush(self.0))? };
        Ok(StageGuard(()))
    }
}

/// Leaves its stage when dropped.
pub struct StageGuard(());

impl Drop for StageGuard {
    fn drop(&mut self) {
        // SAFETY: pairs the push in `Stage::enter`.
        unsafe { ffi::PetscLogStagePop() };
    }
}
