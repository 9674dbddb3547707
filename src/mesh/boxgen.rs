//! Structured P1 meshes of boxes.
//!
//! 2D: every quad is cut into two triangles along its (min, max) diagonal.
//! 3D: every hexahedron is cut into the six Kuhn tetrahedra around its main
//! diagonal, which is conforming across hexahedra; on each box face this is
//! again the 2D pattern. Boundaries: `xmin xmax ymin ymax (zmin zmax)`.
//! Natural node numbering: i + (nx+1)(j + (ny+1)k); the first node of every
//! cell is the lowest corner of its quad/hexahedron.
use super::Mesh;

pub fn box_mesh(min: [f64; 3], max: [f64; 3], cells: &[usize]) -> Mesh {
    let dim = cells.len();
    assert!(dim == 2 || dim == 3, "box meshes are 2D or 3D");
    let n = [cells[0], cells[1], if dim == 3 { cells[2] } else { 0 }];
    let (px, py) = (n[0] + 1, n[1] + 1);
    let pz = if dim == 3 { n[2] + 1 } else { 1 };
    let id = |i: usize, j: usize, k: usize| (i + px * (j + py * k)) as u32;
    let mut coords = Vec::with_capacity(px * py * pz);
    for k in 0..pz {
        for j in 0..py {
            for i in 0..px {
                let t = |a: usize, na: usize, d: usize| if na == 0 { min[d] } else { min[d] + (max[d] - min[d]) * a as f64 / na as f64 };
                coords.push([t(i, n[0], 0), t(j, n[1], 1), if dim == 3 { t(k, n[2], 2) } else { 0.0 }]);
            }
        }
    }
    let mut cellv = Vec::new();
    let mut facets = Vec::new();
    let mut tags = Vec::new();
    let names: Vec<String> = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"][..2 * dim].iter().map(|s| s.to_string()).collect();
    if dim == 2 {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let (a, b, c, d) = (id(i, j, 0), id(i + 1, j, 0), id(i + 1, j + 1, 0), id(i, j + 1, 0));
                cellv.extend_from_slice(&[a, b, c, a, c, d]);
            }
        }
        for j in 0..n[1] {
            facets.extend_from_slice(&[id(0, j, 0), id(0, j + 1, 0), id(n[0], j, 0), id(n[0], j + 1, 0)]);
            tags.extend_from_slice(&[0, 1]);
        }
        for i in 0..n[0] {
            facets.extend_from_slice(&[id(i, 0, 0), id(i + 1, 0, 0), id(i, n[1], 0), id(i + 1, n[1], 0)]);
            tags.extend_from_slice(&[2, 3]);
        }
    } else {
        const PERMS: [[usize; 3]; 6] = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    for p in PERMS {
                        let mut v = [i, j, k];
                        cellv.push(id(v[0], v[1], v[2]));
                        for &axis in &p[..2] {
                            v[axis] += 1;
                            cellv.push(id(v[0], v[1], v[2]));
                        }
                        cellv.push(id(i + 1, j + 1, k + 1));
                    }
                }
            }
        }
        // Face (axis a fixed at index s): local axes (b, c); the two triangles
        // share the diagonal from the face's lowest to its highest corner.
        for (a, b, c) in [(0usize, 1usize, 2usize), (1, 0, 2), (2, 0, 1)] {
            for (side, s) in [(0u32, 0usize), (1, n[a])] {
                for q in 0..n[c] {
                    for p in 0..n[b] {
                        let at = |pb: usize, qc: usize| {
                            let mut v = [0; 3];
                            v[a] = s;
                            v[b] = pb;
                            v[c] = qc;
                            id(v[0], v[1], v[2])
                        };
                        facets.extend_from_slice(&[at(p, q), at(p + 1, q), at(p + 1, q + 1), at(p, q), at(p, q + 1), at(p + 1, q + 1)]);
                        let t = 2 * a as u32 + side;
                        tags.extend_from_slice(&[t, t]);
                    }
                }
            }
        }
    }
    Mesh { facets, facet_tags: tags, boundary_names: names, ..Mesh::new(dim, coords, cellv) }
}
