//! Gmsh `.msh` 4.1 (ASCII) import.
//!
//! Cells are the triangles (2D) or tetrahedra (3D) of the mesh's highest
//! dimension; boundary facets are the lines/triangles one dimension lower
//! whose entity belongs to a physical group, and the group's name becomes the
//! boundary name. A cell whose entity belongs to a physical group of the top
//! dimension carries that group (its first), for zones of other materials.
//! Node tags may be sparse; they are renumbered densely.
use std::collections::HashMap;
use std::path::Path;

use super::{Mesh, MeshError};

struct Lines<'a> {
    it: std::iter::Enumerate<std::str::Lines<'a>>,
    line: usize,
}

impl<'a> Lines<'a> {
    fn next(&mut self) -> Option<&'a str> {
        let (i, l) = self.it.next()?;
        self.line = i + 1;
        Some(l.trim())
    }
}

pub fn read_gmsh(path: &Path) -> Result<Mesh, MeshError> {
    let text = std::fs::read(path).map_err(|source| MeshError::Unreadable { path: path.to_path_buf(), source })?;
    let text = String::from_utf8(text).map_err(|_| MeshError::Content {
        path: path.to_path_buf(),
        msg: "not a text file: binary .msh is not supported; save it as ASCII 4.1 (gmsh -format msh41)".into(),
    })?;
    parse(&text).map_err(|(line, msg)| MeshError::Syntax { path: path.to_path_buf(), line, msg }).and_then(|m| {
        if m.cells.is_empty() {
            Err(MeshError::Content { path: path.to_path_buf(), msg: "no triangles or tetrahedra in the file".into() })
        } else {
            Ok(m)
        }
    })
}

type PResult<T> = Result<T, (usize, String)>;

fn nums<T: std::str::FromStr>(l: &Lines, s: &str, want: usize) -> PResult<Vec<T>> {
    let v: Result<Vec<T>, _> = s.split_whitespace().map(|t| t.parse::<T>()).collect();
    let v = v.map_err(|_| (l.line, format!("expected numbers, found `{s}`")))?;
    if v.len() < want {
        return Err((l.line, format!("expected at least {want} numbers, found {}", v.len())));
    }
    Ok(v)
}

/// What the sections of a .msh file hold, read one section at a time.
#[derive(Default)]
struct Raw {
    names: HashMap<(usize, i64), String>,
    /// (entity dim, entity tag) -> physical tags
    entity_phys: HashMap<(usize, i64), Vec<i64>>,
    /// Node tag -> index into `coords` (read before the elements).
    node_index: Option<NodeIndex>,
    coords: Vec<[f64; 3]>,
    /// The element blocks, each with its elements' node indices (flat).
    blocks: Vec<Block>,
    seen_format: bool,
}

/// The node tags of `$Nodes`: a table over the tag range where the tags are
/// nearly dense (as Gmsh writes them), a map where they are sparse.
enum NodeIndex {
    Dense { min: u64, at: Vec<u32> },
    Sparse(HashMap<u64, u32>),
}

impl NodeIndex {
    fn new(count: u64, min: u64, max: u64) -> NodeIndex {
        let span = max.saturating_sub(min).saturating_add(1);
        if max >= min && span <= count.saturating_mul(4).saturating_add(16) {
            NodeIndex::Dense { min, at: vec![u32::MAX; span as usize] }
        } else {
            NodeIndex::Sparse(HashMap::with_capacity(count as usize))
        }
    }
    fn insert(&mut self, tag: u64, i: u32) {
        match self {
            NodeIndex::Dense { min, at } => match tag.checked_sub(*min).and_then(|k| at.get_mut(k as usize)) {
                Some(slot) => *slot = i,
                // a tag outside the header's range: the map after all
                None => {
                    let mut m: HashMap<u64, u32> =
                        at.iter().enumerate().filter(|(_, &v)| v != u32::MAX).map(|(k, &v)| (*min + k as u64, v)).collect();
                    m.insert(tag, i);
                    *self = NodeIndex::Sparse(m);
                }
            },
            NodeIndex::Sparse(m) => {
                m.insert(tag, i);
            }
        }
    }
    fn get(&self, tag: u64) -> Option<u32> {
        match self {
            NodeIndex::Dense { min, at } => tag.checked_sub(*min).and_then(|k| at.get(k as usize)).copied().filter(|&v| v != u32::MAX),
            NodeIndex::Sparse(m) => m.get(&tag).copied(),
        }
    }
}

/// One block of `$Elements`: its entity, and `k` node indices per element.
struct Block {
    dim: usize,
    entity: i64,
    nodes: Vec<u32>,
}

fn parse(text: &str) -> PResult<Mesh> {
    let mut l = Lines { it: text.lines().enumerate(), line: 0 };
    let mut raw = Raw::default();
    while let Some(line) = l.next() {
        match line {
            "$MeshFormat" => raw.format(&mut l)?,
            "$PhysicalNames" => raw.physical_names(&mut l)?,
            "$Entities" => raw.entities(&mut l)?,
            "$Nodes" => raw.nodes(&mut l)?,
            "$Elements" => raw.elements(&mut l)?,
            _ => {}
        }
    }
    raw.into_mesh()
}

impl Raw {
    fn format(&mut self, l: &mut Lines) -> PResult<()> {
        let f = l.next().ok_or((l.line, "unexpected end of file".to_string()))?;
        let mut it = f.split_whitespace();
        let version = it.next().unwrap_or("");
        let file_type = it.next().unwrap_or("");
        if !version.starts_with("4.1") {
            return Err((l.line, format!("version {version} is not supported; save the mesh as ASCII 4.1 (gmsh -format msh41)")));
        }
        if file_type != "0" {
            return Err((l.line, "binary .msh is not supported; save it as ASCII 4.1".into()));
        }
        self.seen_format = true;
        Ok(())
    }

    fn physical_names(&mut self, l: &mut Lines) -> PResult<()> {
        let n: usize = take(l, 1)?[0];
        for _ in 0..n {
            let s = l_next(l)?;
            let mut parts = s.splitn(3, char::is_whitespace);
            let d: usize = parts.next().and_then(|t| t.parse().ok()).ok_or((l.line, "bad physical name".to_string()))?;
            let t: i64 = parts.next().and_then(|t| t.parse().ok()).ok_or((l.line, "bad physical tag".to_string()))?;
            let name = parts.next().unwrap_or("").trim().trim_matches('"').to_string();
            self.names.insert((d, t), name);
        }
        Ok(())
    }

    fn entities(&mut self, l: &mut Lines) -> PResult<()> {
        let counts: Vec<usize> = take(l, 4)?;
        for (d, &count) in counts.iter().enumerate().take(4) {
            for _ in 0..count {
                let v: Vec<f64> = take(l, 1)?;
                let tag = v[0] as i64;
                // points: tag x y z nphys phys..., others: tag 6 bbox nphys phys...
                let at = if d == 0 { 4 } else { 7 };
                let np = *v.get(at).ok_or((l.line, "truncated entity".to_string()))? as usize;
                let phys = v.get(at + 1..at + 1 + np).ok_or((l.line, "truncated entity".to_string()))?;
                self.entity_phys.insert((d, tag), phys.iter().map(|&p| (p as i64).abs()).collect());
            }
        }
        Ok(())
    }

    fn nodes(&mut self, l: &mut Lines) -> PResult<()> {
        let [blocks, count, min, max] = fixed::<u64, 4>(l)?;
        let mut index = NodeIndex::new(count, min, max);
        self.coords.reserve(count as usize);
        let mut tags = Vec::new();
        for _ in 0..blocks {
            let [_, _, parametric, n] = fixed::<u64, 4>(l)?;
            if parametric != 0 {
                return Err((l.line, "parametric nodes are not supported".into()));
            }
            tags.clear();
            for _ in 0..n {
                tags.push(fixed::<u64, 1>(l)?[0]);
            }
            for &t in &tags {
                let x = fixed::<f64, 3>(l)?;
                if let Some(bad) = x.iter().find(|v| !v.is_finite()) {
                    return Err((l.line, format!("node {t}: coordinate {bad} is not a finite number")));
                }
                index.insert(t, self.coords.len() as u32);
                self.coords.push(x);
            }
        }
        self.node_index = Some(index);
        Ok(())
    }

    fn elements(&mut self, l: &mut Lines) -> PResult<()> {
        let Some(index) = &self.node_index else {
            return Err((l.line, "$Elements before $Nodes: save the mesh with Gmsh (ASCII 4.1), which writes $Nodes first".into()));
        };
        let [blocks, ..] = fixed::<u64, 4>(l)?;
        for _ in 0..blocks {
            let b: Vec<i64> = take(l, 4)?;
            let (d, ent, ty, n) = (b[0] as usize, b[1], b[2], b[3] as usize);
            let k = match ty {
                15 => 1,
                1 => 2,
                2 => 3,
                4 => 4,
                _ => return Err((l.line, format!("element type {ty} is not supported (only P1: points, lines, triangles, tetrahedra)"))),
            };
            let mut nodes = Vec::with_capacity(n * k);
            for _ in 0..n {
                // the element's tag, then its k node tags
                let v = numbers::<u64, 5>(l, k + 1)?;
                for &t in &v[1..=k] {
                    nodes.push(index.get(t).ok_or((l.line, format!("element refers to node {t}, which is not in $Nodes")))?);
                }
            }
            self.blocks.push(Block { dim: d, entity: ent, nodes });
        }
        Ok(())
    }

    /// The cells of the top dimension, and the facets one lower that carry a
    /// physical group (a named boundary).
    fn into_mesh(self) -> PResult<Mesh> {
        let Raw { names, entity_phys, coords, blocks, seen_format, .. } = self;
        if !seen_format {
            return Err((1, "no $MeshFormat section: not a Gmsh .msh file".into()));
        }
        let dim = blocks.iter().filter(|b| b.dim >= 2 && !b.nodes.is_empty()).map(|b| b.dim).max().unwrap_or(0);
        let mut cells = Vec::with_capacity(blocks.iter().filter(|b| b.dim == dim).map(|b| b.nodes.len()).sum());
        let mut facets = Vec::new();
        let mut facet_tags = Vec::new();
        let mut boundary_names: Vec<String> = Vec::new();
        let (mut cell_groups, mut group_names) = (Vec::new(), Vec::<String>::new());
        for Block { dim: d, entity: ent, nodes } in &blocks {
            if *d == dim {
                cells.extend_from_slice(nodes);
                let group = entity_phys
                    .get(&(*d, *ent))
                    .and_then(|v| v.first())
                    .map(|p| names.get(&(*d, *p)).cloned().unwrap_or_else(|| format!("{p}")));
                let g = match group {
                    None => u32::MAX,
                    Some(name) => match group_names.iter().position(|g| *g == name) {
                        Some(i) => i as u32,
                        None => {
                            group_names.push(name);
                            group_names.len() as u32 - 1
                        }
                    },
                };
                cell_groups.resize(cells.len() / (dim + 1), g);
            } else if *d + 1 == dim {
                let mut tags = Vec::new();
                for p in entity_phys.get(&(*d, *ent)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    let name = names.get(&(*d, *p)).cloned().unwrap_or_else(|| format!("{p}"));
                    tags.push(match boundary_names.iter().position(|b| *b == name) {
                        Some(i) => i as u32,
                        None => {
                            boundary_names.push(name);
                            boundary_names.len() as u32 - 1
                        }
                    });
                }
                // each facet once per group of its entity, in the file's order
                for f in nodes.chunks_exact(dim) {
                    for &t in &tags {
                        facets.extend_from_slice(f);
                        facet_tags.push(t);
                    }
                }
            }
        }
        if dim == 2 && coords.iter().any(|x| x[2] != 0.0) {
            return Err((0, "a 2D mesh must lie in the plane z = 0".into()));
        }
        if group_names.is_empty() {
            cell_groups.clear();
        }
        Ok(Mesh { facets, facet_tags, boundary_names, cell_groups, group_names, ..Mesh::new(dim.max(2), coords, cells) })
    }
}

fn take<T: std::str::FromStr>(l: &mut Lines, want: usize) -> PResult<Vec<T>> {
    let s = l_next(l)?;
    nums(l, s, want)
}

/// The next line's first N numbers (it has exactly N or more).
fn fixed<T: std::str::FromStr + Default + Copy, const N: usize>(l: &mut Lines) -> PResult<[T; N]> {
    numbers(l, N)
}

/// The next line's numbers, at least `want` of them, the first N kept (the
/// rest of the array default): no allocation, for the per-node and
/// per-element lines.
fn numbers<T: std::str::FromStr + Default + Copy, const N: usize>(l: &mut Lines, want: usize) -> PResult<[T; N]> {
    let s = l_next(l)?;
    let mut out = [T::default(); N];
    let mut count = 0;
    for t in s.split_whitespace() {
        let v = t.parse::<T>().map_err(|_| (l.line, format!("expected numbers, found `{s}`")))?;
        if let Some(o) = out.get_mut(count) {
            *o = v;
        }
        count += 1;
    }
    if count < want {
        return Err((l.line, format!("expected at least {want} numbers, found {count}")));
    }
    Ok(out)
}

fn l_next<'a>(l: &mut Lines<'a>) -> PResult<&'a str> {
    l.next().ok_or((l.line, "unexpected end of file".to_string()))
}
