//! Output: `fields.h5` (written in parallel with MPI-IO), `fields.xdmf` so
//! ParaView opens it, and `summary.json`.
//!
//! Nothing is half-written: every file is written as `NAME.part` and renamed
//! when all are complete; on failure the `.part` files are removed, and an
//! output folder this run created is removed again if it stayed empty.
//! All arrays are in the mesh's natural numbering, so runs on different rank
//! counts write identical files up to round-off.
//!
//! HDF5 layout: `/geometry/coordinates` (N×3), `/topology/cells` (C×(d+1),
//! int32), `/point/displacement` (N×3), `/point/rank` (N, int32),
//! `/cell/strain` and `/cell/stress` (C×6, xx xy xz yy yz zz),
//! `/cell/von_mises` (C), `/cell/rank` (C, int32).
use std::path::{Path, PathBuf};

use mpi::traits::AsRaw;
use ndarray::ArrayView2;

use crate::parallel::Ctx;

#[derive(Debug, thiserror::Error)]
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

/// Files being written into one output folder, renamed into place at `commit`.
pub struct Staging {
    dir: PathBuf,
    created_dir: bool,
    parts: Vec<(PathBuf, PathBuf)>,
    committed: bool,
    is_root: bool,
}

impl Staging {
    /// Collective in effect (all ranks call it); rank 0 creates the folder.
    pub fn begin(ctx: &Ctx, dir: &Path) -> Result<Staging, OutputError> {
        let mut created_dir = false;
        let r = if ctx.rank == 0 {
            created_dir = !dir.exists();
            std::fs::create_dir_all(dir).map_err(|e| OutputError::Unwritable { dir: dir.to_path_buf(), why: e.to_string() })
        } else {
            Ok(())
        };
        r?;
        Ok(Staging { dir: dir.to_path_buf(), created_dir, parts: Vec::new(), committed: false, is_root: ctx.rank == 0 })
    }

    /// The temporary path of `name` (registered for commit/cleanup).
    pub fn part(&mut self, name: &str) -> PathBuf {
        let fin = self.dir.join(name);
        let tmp = self.dir.join(format!("{name}.part"));
        self.parts.push((tmp.clone(), fin));
        tmp
    }

    /// Renames every part into place (rank 0).
    pub fn commit(mut self) -> Result<(), OutputError> {
        if self.is_root {
            for (tmp, fin) in &self.parts {
                std::fs::rename(tmp, fin).map_err(|e| werr(fin, e))?;
            }
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if self.committed || !self.is_root {
            return;
        }
        for (tmp, _) in &self.parts {
            let _ = std::fs::remove_file(tmp);
        }
        if self.created_dir {
            let _ = std::fs::remove_dir(&self.dir);
        }
    }
}

/// One rank's contiguous slice of a dataset: rows `start..start+rows.len()/width`.
pub struct Slab<'a, T> {
    pub name: &'a str,
    pub global_rows: usize,
    pub width: usize,
    pub start: usize,
    pub data: &'a [T],
}

/// Writes datasets collectively into a new HDF5 file with MPI-IO.
pub fn write_h5(ctx: &Ctx, path: &Path, groups: &[&str], f64s: &[Slab<f64>], i32s: &[Slab<i32>]) -> Result<(), OutputError> {
    let file = hdf5::File::with_options().with_fapl(|p| p.mpio(ctx.world.as_raw(), None)).create(path).map_err(|e| werr(path, e))?;
    for g in groups {
        file.create_group(g).map_err(|e| werr(path, e))?;
    }
    fn one<T: hdf5::H5Type>(file: &hdf5::File, path: &Path, s: &Slab<T>) -> Result<(), OutputError> {
        let ds = if s.width == 1 {
            file.new_dataset::<T>().shape([s.global_rows]).create(s.name)
        } else {
            file.new_dataset::<T>().shape([s.global_rows, s.width]).create(s.name)
        }
        .map_err(|e| werr(path, e))?;
        let rows = s.data.len() / s.width;
        if rows > 0 {
            if s.width == 1 {
                ds.write_slice(s.data, s.start..s.start + rows).map_err(|e| werr(path, e))?;
            } else {
                let view = ArrayView2::from_shape((rows, s.width), s.data).map_err(|e| werr(path, e))?;
                ds.write_slice(view, (s.start..s.start + rows, ..)).map_err(|e| werr(path, e))?;
            }
        }
        Ok(())
    }
    for s in f64s {
        one(&file, path, s)?;
    }
    for s in i32s {
        one(&file, path, s)?;
    }
    file.close().map_err(|e| werr(path, e))
}

/// The XDMF description of `fields.h5`.
pub fn xdmf(dim: usize, nodes: usize, cells: usize) -> String {
    let topo = if dim == 2 { "Triangle" } else { "Tetrahedron" };
    let k = dim + 1;
    let item = |dims: String, ty: &str, prec: u8, path: &str| {
        format!("<DataItem Dimensions=\"{dims}\" NumberType=\"{ty}\" Precision=\"{prec}\" Format=\"HDF\">fields.h5:{path}</DataItem>")
    };
    let attr = |name: &str, kind: &str, center: &str, di: String| {
        format!("      <Attribute Name=\"{name}\" AttributeType=\"{kind}\" Center=\"{center}\">\n        {di}\n      </Attribute>\n")
    };
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"2.0\">\n  <Domain>\n    <Grid Name=\"fe\" GridType=\"Uniform\">\n");
    s.push_str(&format!(
        "      <Topology TopologyType=\"{topo}\" NumberOfElements=\"{cells}\">\n        {}\n      </Topology>\n",
        item(format!("{cells} {k}"), "Int", 4, "/topology/cells")
    ));
    s.push_str(&format!(
        "      <Geometry GeometryType=\"XYZ\">\n        {}\n      </Geometry>\n",
        item(format!("{nodes} 3"), "Float", 8, "/geometry/coordinates")
    ));
    s.push_str(&attr("displacement", "Vector", "Node", item(format!("{nodes} 3"), "Float", 8, "/point/displacement")));
    s.push_str(&attr("node_rank", "Scalar", "Node", item(format!("{nodes}"), "Int", 4, "/point/rank")));
    s.push_str(&attr("strain", "Tensor6", "Cell", item(format!("{cells} 6"), "Float", 8, "/cell/strain")));
    s.push_str(&attr("stress", "Tensor6", "Cell", item(format!("{cells} 6"), "Float", 8, "/cell/stress")));
    s.push_str(&attr("von_mises", "Scalar", "Cell", item(format!("{cells}"), "Float", 8, "/cell/von_mises")));
    s.push_str(&attr("cell_rank", "Scalar", "Cell", item(format!("{cells}"), "Int", 4, "/cell/rank")));
    s.push_str("    </Grid>\n  </Domain>\n</Xdmf>\n");
    s
}

/// The XDMF description of a particle cloud in `fields.h5` (a Polyvertex grid).
pub fn xdmf_particles(n: usize) -> String {
    let item = |dims: String, ty: &str, prec: u8, path: &str| {
        format!("<DataItem Dimensions=\"{dims}\" NumberType=\"{ty}\" Precision=\"{prec}\" Format=\"HDF\">fields.h5:{path}</DataItem>")
    };
    let attr = |name: &str, kind: &str, di: String| {
        format!("      <Attribute Name=\"{name}\" AttributeType=\"{kind}\" Center=\"Node\">\n        {di}\n      </Attribute>\n")
    };
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"2.0\">\n  <Domain>\n    <Grid Name=\"particles\" GridType=\"Uniform\">\n");
    s.push_str(&format!("      <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{n}\" NodesPerElement=\"1\"/>\n"));
    s.push_str(&format!(
        "      <Geometry GeometryType=\"XYZ\">\n        {}\n      </Geometry>\n",
        item(format!("{n} 3"), "Float", 8, "/particles/coordinates")
    ));
    s.push_str(&attr("displacement", "Vector", item(format!("{n} 3"), "Float", 8, "/particles/displacement")));
    s.push_str(&attr("stress", "Tensor6", item(format!("{n} 6"), "Float", 8, "/particles/stress")));
    s.push_str(&attr("von_mises", "Scalar", item(format!("{n}"), "Float", 8, "/particles/von_mises")));
    s.push_str(&attr("particle_rank", "Scalar", item(format!("{n}"), "Int", 4, "/particles/rank")));
    s.push_str("    </Grid>\n  </Domain>\n</Xdmf>\n");
    s
}

/// The XDMF of a coupled run: the FE grid (with λ and α_I) and the particles,
/// as one spatial collection.
pub fn xdmf_coupled(dim: usize, nodes: usize, cells: usize, particles: usize) -> String {
    let fe = xdmf(dim, nodes, cells);
    let start = fe.find("    <Grid Name=\"fe\"").expect("fe grid");
    let end = fe.rfind("  </Domain>").expect("domain");
    let item = |dims: String, ty: &str, prec: u8, path: &str| {
        format!("<DataItem Dimensions=\"{dims}\" NumberType=\"{ty}\" Precision=\"{prec}\" Format=\"HDF\">fields.h5:{path}</DataItem>")
    };
    let extra = format!(
        "      <Attribute Name=\"lambda\" AttributeType=\"Vector\" Center=\"Node\">\n        {}\n      </Attribute>\n      <Attribute Name=\"alpha_fe\" AttributeType=\"Scalar\" Center=\"Node\">\n        {}\n      </Attribute>\n      <Attribute Name=\"blended\" AttributeType=\"Vector\" Center=\"Node\">\n        {}\n      </Attribute>\n",
        item(format!("{nodes} 3"), "Float", 8, "/point/lambda"),
        item(format!("{nodes}"), "Float", 8, "/point/alpha"),
        item(format!("{nodes} 3"), "Float", 8, "/point/blended")
    );
    let fe_grid = fe[start..end].replacen("    </Grid>\n", &format!("{extra}    </Grid>\n"), 1);
    let p = format!(
        "    <Grid Name=\"particles\" GridType=\"Uniform\">\n      <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{particles}\" NodesPerElement=\"1\"/>\n      <Geometry GeometryType=\"XYZ\">\n        {}\n      </Geometry>\n      <Attribute Name=\"displacement\" AttributeType=\"Vector\" Center=\"Node\">\n        {}\n      </Attribute>\n      <Attribute Name=\"particle_rank\" AttributeType=\"Scalar\" Center=\"Node\">\n        {}\n      </Attribute>\n      <Attribute Name=\"alpha_mf\" AttributeType=\"Scalar\" Center=\"Node\">\n        {}\n      </Attribute>\n      <Attribute Name=\"blended\" AttributeType=\"Vector\" Center=\"Node\">\n        {}\n      </Attribute>\n    </Grid>\n",
        item(format!("{particles} 3"), "Float", 8, "/particles/coordinates"),
        item(format!("{particles} 3"), "Float", 8, "/particles/displacement"),
        item(format!("{particles}"), "Int", 4, "/particles/rank"),
        item(format!("{particles}"), "Float", 8, "/particles/alpha"),
        item(format!("{particles} 3"), "Float", 8, "/particles/blended")
    );
    format!(
        "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"2.0\">\n  <Domain>\n  <Grid Name=\"coupled\" GridType=\"Collection\" CollectionType=\"Spatial\">\n{fe_grid}{p}  </Grid>\n  </Domain>\n</Xdmf>\n"
    )
}

/// Rows `start..end` of a replicated array of `n` rows that this rank writes.
pub fn chunk(n: usize, ctx: &Ctx) -> std::ops::Range<usize> {
    let (q, r) = (n / ctx.size, n % ctx.size);
    let start = ctx.rank * q + ctx.rank.min(r);
    start..start + q + usize::from(ctx.rank < r)
}

/// Reads a dataset of a finished run (for `femfree compare`).
pub fn read_f64(path: &Path, name: &str) -> Result<Vec<f64>, OutputError> {
    let rerr = |e: hdf5::Error| OutputError::Read { path: path.to_path_buf(), msg: e.to_string() };
    let f = hdf5::File::open(path).map_err(rerr)?;
    let ds = f.dataset(name).map_err(rerr)?;
    ds.read_raw::<f64>().map_err(rerr)
}
