//! The PETSc layer: the only place in femfree with `unsafe`.
//!
//! Owned handles ([`Vector`], [`Matrix`], [`Ksp`], [`IndexSet`]) destroy their
//! PETSc object on `Drop`; every call goes through `chk!`, which turns a
//! `PetscErrorCode` into a [`PetscError`] carrying PETSc's message. All
//! objects live on `PETSC_COMM_WORLD` (the MPI world that rsmpi initialised)
//! unless a `seq` constructor says otherwise. Drop every object before the
//! [`Petsc`] guard: nothing may outlive `PetscFinalize`.
#![allow(unsafe_code)]

pub mod error;
mod is;
mod ksp;
mod log;
mod mat;
mod options;
mod shell;
mod vec;

pub use error::PetscError;
pub use is::IndexSet;
pub use ksp::{Ksp, SolveReport, Subdomain};
pub use log::{Stage, StageGuard};
pub use mat::{MatStats, Matrix, Product};
pub use options::Options;
pub use shell::{Operator, Smoother};
pub use vec::Vector;

use femfree_ffi as ffi;
use std::ffi::{c_char, c_int, CString};

pub type Result<T> = std::result::Result<T, PetscError>;

/// PETSc's integer type (32-bit here; `build.rs` refuses any other).
pub type Int = ffi::PetscInt;

/// PETSc's world communicator.
pub(crate) fn comm_world() -> ffi::MPI_Comm {
    // SAFETY: PETSC_COMM_WORLD is set once by PetscInitialize and only read after.
    unsafe { ffi::PETSC_COMM_WORLD }
}

/// The self communicator, for sequential objects.
pub(crate) fn comm_self() -> ffi::MPI_Comm {
    // SAFETY: RSMPI_COMM_SELF is a constant handle provided by mpi-sys.
    unsafe { ffi::RSMPI_COMM_SELF }
}

/// PETSc is initialised while this guard lives; dropping it finalises PETSc.
pub struct Petsc {
    _not_send: std::marker::PhantomData<*const ()>,
}

impl Petsc {
    /// Initialises PETSc on the MPI world that rsmpi already initialised.
    ///
    /// `args` are handed to PETSc's options database (program name first);
    /// femfree passes the PETSc options from its command line untouched.
    pub fn initialize(args: &[String]) -> Result<Petsc> {
        // PETSc keeps pointers into argv for the life of the process.
        let owned: Vec<CString> = args.iter().map(|a| CString::new(a.as_str()).unwrap_or_else(|_| CString::new("?").unwrap())).collect();
        let ptrs: Vec<*mut c_char> = owned.into_iter().map(|c| c.into_raw()).chain(std::iter::once(std::ptr::null_mut())).collect();
        let argv: &'static mut [*mut c_char] = Box::leak(ptrs.into_boxed_slice());
        let argc: &'static mut c_int = Box::leak(Box::new((argv.len() - 1) as c_int));
        let argv_ptr: &'static mut *mut *mut c_char = Box::leak(Box::new(argv.as_mut_ptr()));
        // SAFETY: MPI is initialised; argc/argv are leaked so they outlive PETSc;
        // this is the only call to PetscInitialize in the process (main owns the guard).
        let code = unsafe { ffi::PetscInitialize(argc, argv_ptr, std::ptr::null(), std::ptr::null()) };
        error::check(code, "PetscInitialize", file!(), line!())?;
        error::install_handler()?;
        Ok(Petsc { _not_send: std::marker::PhantomData })
    }
}

impl Drop for Petsc {
    fn drop(&mut self) {
        // SAFETY: pops the handler `error::install_handler` pushed (its 32 B
        // record would show in -malloc_dump); all PETSc objects are dropped
        // before this guard (module docs).
        unsafe {
            ffi::PetscPopErrorHandler();
            ffi::PetscFinalize();
        }
    }
}

pub(crate) fn cstring(s: &str) -> CString {
    CString::new(s).unwrap_or_else(|_| CString::new(s.replace('\0', "")).expect("NULs removed"))
}

extern "C" {
    /// glibc: returns the heap's free pages to the system.
    fn malloc_trim(pad: usize) -> i32;
}

/// Returns the free pages of the C heap (where Rust's and PETSc's small
/// allocations live) to the system.
pub fn release_free_heap() {
    // SAFETY: malloc_trim only reads and madvises the allocator's own free lists.
    unsafe { malloc_trim(0) };
}
