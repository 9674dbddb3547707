//! The field list: one description of each grid and its fields, from which
//! both `fields.h5` (written collectively, each rank its slab) and the XDMF
//! text that ParaView reads are generated.
use std::path::Path;

use mpi::traits::AsRaw;
use ndarray::ArrayView2;

use super::{werr, OutputError};
use crate::parallel::Ctx;

/// Where a field lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Center {
    Node,
    Cell,
}

/// What a field is: its XDMF attribute type and its width.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Scalar,
    Vector,
    /// Symmetric tensor: xx xy xz yy yz zz.
    Tensor6,
}

impl Kind {
    pub fn width(self) -> usize {
        match self {
            Kind::Scalar => 1,
            Kind::Vector => 3,
            Kind::Tensor6 => 6,
        }
    }
    fn xdmf(self) -> &'static str {
        match self {
            Kind::Scalar => "Scalar",
            Kind::Vector => "Vector",
            Kind::Tensor6 => "Tensor6",
        }
    }
}

/// This rank's rows of a field.
#[derive(Clone, Debug)]
pub enum Values {
    F64(Vec<f64>),
    I32(Vec<i32>),
}

/// One dataset: its XDMF name, its HDF5 path, and this rank's contiguous
/// rows `start..start + rows` of `global_rows`.
#[derive(Clone, Debug)]
pub struct Field {
    pub name: &'static str,
    pub path: &'static str,
    pub center: Center,
    pub kind: Kind,
    pub global_rows: usize,
    pub start: usize,
    pub values: Values,
}

/// How a grid's points are joined.
#[derive(Clone, Debug)]
pub enum Topology {
    /// Simplices of a P1 mesh (int32, `dim + 1` nodes each): this rank's
    /// rows of `/topology/cells`.
    Cells { dim: usize, cells: usize, start: usize, data: Vec<i32> },
    /// A point cloud (a Polyvertex grid) of n points.
    Points(usize),
}

impl Topology {
    /// Simplices `rows[k]` (natural ids) with nodes `conn[k·(dim+1)..]`
    /// (natural node ids), brought into natural order and contiguous slabs
    /// over the ranks, as [`Field::natural`] (collective). Node ids travel
    /// as f64 (exact) and are written as int32, so below 2³¹.
    pub fn natural(ctx: &Ctx, dim: usize, global_cells: usize, rows: &[u32], conn: &[u32]) -> Topology {
        debug_assert!(conn.iter().all(|&n| n <= i32::MAX as u32), "node ids fit the int32 topology");
        let as_f64: Vec<f64> = conn.iter().map(|&n| n as f64).collect();
        let (start, v) = redistribute(ctx, global_cells, dim + 1, rows, &as_f64);
        drop(as_f64);
        Topology::Cells { dim, cells: global_cells, start, data: v.into_iter().map(|n| n as i32).collect() }
    }
}

/// One grid of the output: the FE mesh or the particles.
#[derive(Clone, Debug)]
pub struct Grid {
    pub name: &'static str,
    pub topology: Topology,
    pub geometry: Field,
    pub fields: Vec<Field>,
}

impl Field {
    /// The rows `rows[k]` (natural ids) with values `data[k·w..(k+1)·w]`
    /// (w = the field's width, or fewer components padded with 0), brought
    /// into natural order and contiguous slabs over the ranks (collective).
    pub fn natural(
        ctx: &Ctx,
        name: &'static str,
        path: &'static str,
        center: Center,
        kind: Kind,
        global_rows: usize,
        rows: &[u32],
        data: &[f64],
    ) -> Field {
        let (start, v) = redistribute(ctx, global_rows, kind.width(), rows, data);
        Field { name, path, center, kind, global_rows, start, values: Values::F64(v) }
    }

    /// [`Field::natural`] for an integer scalar (ranks).
    pub fn natural_i32(
        ctx: &Ctx,
        name: &'static str,
        path: &'static str,
        center: Center,
        global_rows: usize,
        rows: &[u32],
        data: &[f64],
    ) -> Field {
        let (start, v) = redistribute(ctx, global_rows, 1, rows, data);
        let v = v.iter().map(|&x| x as i32).collect();
        Field { name, path, center, kind: Kind::Scalar, global_rows, start, values: Values::I32(v) }
    }
}

/// Natural order: each rank sends its rows to the rank whose slab
/// ([`super::chunk`]) holds them, in rounds of at most [`ROUND`] of its rows
/// so that the buffers stay small beside the fields (collective: every rank
/// takes the same number of rounds). Each row is given by one rank (the
/// nodes, cells or particles it owns); rows nobody gives stay 0, and
/// components a rank does not give are 0.
fn redistribute(ctx: &Ctx, global_rows: usize, w: usize, rows: &[u32], data: &[f64]) -> (usize, Vec<f64>) {
    let slab = super::chunk(global_rows, ctx);
    let mut out = vec![0.0; slab.len() * w];
    let given = if rows.is_empty() { w } else { data.len() / rows.len() };
    let take = given.min(w);
    let mut put = |row: usize, v: &[f64]| {
        let at = (row - slab.start) * w;
        out[at..at + v.len()].copy_from_slice(v);
    };
    let rounds = ctx.max(rows.len().div_ceil(ROUND) as f64) as usize;
    for k in 0..rounds {
        let batch = rows.len().min(k * ROUND)..rows.len().min((k + 1) * ROUND);
        let mut to = vec![Vec::new(); ctx.size];
        for i in batch {
            let (row, v) = (rows[i] as usize, &data[i * given..i * given + take]);
            match super::chunk_owner(global_rows, ctx.size, row) {
                o if o == ctx.rank => put(row, v),
                o => {
                    let b = &mut to[o];
                    b.push(row as f64);
                    b.extend_from_slice(v);
                    b.resize(b.len() + w - take, 0.0);
                }
            }
        }
        let got = if ctx.size > 1 { ctx.exchange(&to) } else { Vec::new() };
        for rec in got.chunks_exact(1 + w) {
            put(rec[0] as usize, &rec[1..]);
        }
    }
    (slab.start, out)
}

/// The rows a rank sends in one round of [`redistribute`].
const ROUND: usize = 1 << 18;

/// Writes every grid's datasets collectively into a new HDF5 file (MPI-IO).
pub fn write_h5(ctx: &Ctx, path: &Path, grids: &[Grid]) -> Result<(), OutputError> {
    let file = hdf5::File::with_options().with_fapl(|p| p.mpio(ctx.world.as_raw(), None)).create(path).map_err(|e| werr(path, e))?;
    let mut groups: Vec<&str> = Vec::new();
    for g in grids {
        let topo = matches!(g.topology, Topology::Cells { .. }).then_some("topology/cells");
        for p in std::iter::once(g.geometry.path).chain(topo).chain(g.fields.iter().map(|f| f.path)) {
            let group = p.split('/').next().expect("a group");
            if !groups.contains(&group) {
                groups.push(group);
                file.create_group(group).map_err(|e| werr(path, e))?;
            }
        }
    }
    for g in grids {
        for f in std::iter::once(&g.geometry).chain(&g.fields) {
            let w = f.kind.width();
            match &f.values {
                Values::F64(v) => dataset(&file, path, f.path, f.global_rows, w, f.start, v)?,
                Values::I32(v) => dataset(&file, path, f.path, f.global_rows, w, f.start, v)?,
            }
        }
        if let Topology::Cells { dim, cells, start, data } = &g.topology {
            dataset(&file, path, "topology/cells", *cells, dim + 1, *start, data)?;
        }
    }
    file.close().map_err(|e| werr(path, e))
}

/// One dataset of `global_rows` × `width` and this rank's rows from `start`.
fn dataset<T: hdf5::H5Type>(
    file: &hdf5::File,
    path: &Path,
    name: &str,
    global_rows: usize,
    width: usize,
    start: usize,
    data: &[T],
) -> Result<(), OutputError> {
    let ds = if width == 1 {
        file.new_dataset::<T>().shape([global_rows]).create(name)
    } else {
        file.new_dataset::<T>().shape([global_rows, width]).create(name)
    }
    .map_err(|e| werr(path, e))?;
    let rows = data.len() / width;
    if rows > 0 {
        if width == 1 {
            ds.write_slice(data, start..start + rows).map_err(|e| werr(path, e))?;
        } else {
            let view = ArrayView2::from_shape((rows, width), data).map_err(|e| werr(path, e))?;
            ds.write_slice(view, (start..start + rows, ..)).map_err(|e| werr(path, e))?;
        }
    }
    Ok(())
}

/// The XDMF text of the grids in `fields.h5`: one uniform grid, or a spatial
/// collection of several.
pub fn xdmf(grids: &[Grid]) -> String {
    let item = |dims: String, f: &Field| {
        let (ty, prec) = match f.values {
            Values::F64(_) => ("Float", 8),
            Values::I32(_) => ("Int", 4),
        };
        format!("<DataItem Dimensions=\"{dims}\" NumberType=\"{ty}\" Precision=\"{prec}\" Format=\"HDF\">fields.h5:/{}</DataItem>", f.path)
    };
    let dims = |f: &Field| if f.kind.width() == 1 { format!("{}", f.global_rows) } else { format!("{} {}", f.global_rows, f.kind.width()) };
    let mut s = String::from("<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"2.0\">\n  <Domain>\n");
    let collection = grids.len() > 1;
    if collection {
        s.push_str("  <Grid Name=\"coupled\" GridType=\"Collection\" CollectionType=\"Spatial\">\n");
    }
    for g in grids {
        s.push_str(&format!("    <Grid Name=\"{}\" GridType=\"Uniform\">\n", g.name));
        match &g.topology {
            Topology::Cells { dim, cells, .. } => {
                let (topo, k) = (if *dim == 2 { "Triangle" } else { "Tetrahedron" }, dim + 1);
                s.push_str(&format!(
                    "      <Topology TopologyType=\"{topo}\" NumberOfElements=\"{cells}\">\n        <DataItem Dimensions=\"{cells} {k}\" NumberType=\"Int\" Precision=\"4\" Format=\"HDF\">fields.h5:/topology/cells</DataItem>\n      </Topology>\n"
                ));
            }
            Topology::Points(n) => {
                s.push_str(&format!("      <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{n}\" NodesPerElement=\"1\"/>\n"));
            }
        }
        s.push_str(&format!(
            "      <Geometry GeometryType=\"XYZ\">\n        {}\n      </Geometry>\n",
            item(dims(&g.geometry), &g.geometry)
        ));
        for f in &g.fields {
            let center = match f.center {
                Center::Node => "Node",
                Center::Cell => "Cell",
            };
            s.push_str(&format!(
                "      <Attribute Name=\"{}\" AttributeType=\"{}\" Center=\"{center}\">\n        {}\n      </Attribute>\n",
                f.name,
                f.kind.xdmf(),
                item(dims(f), f)
            ));
        }
        s.push_str("    </Grid>\n");
    }
    if collection {
        s.push_str("  </Grid>\n");
    }
    s.push_str("  </Domain>\n</Xdmf>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    // Requirement: the XDMF names every field of the list, with its HDF5
    // path, centre, type and shape, and a coupled output is one collection.
    #[test]
    fn xdmf_is_generated_from_the_field_list() {
        let f = |name, path, center, kind, n| Field { name, path, center, kind, global_rows: n, start: 0, values: Values::F64(vec![]) };
        let fe = Grid {
            name: "fe",
            topology: Topology::Cells { dim: 2, cells: 8, start: 0, data: vec![] },
            geometry: f("coordinates", "geometry/coordinates", Center::Node, Kind::Vector, 9),
            fields: vec![f("stress", "cell/stress", Center::Cell, Kind::Tensor6, 8)],
        };
        let p = Grid {
            name: "particles",
            topology: Topology::Points(5),
            geometry: f("coordinates", "particles/coordinates", Center::Node, Kind::Vector, 5),
            fields: vec![f("alpha_mf", "particles/alpha", Center::Node, Kind::Scalar, 5)],
        };
        let one = xdmf(std::slice::from_ref(&fe));
        assert!(!one.contains("Collection"));
        assert!(one.contains("TopologyType=\"Triangle\" NumberOfElements=\"8\""));
        assert!(one.contains("Dimensions=\"8 3\" NumberType=\"Int\" Precision=\"4\" Format=\"HDF\">fields.h5:/topology/cells"));
        assert!(one.contains("<Attribute Name=\"stress\" AttributeType=\"Tensor6\" Center=\"Cell\">"));
        assert!(one.contains("Dimensions=\"8 6\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">fields.h5:/cell/stress"));
        let both = xdmf(&[fe, p]);
        assert!(both.contains("CollectionType=\"Spatial\""));
        assert!(both.contains("<Attribute Name=\"alpha_mf\" AttributeType=\"Scalar\" Center=\"Node\">"));
        assert!(both.contains("Dimensions=\"5\" NumberType=\"Float\""));
        assert_eq!(both.matches("<Grid Name=").count(), 3);
    }
}
