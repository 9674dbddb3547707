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
    node_index: HashMap<u64, u32>,
    coords: Vec<[f64; 3]>,
    /// (element dim, entity tag, node tags, line)
    elems: Vec<(usize, i64, Vec<u64>, usize)>,
    seen_format: bool,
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
        let h: Vec<u64> = take(l, 4)?;
        let blocks = h[0] as usize;
        self.coords.reserve(h[1] as usize);
        for _ in 0..blocks {
            let b: Vec<i64> = take(l, 4)?;
            if b[2] != 0 {
                return Err((l.line, "parametric nodes are not supported".into()));
            }
            let n = b[3] as usize;
            let mut tags = Vec::with_capacity(n);
            for _ in 0..n {
                tags.push(take::<u64>(l, 1)?[0]);
            }
            for t in tags {
                let x: Vec<f64> = take(l, 3)?;
                if let Some(bad) = x.iter().find(|v| !v.is_finite()) {
                    return Err((l.line, format!("node {t}: coordinate {bad} is not a finite number")));
                }
                self.node_index.insert(t, self.coords.len() as u32);
                self.coords.push([x[0], x[1], x[2]]);
            }
        }
        Ok(())
    }

    fn elements(&mut self, l: &mut Lines) -> PResult<()> {
        let h: Vec<u64> = take(l, 4)?;
        for _ in 0..h[0] {
            let b: Vec<i64> = take(l, 4)?;
            let (d, ent, ty, n) = (b[0] as usize, b[1], b[2], b[3] as usize);
            let k = match ty {
                15 => 1,
                1 => 2,
                2 => 3,
                4 => 4,
                _ => return Err((l.line, format!("element type {ty} is not supported (only P1: points, lines, triangles, tetrahedra)"))),
            };
            for _ in 0..n {
                let v: Vec<u64> = take(l, k + 1)?;
                self.elems.push((d, ent, v[1..=k].to_vec(), l.line));
            }
        }
        Ok(())
    }

    /// The cells of the top dimension, and the facets one lower that carry a
    /// physical group (a named boundary).
    fn into_mesh(self) -> PResult<Mesh> {
        let Raw { names, entity_phys, node_index, coords, elems, seen_format } = self;
        if !seen_format {
            return Err((1, "no $MeshFormat section: not a Gmsh .msh file".into()));
        }
        let dim = elems.iter().filter(|e| e.0 >= 2).map(|e| e.0).max().unwrap_or(0);
        let mut cells = Vec::new();
        let mut facets = Vec::new();
        let mut facet_tags = Vec::new();
        let mut boundary_names: Vec<String> = Vec::new();
        let (mut cell_groups, mut group_names) = (Vec::new(), Vec::<String>::new());
        for (d, ent, nodes, line) in &elems {
            let ids: Result<Vec<u32>, _> = nodes
                .iter()
                .map(|t| node_index.get(t).copied().ok_or((*line, format!("element refers to node {t}, which is not in $Nodes"))))
                .collect();
            let ids = ids?;
            if *d == dim {
                cells.extend_from_slice(&ids);
                let group = entity_phys
                    .get(&(*d, *ent))
                    .and_then(|v| v.first())
                    .map(|p| names.get(&(*d, *p)).cloned().unwrap_or_else(|| format!("{p}")));
                cell_groups.push(match group {
                    None => u32::MAX,
                    Some(name) => match group_names.iter().position(|g| *g == name) {
                        Some(i) => i as u32,
                        None => {
                            group_names.push(name);
                            group_names.len() as u32 - 1
                        }
                    },
                });
            } else if *d + 1 == dim {
                for p in entity_phys.get(&(*d, *ent)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    let name = names.get(&(*d, *p)).cloned().unwrap_or_else(|| format!("{p}"));
                    let tag = match boundary_names.iter().position(|b| *b == name) {
                        Some(i) => i,
                        None => {
                            boundary_names.push(name);
                            boundary_names.len() - 1
                        }
                    };
                    facets.extend_from_slice(&ids);
                    facet_tags.push(tag as u32);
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

fn l_next<'a>(l: &mut Lines<'a>) -> PResult<&'a str> {
    l.next().ok_or((l.line, "unexpected end of file".to_string()))
}
