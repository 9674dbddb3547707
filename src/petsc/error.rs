//! One checked path from `PetscErrorCode` to [`PetscError`].
//!
//! PETSc reports an error by calling the error handler at every level of its
//! traceback. `install_handler` replaces PETSc's printing handler by one that
//! records the first (innermost) message, so `check` can return it as data.
use std::cell::RefCell;
use std::ffi::CStr;
use std::os::raw::{c_char, c_int, c_void};

use femfree_ffi as ffi;

/// A failed PETSc call, with PETSc's own message.
#[derive(Debug, Clone, thiserror::Error)]
#[error("PETSc error {code} in {call} (at {file}:{line}): {message}")]
pub struct PetscError {
    pub code: i32,
    pub call: &'static str,
    pub file: &'static str,
    pub line: u32,
    pub message: String,
}

thread_local! {
    static LAST: RefCell<Option<String>> = const { RefCell::new(None) };
}

unsafe extern "C" fn record(
    _comm: ffi::MPI_Comm,
    line: c_int,
    fun: *const c_char,
    file: *const c_char,
    n: ffi::PetscErrorCode,
    p: ffi::PetscErrorType,
    mess: *const c_char,
    _ctx: *mut c_void,
) -> ffi::PetscErrorCode {
    let text = |s: *const c_char| {
        if s.is_null() {
            String::new()
        } else {
            // SAFETY: PETSc passes NUL-terminated strings that live for this call.
            unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned()
        }
    };
    if p == ffi::PETSC_ERROR_INITIAL {
        let mut msg = text(mess);
        if msg.is_empty() {
            let mut generic: *const c_char = std::ptr::null();
            // SAFETY: PetscErrorMessage writes a pointer to a static string.
            unsafe { ffi::PetscErrorMessage(n, &mut generic, std::ptr::null_mut()) };
            msg = text(generic);
        }
        let msg = msg.split_whitespace().collect::<Vec<_>>().join(" ");
        let msg = format!("{msg} [{} in {}:{}]", text(fun), text(file), line);
        LAST.with(|l| *l.borrow_mut() = Some(msg));
    }
    n
}

/// Makes PETSc report errors through `check` instead of printing them.
pub(crate) fn install_handler() -> Result<(), PetscError> {
    // SAFETY: `record` has the signature PETSc expects and keeps no context.
    let code = unsafe { ffi::PetscPushErrorHandler(Some(record), std::ptr::null_mut()) };
    check(code, "PetscPushErrorHandler", file!(), line!())
}

/// Records `message` as the one the next failed call reports: for an error
/// that a callback of ours hands back to PETSc, whose traceback records no
/// message of its own.
pub(crate) fn record_message(message: String) {
    LAST.with(|l| *l.borrow_mut() = Some(message));
}

/// Turns a PETSc return code into a `Result`, taking PETSc's recorded message.
pub(crate) fn check(code: ffi::PetscErrorCode, call: &'static str, file: &'static str, line: u32) -> Result<(), PetscError> {
    if code == 0 {
        return Ok(());
    }
    let message = LAST.with(|l| l.borrow_mut().take()).unwrap_or_else(|| "no message recorded".to_string());
    Err(PetscError { code, call, file, line, message })
}

/// `chk!(ffi::VecCreate(comm, &mut v))` calls PETSc and returns its error.
macro_rules! chk {
    ($f:ident ( $($arg:expr),* $(,)? )) => {
        $crate::petsc::error::check(ffi::$f($($arg),*), stringify!($f), file!(), line!())
    };
}
pub(crate) use chk;
