//! Output: `fields.h5` (written in parallel with MPI-IO), `fields.xdmf` so
//! ParaView opens it, and `summary.json`.
//!
//! Nothing is half-written: the files are written into a hidden sibling
//! folder and moved into the output folder together when all are complete
//! ([`Staging`]); on failure, or a kill, the output folder is as it was.
//! All arrays are in the mesh's natural numbering, so runs on different rank
//! counts write identical files up to round-off.
//!
//! HDF5 layout: `/geometry/coordinates` (N×3), `/topology/cells` (C×(d+1),
//! int32), `/point/displacement` (N×3), `/point/rank` (N, int32),
//! `/cell/strain` and `/cell/stress` (C×6, xx xy xz yy yz zz),
//! `/cell/von_mises` (C), `/cell/rank` (C, int32).
use std::path::{Path, PathBuf};

mod fields;

pub use fields::{write_h5, xdmf, Center, Field, Grid, Kind, Topology, Values};

use crate::parallel::Ctx;

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum OutputError {
    #[error("output folder {dir}: {why}; choose another with --out DIR")]
    Unwritable { dir: PathBuf, why: String },
    #[error("writing {path}: {msg}")]
    Write { path: PathBuf, msg: String },
    #[error("reading {path}: {msg}")]
    Read { path: PathBuf, msg: String },
    #[error("{b} differs from {a}: {msg}")]
    Differs { a: PathBuf, b: PathBuf, msg: String },
}

fn werr(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Write { path: path.to_path_buf(), msg: e.to_string() }
}

/// Checks, before any work, that `dir` can be created or written (rank 0's
/// view; call through `Ctx::agree`). Creates nothing.
pub fn preflight(dir: &Path) -> Result<(), OutputError> {
    let bad = |why: String| OutputError::Unwritable { dir: dir.to_path_buf(), why };
    let mut probe = dir.to_path_buf();
    loop {
        match std::fs::metadata(&probe) {
            Ok(m) if m.is_dir() => break,
            Ok(_) => return Err(bad(format!("{} is a file, not a folder", probe.display()))),
            Err(_) => {
                if !probe.pop() || probe.as_os_str().is_empty() {
                    probe = PathBuf::from(".");
                    break;
                }
            }
        }
    }
    let test = probe.join(format!(".femfree-probe-{}", std::process::id()));
    std::fs::write(&test, b"").map_err(|e| bad(format!("cannot write in {} ({e})", probe.display())))?;
    let _ = std::fs::remove_file(&test);
    Ok(())
}

/// Files being written for one output folder. They are written into a
/// hidden sibling folder, `.NAME.partial`, and moved into the output folder
/// only at `commit`, all together: a failure, or a kill at any moment,
/// leaves the output folder as it was (the previous complete result, or
/// none), never a partial file in it. A stale `.NAME.partial` of a killed
/// run is removed by the next run.
pub struct Staging {
    dir: PathBuf,
    tmp: PathBuf,
    parts: Vec<(PathBuf, PathBuf)>,
    /// Names in the output folder that a complete result must not keep
    /// (another kind of run's files).
    stale: Vec<String>,
    committed: bool,
    is_root: bool,
}

/// `.NAME.partial` beside `dir`.
fn partial_dir(dir: &Path) -> PathBuf {
    let name = dir.file_name().map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    parent.join(format!(".{name}.partial"))
}

impl Staging {
    /// Collective in effect (all ranks call it, then agree); rank 0 makes
    /// the staging folder.
    pub fn begin(ctx: &Ctx, dir: &Path) -> Result<Staging, OutputError> {
        let tmp = partial_dir(dir);
        if ctx.rank == 0 {
            let _ = std::fs::remove_dir_all(&tmp);
            std::fs::create_dir_all(&tmp).map_err(|e| OutputError::Unwritable { dir: dir.to_path_buf(), why: e.to_string() })?;
        }
        Ok(Staging { dir: dir.to_path_buf(), tmp, parts: Vec::new(), stale: Vec::new(), committed: false, is_root: ctx.rank == 0 })
    }

    /// The staging path of `name` (registered for commit/cleanup).
    pub fn part(&mut self, name: &str) -> PathBuf {
        let tmp = self.tmp.join(name);
        self.parts.push((tmp.clone(), self.dir.join(name)));
        tmp
    }

    /// `name` in the output folder goes at commit (a growth run's `steps/`
    /// after a plain run, say): the folder then holds one run's files only.
    pub fn stale(&mut self, name: &str) {
        self.stale.push(name.to_string());
    }

    /// Moves every part into the output folder (rank 0). A folder part
    /// (growth's `steps/`) and the stale names are first moved aside into
    /// the staging folder, which goes last.
    pub fn commit(mut self) -> Result<(), OutputError> {
        if self.is_root {
            std::fs::create_dir_all(&self.dir).map_err(|e| werr(&self.dir, e))?;
            let aside = |fin: &Path| -> Result<(), OutputError> {
                let old = self.tmp.join(format!(".old-{}", fin.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned())));
                match std::fs::symlink_metadata(fin) {
                    Ok(_) => std::fs::rename(fin, &old).map_err(|e| werr(fin, e)),
                    Err(_) => Ok(()),
                }
            };
            for name in &self.stale {
                aside(&self.dir.join(name))?;
            }
            for (tmp, fin) in &self.parts {
                if tmp.is_dir() {
                    aside(fin)?;
                }
                std::fs::rename(tmp, fin).map_err(|e| werr(fin, e))?;
            }
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if self.is_root && !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// A run's output files being written: `fields.h5` is complete, the XDMF
/// and the summary follow at [`Files::commit`], and then all are renamed
/// into place together.
pub struct Files {
    staging: Staging,
    xdmf: (PathBuf, String),
    summary: PathBuf,
}

/// Starts the output folder, writes `fields.h5` from the field list and
/// keeps its XDMF text for [`Files::commit`] (collective).
pub fn write(ctx: &Ctx, dir: &Path, grids: &[Grid]) -> Result<Files, crate::Error> {
    let mut staging = ctx.agree(Staging::begin(ctx, dir).map_err(crate::Error::from))?;
    let [h5, xdmf, summary] = ["fields.h5", "fields.xdmf", "summary.json"].map(|n| staging.part(n));
    // a growth run's files, if the folder held one
    for name in ["steps", "path.svg", "path.png"] {
        staging.stale(name);
    }
    ctx.agree(write_h5(ctx, &h5, grids).map_err(crate::Error::from))?;
    crate::parallel::injected_fault(ctx.rank, "write")?;
    Ok(Files { staging, xdmf: (xdmf, fields::xdmf(grids)), summary })
}

impl Files {
    /// Writes the XDMF and the summary (rank 0) and renames every file into
    /// place (call through `Ctx::agree`).
    pub fn commit<S: serde::Serialize>(self, ctx: &Ctx, summary: &S) -> Result<(), OutputError> {
        if ctx.rank == 0 {
            std::fs::write(&self.xdmf.0, &self.xdmf.1).map_err(|e| werr(&self.xdmf.0, e))?;
            let json = serde_json::to_string_pretty(summary).expect("summary serialises");
            std::fs::write(&self.summary, json).map_err(|e| werr(&self.summary, e))?;
        }
        self.staging.commit()
    }
}

/// An XDMF temporal collection of finished runs' `fields.xdmf` texts: each
/// `(time, folder prefix, text)` becomes one time step whose HDF5 paths
/// point into `prefix` (relative to the collection's file).
pub fn time_series_xdmf(steps: &[(f64, &str, &str)]) -> String {
    let mut s = String::from("<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"2.0\">\n  <Domain>\n");
    s.push_str("  <Grid Name=\"growth\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
    for (t, prefix, text) in steps {
        let body = text.split_once("<Domain>\n").map_or("", |(_, b)| b);
        let body = body.rsplit_once("  </Domain>").map_or(body, |(b, _)| b);
        let body = body.replace("fields.h5:/", &format!("{prefix}fields.h5:/"));
        // the step's outer grid carries its time
        let (first, rest) = body.split_once('\n').unwrap_or((&body, ""));
        s.push_str(&format!("{first}\n      <Time Value=\"{t}\"/>\n{rest}"));
    }
    s.push_str("  </Grid>\n  </Domain>\n</Xdmf>\n");
    s
}

/// Rows `start..end` of a replicated array of `n` rows that this rank writes.
pub fn chunk(n: usize, ctx: &Ctx) -> std::ops::Range<usize> {
    chunk_of(n, ctx.size, ctx.rank)
}

/// Rank `rank`'s rows of `n` split over `size` ranks: the first `n % size`
/// ranks take one row more.
fn chunk_of(n: usize, size: usize, rank: usize) -> std::ops::Range<usize> {
    let (q, r) = (n / size, n % size);
    let start = rank * q + rank.min(r);
    start..start + q + usize::from(rank < r)
}

/// The rank whose [`chunk`] of `n` rows over `size` ranks holds `row`.
pub fn chunk_owner(n: usize, size: usize, row: usize) -> usize {
    let (q, r) = (n / size, n % size);
    if row < r * (q + 1) {
        row / (q + 1)
    } else {
        r + (row - r * (q + 1)) / q
    }
}

/// Reads a dataset of a finished run (for `femfree compare`).
pub fn read_f64(path: &Path, name: &str) -> Result<Vec<f64>, OutputError> {
    let rerr = |e: hdf5::Error| OutputError::Read { path: path.to_path_buf(), msg: e.to_string() };
    let f = hdf5::File::open(path).map_err(rerr)?;
    let ds = f.dataset(name).map_err(rerr)?;
    ds.read_raw::<f64>().map_err(rerr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chunks_tile_the_rows_and_chunk_owner_finds_each_rows_rank() {
        for size in 1..=5 {
            for n in [0, 1, 2, 3, 4, 7, 10, 11, 1000, 1001] {
                let mut next = 0;
                for rank in 0..size {
                    let c = chunk_of(n, size, rank);
                    assert_eq!(c.start, next, "n {n}, size {size}, rank {rank}: the chunks are contiguous");
                    for row in c.clone() {
                        assert_eq!(chunk_owner(n, size, row), rank, "n {n}, size {size}, row {row}");
                    }
                    next = c.end;
                }
                assert_eq!(next, n, "n {n}, size {size}: the chunks cover every row");
            }
        }
    }
}
