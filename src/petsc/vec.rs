//! Distributed and sequential vectors.
use super::error::chk;
use super::is::IndexSet;
use super::{comm_self, comm_world, cstring, Int, Result};
use femfree_ffi as ffi;

/// An owned PETSc `Vec`.
pub struct Vector {
    pub(crate) raw: ffi::Vec,
}

impl Vector {
    /// A distributed vector with `local` entries on this rank and block size `bs`.
    pub fn mpi(local: usize, bs: usize) -> Result<Vector> {
        let mut raw: ffi::Vec = std::ptr::null_mut();
        // SAFETY: creates a new Vec; sizes are consistent (local is a multiple of bs).
        unsafe {
            chk!(VecCreate(comm_world(), &mut raw))?;
            let v = Vector { raw };
            chk!(VecSetSizes(v.raw, local as Int, ffi::PETSC_DETERMINE))?;
            chk!(VecSetBlockSize(v.raw, bs as Int))?;
            chk!(VecSetType(v.raw, ffi::VECSTANDARD.as_ptr().cast()))?;
            Ok(v)
        }
    }

    /// A distributed vector of `global` entries, split by PETSc (PETSC_DECIDE).
    pub fn mpi_global(global: usize, bs: usize) -> Result<Vector> {
        let mut raw: ffi::Vec = std::ptr::null_mut();
        // SAFETY: creates a new Vec; global is a multiple of bs.
        unsafe {
            chk!(VecCreate(comm_world(), &mut raw))?;
            let v = Vector { raw };
            chk!(VecSetSizes(v.raw, ffi::PETSC_DECIDE, global as Int))?;
            chk!(VecSetBlockSize(v.raw, bs as Int))?;
            chk!(VecSetType(v.raw, ffi::VECSTANDARD.as_ptr().cast()))?;
            Ok(v)
        }
    }

    fn seq(n: usize) -> Result<Vector> {
        let mut raw: ffi::Vec = std::ptr::null_mut();
        // SAFETY: creates a new sequential Vec.
        unsafe { chk!(VecCreateSeq(comm_self(), n as Int, &mut raw))? };
        Ok(Vector { raw })
    }

    /// A new vector with the same layout, zeroed.
    pub fn duplicate(&self) -> Result<Vector> {
        let mut raw: ffi::Vec = std::ptr::null_mut();
        // SAFETY: self.raw is valid; one handle written.
        unsafe { chk!(VecDuplicate(self.raw, &mut raw))? };
        let v = Vector { raw };
        v.set_all(0.0)?;
        Ok(v)
    }

    pub fn set_name(&self, name: &str) -> Result<()> {
        let c = cstring(name);
        // SAFETY: PETSc copies the name.
        unsafe { chk!(PetscObjectSetName(self.raw.cast(), c.as_ptr())) }
    }

    pub fn set_all(&self, value: f64) -> Result<()> {
        // SAFETY: valid handle.
        unsafe { chk!(VecSet(self.raw, value)) }
    }

    /// Global size.
    pub fn size(&self) -> Result<usize> {
        let mut n: Int = 0;
        // SAFETY: valid handle, one int written.
        unsafe { chk!(VecGetSize(self.raw, &mut n))? };
        Ok(n as usize)
    }

    /// The half-open range of global indices this rank owns.
    pub fn ownership_range(&self) -> Result<(usize, usize)> {
        let (mut lo, mut hi): (Int, Int) = (0, 0);
        // SAFETY: valid handle, two ints written.
        unsafe { chk!(VecGetOwnershipRange(self.raw, &mut lo, &mut hi))? };
        Ok((lo as usize, hi as usize))
    }

    /// Adds (or inserts) values at global indices; any rank may set any index.
    /// Call [`Vector::assemble`] afterwards (collective).
    pub fn set_values(&mut self, idx: &[Int], vals: &[f64], add: bool) -> Result<()> {
        assert_eq!(idx.len(), vals.len(), "one value per index");
        let mode = if add { ffi::ADD_VALUES } else { ffi::INSERT_VALUES };
        // SAFETY: idx and vals have the same length, read by PETSc during the call.
        unsafe { chk!(VecSetValues(self.raw, idx.len() as Int, idx.as_ptr(), vals.as_ptr(), mode)) }
    }

    /// Communicates values set for other ranks (collective).
    pub fn assemble(&mut self) -> Result<()> {
        // SAFETY: valid handle; Begin/End are paired.
        unsafe {
            chk!(VecAssemblyBegin(self.raw))?;
            chk!(VecAssemblyEnd(self.raw))
        }
    }

    /// Calls `f` with this rank's entries.
    pub fn with_local<R>(&self, f: impl FnOnce(&[f64]) -> R) -> Result<R> {
        let mut ptr: *const f64 = std::ptr::null();
        let n = self.local_size()?;
        // SAFETY: the array is valid for n entries between Get and Restore; the
        // slice does not escape `f`.
        unsafe {
            chk!(VecGetArrayRead(self.raw, &mut ptr))?;
            let out = f(if n == 0 { &[] } else { std::slice::from_raw_parts(ptr, n) });
            chk!(VecRestoreArrayRead(self.raw, &mut ptr))?;
            Ok(out)
        }
    }

    /// Calls `f` with this rank's entries, writable.
    pub fn with_local_mut<R>(&mut self, f: impl FnOnce(&mut [f64]) -> R) -> Result<R> {
        let mut ptr: *mut f64 = std::ptr::null_mut();
        let n = self.local_size()?;
        // SAFETY: as in `with_local`; `&mut self` makes the access exclusive.
        unsafe {
            chk!(VecGetArray(self.raw, &mut ptr))?;
            let out = f(if n == 0 { &mut [] } else { std::slice::from_raw_parts_mut(ptr, n) });
            chk!(VecRestoreArray(self.raw, &mut ptr))?;
            Ok(out)
        }
    }

    pub fn local_size(&self) -> Result<usize> {
        let mut n: Int = 0;
        // SAFETY: valid handle, one int written.
        unsafe { chk!(VecGetLocalSize(self.raw, &mut n))? };
        Ok(n as usize)
    }

    /// Euclidean norm (collective).
    pub fn norm2(&self) -> Result<f64> {
        let mut r = 0.0;
        // SAFETY: valid handle, one double written.
        unsafe { chk!(VecNorm(self.raw, ffi::NORM_2, &mut r))? };
        Ok(r)
    }

    /// Max-norm (collective).
    pub fn norm_inf(&self) -> Result<f64> {
        let mut r = 0.0;
        // SAFETY: valid handle, one double written.
        unsafe { chk!(VecNorm(self.raw, ffi::NORM_INFINITY, &mut r))? };
        Ok(r)
    }

    /// Values at arbitrary global indices, owned anywhere (collective: every
    /// rank calls it, each with its own list).
    pub fn gather(&self, idx: &[Int]) -> Result<Vec<f64>> {
        let y = Vector::seq(idx.len())?;
        let is = IndexSet::seq(idx)?;
        let mut sc: ffi::VecScatter = std::ptr::null_mut();
        // SAFETY: all handles are valid; the scatter is destroyed on every path.
        let r = unsafe {
            let r = chk!(VecScatterCreate(self.raw, is.raw, y.raw, std::ptr::null_mut(), &mut sc)).and_then(|_| {
                chk!(VecScatterBegin(sc, self.raw, y.raw, ffi::INSERT_VALUES, ffi::SCATTER_FORWARD))?;
                chk!(VecScatterEnd(sc, self.raw, y.raw, ffi::INSERT_VALUES, ffi::SCATTER_FORWARD))
            });
            if !sc.is_null() {
                ffi::VecScatterDestroy(&mut sc);
            }
            r
        };
        r?;
        y.with_local(|s| s.to_vec())
    }
}

impl Drop for Vector {
    fn drop(&mut self) {
        // SAFETY: we own the handle.
        unsafe { ffi::VecDestroy(&mut self.raw) };
    }
}
