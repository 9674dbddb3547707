//! Krylov solvers and their preconditioners.
use std::ffi::CStr;
use std::marker::PhantomData;

use super::error::chk;
use super::is::IndexSet;
use super::mat::Matrix;
use super::shell::Smoother;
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
    /// The extreme singular values of the preconditioned operator, from the
    /// Krylov solver's Hessenberg (GMRES) or Lanczos (CG) matrix; None for
    /// solvers that give no estimate (preonly).
    pub sigma: Option<(f64, f64)>,
}

impl SolveReport {
    /// σ_max/σ_min of the preconditioned operator (an estimate, from the
    /// Krylov space of the solve).
    pub fn condition(&self) -> Option<f64> {
        self.sigma.filter(|s| s.0 > 0.0 && s.1 > 0.0).map(|(lo, hi)| hi / lo)
    }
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
        Ksp::with_pre(a, a)
    }

    /// A solver of `a` whose preconditioner is built from `p`, configured
    /// from the options database (collective).
    pub fn with_pre(a: &'m Matrix, p: &'m Matrix) -> Result<Ksp<'m>> {
        let mut raw: ffi::KSP = std::ptr::null_mut();
        // SAFETY: creates a KSP; KSPSetOperators takes a reference to both Mats.
        unsafe {
            chk!(KSPCreate(comm_world(), &mut raw))?;
            let k = Ksp { raw, _op: PhantomData };
            chk!(KSPSetOperators(k.raw, a.raw, p.raw))?;
            chk!(KSPSetFromOptions(k.raw))?;
            // before KSPSetUp: GMRES keeps its Hessenberg matrix, CG its
            // Lanczos coefficients, for the condition estimate of the report
            chk!(KSPSetComputeSingularValues(k.raw, ffi::PETSC_TRUE))?;
            Ok(k)
        }
    }

    /// A solver for a 2×2 saddle point `a`: if the options make the PC a
    /// PCFIELDSPLIT, its splits are the two named index sets, and
    /// `schur_pre` is the matrix the Schur complement's preconditioner is
    /// built from (PC_FIELDSPLIT_SCHUR_PRE_USER).
    pub fn saddle(a: &'m Matrix, splits: [(&str, &IndexSet); 2], schur_pre: &'m Matrix) -> Result<Ksp<'m>> {
        let k = Ksp::new(a)?;
        // SAFETY: valid handles; the PC references the ISs and the matrix;
        // on a PC that is not a fieldsplit these calls do nothing.
        unsafe {
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(k.raw, &mut pc))?;
            for (name, is) in splits {
                let n = super::cstring(name);
                chk!(PCFieldSplitSetIS(pc, n.as_ptr(), is.raw))?;
            }
            chk!(PCFieldSplitSetSchurPre(pc, ffi::PC_FIELDSPLIT_SCHUR_PRE_USER, schur_pre.raw))?;
        }
        Ok(k)
    }

    /// After [`Ksp::set_up`]: if split `which`'s preconditioner is itself a
    /// PCFIELDSPLIT (from the options), gives it the two named index sets, in
    /// the numbering of that split. Returns whether it did.
    pub fn nest_splits(&mut self, which: usize, splits: [(&str, &IndexSet); 2]) -> Result<bool> {
        // SAFETY: valid handles; the sub-KSP array is freed as in
        // split_iterations; the inner PC is not set up yet (PETSc sets the
        // split solvers up at their first solve), so its splits may be set.
        unsafe {
            let Some(sub) = self.sub_ksp(which)? else { return Ok(false) };
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(sub, &mut pc))?;
            if !is_fieldsplit(pc) {
                return Ok(false);
            }
            for (name, is) in splits {
                let n = super::cstring(name);
                chk!(PCFieldSplitSetIS(pc, n.as_ptr(), is.raw))?;
            }
            Ok(true)
        }
    }

    /// The type of this solver's preconditioner (as the options made it).
    pub fn own_pc_type(&self) -> Result<String> {
        // SAFETY: valid handle; the PC is owned by the KSP.
        unsafe {
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(self.raw, &mut pc))?;
            pc_type(pc)
        }
    }

    /// After [`Ksp::set_up`]: the type of split `which`'s preconditioner
    /// (None when the PC is not a set-up PCFIELDSPLIT).
    pub fn split_pc_type(&self, which: usize) -> Result<Option<String>> {
        // SAFETY: valid handles (sub_ksp); PETSc returns a static string.
        unsafe {
            let Some(sub) = self.sub_ksp(which)? else { return Ok(None) };
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(sub, &mut pc))?;
            let mut pt: *const std::os::raw::c_char = std::ptr::null();
            chk!(PCGetType(pc, &mut pt))?;
            Ok(Some(owned(pt)))
        }
    }

    /// When the preconditioner of split `which` (after [`Ksp::set_up`]), or
    /// with `None` the solver's own (before it), is a two-level PCMG (from
    /// the options): its interpolation from the coarse space and the
    /// coarse operator, which the coarse solver takes as its matrix (no
    /// Galerkin product). PETSc references both: they must outlive this
    /// solver.
    pub fn two_level(&mut self, which: Option<usize>, interp: &'m Matrix, coarse: &'m Matrix) -> Result<()> {
        // SAFETY: valid handles; the PC is not set up yet (as in
        // nest_splits), so its levels' operators may be set; PETSc takes
        // references to both matrices, which the borrow keeps alive, and
        // to the transpose made here, whose own handle is dropped at once.
        unsafe {
            let Some(sub) = self.level_ksp(which)? else { return Ok(()) };
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(sub, &mut pc))?;
            let mut levels: Int = 0;
            chk!(PCMGGetLevels(pc, &mut levels))?;
            if levels != 2 {
                return Err(super::PetscError {
                    code: 62,
                    call: "PCMGGetLevels",
                    file: file!(),
                    line: line!(),
                    message: format!(
                        "the multigrid has {levels} levels; the auxiliary space needs two (-pc_mg_levels 2, in a coupled scene -fieldsplit_u_pc_mg_levels 2)"
                    ),
                });
            }
            chk!(PCMGSetGalerkin(pc, ffi::PC_MG_GALERKIN_NONE))?;
            chk!(PCMGSetInterpolation(pc, 1, interp.raw))?;
            // PCMG restricts by P or Pᵀ as the sizes say (MatRestrict: P
            // when its rows match the coarse vector's): a square P needs
            // its transpose given, or it restricts by P itself
            let (mut m, mut n): (Int, Int) = (0, 0);
            chk!(MatGetSize(interp.raw, &mut m, &mut n))?;
            if m == n {
                let mut pt: ffi::Mat = std::ptr::null_mut();
                chk!(MatTranspose(interp.raw, ffi::MAT_INITIAL_MATRIX, &mut pt))?;
                chk!(PCMGSetRestriction(pc, 1, pt))?;
                // (the PC holds its own reference)
                chk!(MatDestroy(&mut pt))?;
            }
            let mut coarse_ksp: ffi::KSP = std::ptr::null_mut();
            chk!(PCMGGetCoarseSolve(pc, &mut coarse_ksp))?;
            chk!(KSPSetOperators(coarse_ksp, coarse.raw, coarse.raw))
        }
    }

    /// After [`Ksp::two_level`]: when the fine level's smoother of split
    /// `which` is a PCCOMPOSITE, a PCASM or a shell PC (from the options),
    /// gives it this rank's patches, `patches()`, made only then. A
    /// composite named without its PCs gets SOR and a shell PC that sweeps
    /// the patches, `sweep(patches)`; a PCASM or a shell PC named among its
    /// PCs by the options (or as the smoother itself) gets them too (the
    /// first shell only). Returns whether one took them.
    pub fn patch_smoother(
        &mut self,
        which: usize,
        patches: impl FnOnce() -> Vec<Subdomain>,
        sweep: impl FnOnce(Vec<Subdomain>) -> Box<dyn Smoother>,
    ) -> Result<bool> {
        // SAFETY: valid handles (sub_ksp); the level's PC is not set up yet,
        // so its subdomains and the shell's type may be set; PETSc
        // references each IS (ours are dropped after, the array is read
        // during the call only).
        unsafe {
            let Some(sub) = self.sub_ksp(which)? else { return Ok(false) };
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(sub, &mut pc))?;
            if pc_type(pc)? != "mg" {
                return Ok(false);
            }
            let mut smooth: ffi::KSP = std::ptr::null_mut();
            chk!(PCMGGetSmoother(pc, 1, &mut smooth))?;
            let mut lpc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(smooth, &mut lpc))?;
            // a composite adds the PCs its options name each time it reads
            // them (PCSetFromOptions_Composite), and PCMG reads the level's
            // options at set-up and at its own: once it has them, they are
            // not named again
            let once = || -> Result<()> {
                if pc_type(lpc)? == "composite" {
                    let mut n: Int = 0;
                    chk!(PCCompositeGetNumberPC(lpc, &mut n))?;
                    if n > 0 {
                        clear_level_option(lpc, "pc_composite_pcs")?;
                    }
                }
                Ok(())
            };
            once()?;
            // the level's options are read at the PC's set-up: read them now
            chk!(KSPSetFromOptions(smooth))?;
            once()?;
            let (mut asm, mut shells) = (Vec::new(), Vec::new());
            let mut sort = |p: ffi::PC| -> Result<()> {
                match pc_type(p)?.as_str() {
                    "asm" => asm.push(p),
                    "shell" => shells.push(p),
                    _ => {}
                }
                Ok(())
            };
            if pc_type(lpc)? == "composite" {
                let mut n: Int = 0;
                chk!(PCCompositeGetNumberPC(lpc, &mut n))?;
                if n == 0 {
                    // a composite named without its PCs: SOR, then the sweep
                    chk!(PCCompositeAddPCType(lpc, ffi::PCSOR.as_ptr().cast()))?;
                    chk!(PCCompositeAddPCType(lpc, ffi::PCSHELL.as_ptr().cast()))?;
                    chk!(PCSetFromOptions(lpc))?;
                    n = 2;
                }
                for i in 0..n {
                    let mut p: ffi::PC = std::ptr::null_mut();
                    chk!(PCCompositeGetPC(lpc, i, &mut p))?;
                    sort(p)?;
                }
            } else {
                sort(lpc)?;
            }
            if asm.is_empty() && shells.is_empty() {
                return Ok(false);
            }
            let patches = patches();
            if !asm.is_empty() {
                // a patch's own rows: those of the split's rows on this rank
                let (mut a, mut op): (ffi::Mat, ffi::Mat) = (std::ptr::null_mut(), std::ptr::null_mut());
                chk!(KSPGetOperators(sub, &mut a, &mut op))?;
                let (mut lo, mut hi): (Int, Int) = (0, 0);
                chk!(MatGetOwnershipRange(op, &mut lo, &mut hi))?;
                let own = |p: &Subdomain| p.rows.iter().copied().filter(|g| (lo..hi).contains(g)).collect::<Vec<_>>();
                let outer = patches.iter().map(|p| IndexSet::seq(&p.rows)).collect::<Result<Vec<_>>>()?;
                let inner = patches.iter().map(|p| IndexSet::seq(&own(p))).collect::<Result<Vec<_>>>()?;
                let mut raw: Vec<ffi::IS> = outer.iter().map(|p| p.raw).collect();
                let mut raw_in: Vec<ffi::IS> = inner.iter().map(|p| p.raw).collect();
                for &p in &asm {
                    chk!(PCASMSetLocalSubdomains(p, raw.len() as Int, raw.as_mut_ptr(), raw_in.as_mut_ptr()))?;
                }
            }
            // (one sweep: a second shell PC named by the options is left
            // without one, and PETSc says so when it is applied)
            if let Some(&p) = shells.first() {
                super::shell::install(p, "patches", sweep(patches))?;
            }
            Ok(true)
        }
    }

    /// The KSP of split `which` ([`Ksp::sub_ksp`]), or this solver's own.
    ///
    /// # Safety
    /// As [`Ksp::sub_ksp`].
    unsafe fn level_ksp(&self, which: Option<usize>) -> Result<Option<ffi::KSP>> {
        match which {
            // SAFETY: as the caller's
            Some(w) => unsafe { self.sub_ksp(w) },
            None => Ok(Some(self.raw)),
        }
    }

    /// The KSP of split `which` when the PC is a set-up PCFIELDSPLIT.
    ///
    /// # Safety
    /// The handle returned is owned by the PC: valid while `self` is.
    unsafe fn sub_ksp(&self, which: usize) -> Result<Option<ffi::KSP>> {
        // SAFETY: valid handle; the array PETSc returns holds n handles.
        unsafe {
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(self.raw, &mut pc))?;
            if !is_fieldsplit(pc) {
                return Ok(None);
            }
            let mut n: Int = 0;
            let mut subs: *mut ffi::KSP = std::ptr::null_mut();
            chk!(PCFieldSplitGetSubKSP(pc, &mut n, &mut subs))?;
            let k = (which < n as usize).then(|| *subs.add(which));
            petsc_free(subs.cast())?;
            Ok(k)
        }
    }

    /// Total iterations of each split's solver so far (empty when the PC is
    /// not a set-up PCFIELDSPLIT).
    pub fn split_iterations(&self) -> Result<Vec<usize>> {
        // SAFETY: valid handles; the array PETSc returns is freed below;
        // the sub-KSPs stay owned by the PC.
        unsafe {
            let mut pc: ffi::PC = std::ptr::null_mut();
            chk!(KSPGetPC(self.raw, &mut pc))?;
            if !is_fieldsplit(pc) {
                return Ok(Vec::new());
            }
            let mut n: Int = 0;
            let mut subs: *mut ffi::KSP = std::ptr::null_mut();
            chk!(PCFieldSplitGetSubKSP(pc, &mut n, &mut subs))?;
            let mut out = Vec::with_capacity(n as usize);
            for i in 0..n as usize {
                let mut its: Int = 0;
                chk!(KSPGetTotalIterations(*subs.add(i), &mut its))?;
                out.push(its as usize);
            }
            petsc_free(subs.cast())?;
            Ok(out)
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
            let (mut smax, mut smin) = (0.0, 0.0);
            chk!(KSPComputeExtremeSingularValues(self.raw, &mut smax, &mut smin))?;
            Ok(SolveReport {
                iterations: its as usize,
                converged: reason > 0,
                reason: owned(rs),
                reason_code: reason as i32,
                residual: res,
                ksp_type: owned(kt),
                pc_type: owned(pt),
                sigma: (smin > 0.0 && smax > 0.0 && its > 0).then_some((smin, smax)),
            })
        }
    }
}

/// A subdomain of a patch smoother on this rank: its rows (a split's global
/// rows, sorted; other ranks' among them). Its correction is kept on this
/// rank's rows (restricted additive Schwarz across the ranks).
pub struct Subdomain {
    pub rows: Vec<Int>,
}

/// The type of a PC.
///
/// # Safety
/// `pc` must be a valid handle.
unsafe fn pc_type(pc: ffi::PC) -> Result<String> {
    let mut pt: *const std::os::raw::c_char = std::ptr::null();
    // SAFETY: valid handle (caller); PETSc returns a static string or null.
    unsafe {
        chk!(PCGetType(pc, &mut pt))?;
        Ok(if pt.is_null() { String::new() } else { CStr::from_ptr(pt).to_string_lossy().into_owned() })
    }
}

/// Removes option `name` of `pc` from the database, under its prefix and,
/// for a multigrid level's prefix (`…_levels_1_`), under the prefix of all
/// levels (`…_levels_`), which PETSc reads for it too.
///
/// # Safety
/// `pc` must be a valid PC handle.
unsafe fn clear_level_option(pc: ffi::PC, name: &str) -> Result<()> {
    let mut prefix: *const std::os::raw::c_char = std::ptr::null();
    // SAFETY: valid handle (caller); PETSc returns its prefix or null; the
    // keys are copied by PETSc's lookup.
    unsafe {
        chk!(PCGetOptionsPrefix(pc, &mut prefix))?;
        let prefix = owned(prefix);
        let mut keys = vec![format!("-{prefix}{name}")];
        let trimmed = prefix.trim_end_matches('_').trim_end_matches(|c: char| c.is_ascii_digit());
        if trimmed.len() < prefix.trim_end_matches('_').len() {
            keys.push(format!("-{trimmed}{name}"));
        }
        for k in keys {
            let k = super::cstring(&k);
            chk!(PetscOptionsClearValue(std::ptr::null_mut(), k.as_ptr()))?;
        }
        Ok(())
    }
}

/// Whether `pc` is a PCFIELDSPLIT.
///
/// # Safety
/// `pc` must be a valid PC handle.
unsafe fn is_fieldsplit(pc: ffi::PC) -> bool {
    let mut pt: *const std::os::raw::c_char = std::ptr::null();
    // SAFETY: valid handle (caller); PETSc returns a static string or null.
    unsafe { ffi::PCGetType(pc, &mut pt) == 0 && !pt.is_null() && CStr::from_ptr(pt).to_bytes() == b"fieldsplit" }
}

/// PetscFree() (a macro over the `PetscTrFree` pointer).
///
/// # Safety
/// `p` must come from PETSc's allocator (or be null).
pub(super) unsafe fn petsc_free(p: *mut std::os::raw::c_void) -> Result<()> {
    // SAFETY: PetscTrFree is set by PetscInitialize and only read after; p
    // is PETSc's (caller).
    unsafe {
        match ffi::PetscTrFree {
            Some(free) if !p.is_null() => {
                super::error::check(free(p, line!() as i32, c"petsc_free".as_ptr(), c"ksp.rs".as_ptr()), "PetscFree", file!(), line!())
            }
            _ => Ok(()),
        }
    }
}

impl Drop for Ksp<'_> {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::KSPDestroy(&mut self.raw) };
    }
}
