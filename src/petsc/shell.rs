//! A preconditioner written in Rust (PCSHELL), and what it may read of its
//! operator at set-up.
//!
//! The numerics live outside this layer, behind [`Smoother`]: set-up reads
//! rows and dense blocks of the operator through [`Operator`], and each
//! application gets this rank's entries of x and those of the ghost rows it
//! named, and writes this rank's entries of y. The PETSc objects (the ghost
//! scatter, the context) are this module's.
use std::ops::Range;
use std::os::raw::c_void;

use super::error::{chk, PetscError};
use super::is::IndexSet;
use super::{comm_self, comm_world, Int, Result};
use femfree_ffi as ffi;

/// A preconditioner y = B x computed in Rust.
pub trait Smoother {
    /// Reads what it needs of the operator (collective).
    fn set_up(&mut self, op: &Operator) -> Result<()>;
    /// The rows beyond this rank's whose entries of x [`Smoother::apply`]
    /// reads, sorted global indices.
    fn ghosts(&self) -> &[Int];
    /// y on this rank's rows from x on them (`x`) and on the ghost rows
    /// (`ghost`, in the order of [`Smoother::ghosts`]).
    fn apply(&mut self, x: &[f64], ghost: &[f64], y: &mut [f64]);
}

/// The operator of a shell preconditioner, as its set-up may read it.
pub struct Operator {
    raw: ffi::Mat,
}

/// Dense blocks are fetched this many at a time, so that their sparse
/// copies never all exist at once.
const BLOCKS_AT_ONCE: usize = 1024;

impl Operator {
    /// This rank's rows.
    pub fn rows(&self) -> Result<Range<Int>> {
        let (mut lo, mut hi): (Int, Int) = (0, 0);
        // SAFETY: valid handle; two integers written.
        unsafe { chk!(MatGetOwnershipRange(self.raw, &mut lo, &mut hi))? };
        Ok(lo..hi)
    }

    /// Row `g` (one of this rank's): its global columns and values.
    pub fn row(&self, g: Int, f: impl FnOnce(&[Int], &[f64])) -> Result<()> {
        let mut n: Int = 0;
        let (mut cols, mut vals): (*const Int, *const f64) = (std::ptr::null(), std::ptr::null());
        // SAFETY: g is one of this rank's rows; PETSc lends n columns and
        // values until MatRestoreRow, which is called before returning.
        unsafe {
            chk!(MatGetRow(self.raw, g, &mut n, &mut cols, &mut vals))?;
            if n > 0 {
                f(std::slice::from_raw_parts(cols, n as usize), std::slice::from_raw_parts(vals, n as usize));
            } else {
                f(&[], &[]);
            }
            chk!(MatRestoreRow(self.raw, g, &mut n, &mut cols, &mut vals))
        }
    }

    /// The operator's rows `rows` (sorted global indices, any rank's)
    /// against the columns `cols` (sorted global indices): each row given
    /// to `each` as (its index in `rows`, the positions in `cols` of its
    /// entries, their values). Collective.
    pub fn rows_against(&self, rows: &[Int], cols: &[Int], mut each: impl FnMut(usize, &[Int], &[f64])) -> Result<()> {
        self.submatrices(&[(rows, cols)], |_, sub| (0..rows.len()).try_for_each(|k| sub.row(k as Int, |c, v| each(k, c, v))))
    }

    /// The dense square blocks of the operator on `sets` (sorted global
    /// rows, any rank's), each given to `each` as (its index, n × n values
    /// row by row). Collective: every rank calls it, with its own sets.
    pub fn blocks<S: AsRef<[Int]>>(&self, sets: &[S], mut each: impl FnMut(usize, &[f64])) -> Result<()> {
        // the ranks take as many rounds as the rank with the most sets; a
        // rank that fails goes on taking its rounds, with no sets, so
        // that no rank waits for it, and reports its first error after
        let chunks = sets.len().div_ceil(BLOCKS_AT_ONCE) as Int;
        let (local, mut global) = ([chunks, chunks], [0 as Int; 2]);
        let mut comm = comm_world();
        // SAFETY: valid handle (a Mat is a PetscObject); two integers
        // read, two written (the global min and max).
        unsafe {
            chk!(PetscObjectGetComm(self.raw as ffi::PetscObject, &mut comm))?;
            chk!(PetscGlobalMinMaxInt(comm, local.as_ptr(), global.as_mut_ptr()))?;
        }
        let mut dense = Vec::new();
        let mut failed: Option<PetscError> = None;
        for round in 0..global[1] as usize {
            let lo = (round * BLOCKS_AT_ONCE).min(sets.len());
            let hi = if failed.is_some() { lo } else { (lo + BLOCKS_AT_ONCE).min(sets.len()) };
            let pairs: Vec<(&[Int], &[Int])> = sets[lo..hi].iter().map(|s| (s.as_ref(), s.as_ref())).collect();
            let read = self.submatrices(&pairs, |k, sub| {
                let n = pairs[k].0.len();
                dense.clear();
                dense.resize(n * n, 0.0);
                for r in 0..n {
                    sub.row(r as Int, |cols, vals| {
                        for (&c, &v) in cols.iter().zip(vals) {
                            dense[r * n + c as usize] = v;
                        }
                    })?;
                }
                each(lo + k, &dense);
                Ok(())
            });
            if let Err(e) = read {
                failed.get_or_insert(e);
            }
        }
        failed.map_or(Ok(()), Err)
    }

    /// The sequential submatrices of the operator on (rows, columns) pairs
    /// (sorted global indices), each given to `read` with its index, then
    /// freed. Collective: one `MatCreateSubMatrices`, whatever fails.
    fn submatrices(&self, pairs: &[(&[Int], &[Int])], mut read: impl FnMut(usize, &Operator) -> Result<()>) -> Result<()> {
        let sets = |cols: bool| pairs.iter().map(|p| IndexSet::seq(if cols { p.1 } else { p.0 })).collect::<Result<Vec<_>>>();
        // a rank that cannot make its index sets still takes part, with none
        let ((rows, cols), failed) = match (sets(false), sets(true)) {
            (Ok(r), Ok(c)) => ((r, c), None),
            (Err(e), _) | (_, Err(e)) => ((Vec::new(), Vec::new()), Some(e)),
        };
        let r: Vec<ffi::IS> = rows.iter().map(|s| s.raw).collect();
        let c: Vec<ffi::IS> = cols.iter().map(|s| s.raw).collect();
        let mut subs: *mut ffi::Mat = std::ptr::null_mut();
        // SAFETY: valid handles; PETSc returns an array of r.len()
        // sequential matrices, lent to `read` and destroyed here whatever
        // it returns.
        unsafe {
            chk!(MatCreateSubMatrices(self.raw, r.len() as Int, r.as_ptr(), c.as_ptr(), ffi::MAT_INITIAL_MATRIX, &mut subs))?;
            let read = (0..r.len()).try_for_each(|k| read(k, &Operator { raw: *subs.add(k) }));
            let freed = chk!(MatDestroySubMatrices(r.len() as Int, &mut subs));
            failed.map_or(read, Err).and(freed)
        }
    }
}

/// The context of a shell PC: the smoother and its ghost scatter.
struct Shell {
    smoother: Box<dyn Smoother>,
    ghost: ffi::Vec,
    scatter: ffi::VecScatter,
}

impl Shell {
    /// Frees the ghost scatter and its vector.
    ///
    /// # Safety
    /// The handles are null or PETSc objects this context made.
    unsafe fn free_scatter(&mut self) -> Result<()> {
        // SAFETY: as the function's contract says; destroy nulls them.
        unsafe {
            chk!(VecScatterDestroy(&mut self.scatter))?;
            chk!(VecDestroy(&mut self.ghost))
        }
    }
}

/// The context a PC of ours holds.
///
/// # Safety
/// `pc` is a shell PC that [`install`] set up.
unsafe fn shell<'a>(pc: ffi::PC) -> std::result::Result<&'a mut Shell, PetscError> {
    let mut ctx: *mut Shell = std::ptr::null_mut();
    // SAFETY: the context is the Box that `install` leaked, alive until
    // the PC's destroy callback.
    unsafe {
        chk!(PCShellGetContext(pc, (&mut ctx as *mut *mut Shell).cast()))?;
        if ctx.is_null() {
            return Err(own_error(ffi::PETSC_ERR_ARG_WRONGSTATE, "PCShellGetContext", "a shell PC without femfree's context"));
        }
        Ok(&mut *ctx)
    }
}

/// Runs a callback's body and returns PETSc's code: 0, the error's code
/// (its message recorded again for the caller's `chk!`), or PETSC_ERR_LIB
/// for a panic, which must not cross into PETSc.
fn guarded(body: impl FnOnce() -> Result<()>) -> ffi::PetscErrorCode {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)) {
        Ok(Ok(())) => 0,
        Ok(Err(e)) => {
            super::error::record_message(format!("{} (in {} at {}:{})", e.message, e.call, e.file, e.line));
            e.code
        }
        Err(p) => {
            let what = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default();
            super::error::record_message(format!("femfree's shell preconditioner failed: {what}"));
            ffi::PETSC_ERR_LIB as ffi::PetscErrorCode
        }
    }
}

/// An error of this module's own making.
fn own_error(code: u32, call: &'static str, message: &str) -> PetscError {
    PetscError { code: code as i32, call, file: file!(), line: line!(), message: message.to_string() }
}

unsafe extern "C" fn set_up(pc: ffi::PC) -> ffi::PetscErrorCode {
    // SAFETY: PETSc calls this on a PC that `install` made a shell of; the
    // operator is valid during the call; the ghost vector and scatter are
    // made here and freed by free_scatter.
    guarded(|| unsafe {
        let s = shell(pc)?;
        let (mut a, mut p): (ffi::Mat, ffi::Mat) = (std::ptr::null_mut(), std::ptr::null_mut());
        chk!(PCGetOperators(pc, &mut a, &mut p))?;
        let op = Operator { raw: p };
        s.smoother.set_up(&op)?;
        s.free_scatter()?;
        let ghosts = s.smoother.ghosts();
        let is = IndexSet::seq(ghosts)?;
        chk!(VecCreateSeq(comm_self(), ghosts.len() as Int, &mut s.ghost))?;
        let mut x: ffi::Vec = std::ptr::null_mut();
        chk!(MatCreateVecs(p, &mut x, std::ptr::null_mut()))?;
        let made = chk!(VecScatterCreate(x, is.raw, s.ghost, std::ptr::null_mut(), &mut s.scatter));
        chk!(VecDestroy(&mut x))?;
        made
    })
}

unsafe extern "C" fn apply(pc: ffi::PC, x: ffi::Vec, y: ffi::Vec) -> ffi::PetscErrorCode {
    // SAFETY: a PC of ours, set up (its scatter made); x and y are this
    // PC's vectors of the operator's layout; the arrays are lent by PETSc
    // between Get and Restore, and their lengths are the local sizes.
    guarded(|| unsafe {
        let s = shell(pc)?;
        if s.scatter.is_null() {
            return Err(own_error(ffi::PETSC_ERR_ARG_WRONGSTATE, "PCApply", "the patch sweep is applied before it was set up"));
        }
        chk!(VecScatterBegin(s.scatter, x, s.ghost, ffi::INSERT_VALUES, ffi::SCATTER_FORWARD))?;
        chk!(VecScatterEnd(s.scatter, x, s.ghost, ffi::INSERT_VALUES, ffi::SCATTER_FORWARD))?;
        let (mut n, mut ng): (Int, Int) = (0, 0);
        chk!(VecGetLocalSize(x, &mut n))?;
        chk!(VecGetLocalSize(s.ghost, &mut ng))?;
        let (mut xa, mut ga, mut ya): (*const f64, *const f64, *mut f64) = (std::ptr::null(), std::ptr::null(), std::ptr::null_mut());
        chk!(VecGetArrayRead(x, &mut xa))?;
        chk!(VecGetArrayRead(s.ghost, &mut ga))?;
        chk!(VecGetArray(y, &mut ya))?;
        let part = |p: *const f64, n: Int| if n > 0 { std::slice::from_raw_parts(p, n as usize) } else { &[] };
        let yy = if n > 0 { std::slice::from_raw_parts_mut(ya, n as usize) } else { &mut [] };
        s.smoother.apply(part(xa, n), part(ga, ng), yy);
        chk!(VecRestoreArray(y, &mut ya))?;
        chk!(VecRestoreArrayRead(s.ghost, &mut ga))?;
        chk!(VecRestoreArrayRead(x, &mut xa))
    })
}

unsafe extern "C" fn destroy(pc: ffi::PC) -> ffi::PetscErrorCode {
    // SAFETY: a PC of ours: its context is the Box `install` leaked, taken
    // back here once.
    guarded(|| unsafe {
        let s = shell(pc)?;
        let mut b = Box::from_raw(s as *mut Shell);
        b.free_scatter()
    })
}

/// Makes `pc` a shell PC applying `smoother` (named `name` in -ksp_view).
///
/// # Safety
/// `pc` is a valid PC handle whose type may still be set.
pub(crate) unsafe fn install(pc: ffi::PC, name: &str, smoother: Box<dyn Smoother>) -> Result<()> {
    let ctx = Box::into_raw(Box::new(Shell { smoother, ghost: std::ptr::null_mut(), scatter: std::ptr::null_mut() }));
    let name = super::cstring(name);
    // SAFETY: as the contract says; the context is freed by `destroy`,
    // which PETSc calls when the PC is destroyed; the name is copied.
    unsafe {
        chk!(PCSetType(pc, ffi::PCSHELL.as_ptr().cast()))?;
        chk!(PCShellSetContext(pc, ctx.cast::<c_void>()))?;
        chk!(PCShellSetDestroy(pc, Some(destroy)))?;
        chk!(PCShellSetSetUp(pc, Some(set_up)))?;
        chk!(PCShellSetApply(pc, Some(apply)))?;
        chk!(PCShellSetName(pc, name.as_ptr()))
    }
}
