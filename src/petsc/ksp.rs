//! Krylov solvers and their preconditioners.
use std::ffi::CStr;
use std::marker::PhantomData;

use super::error::chk;
use super::mat::Matrix;
use super::vec::Vector;
use super::{comm_world, Int, Result};
use femfree_ffi as ffi;

/// An owned PETSc `KSP` solving with the operator it borrows.
pub struct Ksp<'m> {
    raw: ffi::KSP,
    _op: PhantomData<&'m Matrix>,
}

/// What a solve did; `converged` is false for any negative PETSc reason.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SolveReport {
    pub iterations: usize,
    pub converged: bool,
    pub reason: String,
    pub reason_code: i32,
    pub residual: f64,
    pub ksp_type: String,
    pub pc_type: String,
}

fn owned(s: *const std::os::raw::c_char) -> String {
    if s.is_null() {
        String::new()
    } else {
        // SAFETY: PETSc returns NUL-terminated strings it keeps alive.
        unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned()
    }
}

impl<'m> Ksp<'m> {
    /// A solver for `a` (also the preconditioning matrix), configured from
    /// the options database.
    pub fn new(a: &'m Matrix) -> Result<Ksp<'m>> {
        let mut raw: ffi::KSP = std::ptr::null_mut();
        // SAFETY: creates a KSP; KSPSetOperators takes a reference to the Mat.
        unsafe {
            chk!(KSPCreate(comm_world(), &mut raw))?;
            let k = Ksp { raw, _op: PhantomData };
            chk!(KSPSetOperators(k.raw, a.raw, a.raw))?;
            chk!(KSPSetFromOptions(k.raw))?;
            Ok(k)
        }
    }

    /// Builds the preconditioner (collective); timed apart from the solve.
    pub fn set_up(&mut self) -> Result<()> {
        // SAFETY: valid handle.
        unsafe { chk!(KSPSetUp(self.raw)) }
    }

    /// Solves A x = b, starting from the given x.
    pub fn solve(&mut self, b: &Vector, x: &mut Vector) -> Result<SolveReport> {
        // SAFETY: handles valid; all outputs are plain values or static strings.
        unsafe {
            chk!(KSPSolve(self.raw, b.raw, x.raw))?;
            let mut its: Int = 0;
            chk!(KSPGetIterationNumber(self.raw, &mut its))?;
            let mut reason: ffi::KSPConvergedReason = 0;
            chk!(KSPGetConvergedReason(self.raw, &mut reason))?;
            let mut rs: *const std::os::raw::c_char = std::ptr::null();
            chk!(KSPGetConvergedReasonString(self.raw, &mut rs))?;
            let mut res = 0.0;
            chk!(KSPGetResidualNorm(self.raw, &mut res))?;
            let mut kt: *const std::os::raw::c_char = std::ptr::null();
            chk!(KSPGetType(self.raw, &mut kt))?;
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(self.raw, &mut pc))?;
            let mut pt: *const std::os::raw::c_char = std::ptr::null();
            chk!(PCGetType(pc, &mut pt))?;
            Ok(SolveReport {
                iterations: its as usize,
                converged: reason > 0,
                reason: owned(rs),
                reason_code: reason as i32,
                residual: res,
                ksp_type: owned(kt),
                pc_type: owned(pt),
            })
        }
    }
}

impl Drop for Ksp<'_> {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::KSPDestroy(&mut self.raw) };
    }
}
