//! The meshfree region placed around a scene's cracks, when the scene has a
//! box mesh and cracks but names no region (`[meshfree]` absent, or without
//! `min` and `max`). The rule, in FE cells h (the box mesh's largest cell
//! side):
//!
//! 1. the box around a crack's points (or a group's: below), widened by
//!    `margin` cells on every side (default: the overlap's layers +
//!    [`CORE_CELLS`]): every tip then lies `margin − layers` cells inside
//!    the core, away from the band;
//! 2. snapped outward to the mesh lines (Ξ is whole cells) and clipped to
//!    the mesh (a crack mouth on the body's boundary stays a mouth: no
//!    overlap forms on a face of the body);
//! 3. particle spacing δ = h / [`CELLS_PER_SPACING`] unless the scene gives
//!    `meshfree.spacing`; on a lattice, δ is then shrunk by steps of 1.3 %
//!    until no particle lies within δ/100 of a crack (a particle on a crack
//!    sees both faces); when no step does, the box grows by one FE cell in
//!    one coordinate and the steps are tried again.
//!
//! Each crack gets its box; two boxes closer than [`GAP_CELLS`] FE cells
//! (or overlapping) merge into the box round both cracks, until no two
//! are that close: cracks far apart get a patch each, and the region is
//! their union (`meshfree.patches = "one"` puts all in one box, as does a
//! cloud that is neither a lattice nor a jittered one: a jittered cloud is
//! jittered per patch, but not cleared of the cracks by step 3). The
//! scene can override `margin`, `spacing` and every other `[meshfree]`
//! key.
//!
//! On a Gmsh mesh the same rule runs with two changes: h is the local cell
//! size at the cracks ([`local_size`]), and the box is clipped to the
//! mesh's bounding box but not snapped (an unstructured mesh has no mesh
//! lines, [`region_box_unstructured`]). The cells its faces cut stay in
//! Ω_I with α_I = 1, Ξ is the outer layers of the cells wholly inside, and
//! the lattice particles that no cell of Ξ or of the core holds are
//! dropped (`problem::geometry`). A crack's mouth must then lie on a face
//! of the mesh's bounding box, where the box's face is ([`on_boundary`]).
use crate::coupling::Locator;
use crate::crack::Crack;
use crate::mesh::{Csr, Mesh};

/// The default margin is the overlap's layers plus this many FE cells: a
/// tip then lies this far inside the meshfree core.
pub const CORE_CELLS: f64 = 5.0;
/// The default particle spacing is the FE cell size over this.
pub const CELLS_PER_SPACING: f64 = 2.5;
/// Above this many particles the spacing is not checked here (the memory
/// guard refuses such a cloud before anything is allocated).
const MAX_PARTICLES: f64 = 2e7;
/// How close (in δ) a lattice particle may come to a crack.
const CLEARANCE: f64 = 1e-2;

/// Two boxes of cracks closer than this many FE cells share one box.
pub const GAP_CELLS: f64 = 2.0;

/// The first pair of boxes (a, b), a < b, that overlap or lie closer than
/// `gap` in every coordinate (their boxes grown by gap/2 meet).
pub fn close_pair(dim: usize, boxes: &[([f64; 3], [f64; 3])], gap: f64) -> Option<(usize, usize)> {
    let tol = 1e-9 * gap;
    (0..boxes.len()).flat_map(|a| (a + 1..boxes.len()).map(move |b| (a, b))).find(|&(a, b)| {
        let ((amin, amax), (bmin, bmax)) = (boxes[a], boxes[b]);
        (0..dim).all(|k| amin[k] < bmax[k] + gap - tol && bmin[k] < amax[k] + gap - tol)
    })
}

/// How a region was placed (reported in `summary.json`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placed {
    /// The margin around the cracks, in FE cells.
    pub margin_cells: f64,
    /// The FE cell size h the margin is counted in.
    pub cell_size: f64,
}

/// The box of step 1–2 for the crack points `points` on the box mesh
/// `lo..hi` with `cells` cells per direction.
pub fn region_box(dim: usize, lo: [f64; 3], hi: [f64; 3], cells: &[usize], points: &[[f64; 3]], margin_cells: f64) -> ([f64; 3], [f64; 3]) {
    let cell: Vec<f64> = (0..dim).map(|k| (hi[k] - lo[k]) / cells[k] as f64).collect();
    let h = cell_size(dim, lo, hi, cells);
    let (mut min, mut max) = ([0.0; 3], [0.0; 3]);
    for k in 0..dim {
        let a = points.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min) - margin_cells * h;
        let b = points.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max) + margin_cells * h;
        // the mesh line at or below a, at or above b (by index: exact on the lines)
        let ia = (((a - lo[k]) / cell[k]) + 1e-9).floor().max(0.0) as usize;
        let ib = ((((b - lo[k]) / cell[k]) - 1e-9).ceil().max(0.0) as usize).min(cells[k]);
        min[k] = if ia == 0 { lo[k] } else { lo[k] + cell[k] * ia as f64 };
        max[k] = if ib == cells[k] { hi[k] } else { lo[k] + cell[k] * ib as f64 };
    }
    (min, max)
}

/// Steps 1–2 on an unstructured mesh: the box around `points` widened by
/// `margin_cells` × h on every side and clipped to the mesh's bounding box
/// `lo..hi`.
pub fn region_box_unstructured(
    dim: usize,
    lo: [f64; 3],
    hi: [f64; 3],
    points: &[[f64; 3]],
    margin_cells: f64,
    h: f64,
) -> ([f64; 3], [f64; 3]) {
    let (mut min, mut max) = ([0.0; 3], [0.0; 3]);
    for k in 0..dim {
        min[k] = (points.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min) - margin_cells * h).max(lo[k]);
        max[k] = (points.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max) + margin_cells * h).min(hi[k]);
    }
    (min, max)
}

/// The FE cell size h at the cracks on an unstructured mesh: the largest
/// mean edge length of the cells holding the points `points` (a point in
/// no cell is skipped; None when none lies in one).
pub fn local_size(mesh: &Mesh, at: &Locator, points: &[[f64; 3]]) -> Option<f64> {
    let n = mesh.nodes_per_cell();
    let mut x = [[0.0; 3]; 4];
    let mut h: Option<f64> = None;
    for p in points {
        let Some((c, _)) = at.find(mesh, p) else { continue };
        mesh.cell_coords(c as usize, &mut x);
        let (mut sum, mut edges) = (0.0, 0);
        for a in 0..n {
            for b in a + 1..n {
                sum += (0..3).map(|k| (x[a][k] - x[b][k]).powi(2)).sum::<f64>().sqrt();
                edges += 1;
            }
        }
        let mean = sum / edges as f64;
        h = Some(h.map_or(mean, |h| h.max(mean)));
    }
    h
}

/// Whether x lies on the boundary of the mesh: x is in cell `c` with
/// barycentric coordinates `l`, on the sub-simplex of the nodes where l is
/// not zero (a facet, an edge or a node), which is on the boundary when a
/// facet holding it belongs to one cell only.
pub fn on_boundary(mesh: &Mesh, node_cells: &Csr, c: u32, l: &[f64; 4]) -> bool {
    let n = mesh.nodes_per_cell();
    let nodes = mesh.cell(c as usize);
    let sub: Vec<u32> = (0..n).filter(|&a| l[a].abs() >= 1e-9).map(|a| nodes[a]).collect();
    if sub.len() == n {
        return false;
    }
    let holds = |d: u32, vs: &[u32]| vs.iter().all(|v| mesh.cell(d as usize).contains(v));
    // the facets holding `sub`: of each cell holding it, its facets (all but
    // one node) holding it; a boundary facet has no other cell
    node_cells.row(sub[0] as usize).iter().filter(|&&d| holds(d, &sub)).any(|&d| {
        let cell = mesh.cell(d as usize);
        (0..n).filter(|&a| !sub.contains(&cell[a])).any(|a| {
            let facet: Vec<u32> = (0..n).filter(|&b| b != a).map(|b| cell[b]).collect();
            !node_cells.row(facet[0] as usize).iter().any(|&e| e != d && holds(e, &facet))
        })
    })
}

/// Step 3 on an unstructured mesh, with the fallback of [`clear_region`]:
/// when no spacing clears the cracks, the box grows by h/2 in one
/// coordinate (at its max side, or its min side where the max is the
/// body's), the first coordinate that works.
pub fn clear_region_unstructured(
    dim: usize,
    (lo, hi): ([f64; 3], [f64; 3]),
    (min, max): ([f64; 3], [f64; 3]),
    h: f64,
    target: f64,
    cracks: &[Crack],
) -> Option<([f64; 3], [f64; 3], f64)> {
    clear_or_grow(dim, (min, max), target, cracks, |k, mut a, mut b| {
        if b[k] + 0.25 * h < hi[k] {
            b[k] = (b[k] + 0.5 * h).min(hi[k]);
        } else if a[k] - 0.25 * h > lo[k] {
            a[k] = (a[k] - 0.5 * h).max(lo[k]);
        } else {
            return None;
        }
        Some((a, b))
    })
}

/// Step 3, then the box `grow(k, min, max)` gives (None where it cannot
/// grow in coordinate k), the first coordinate that clears the cracks.
fn clear_or_grow(
    dim: usize,
    (min, max): ([f64; 3], [f64; 3]),
    target: f64,
    cracks: &[Crack],
    grow: impl Fn(usize, [f64; 3], [f64; 3]) -> Option<([f64; 3], [f64; 3])>,
) -> Option<([f64; 3], [f64; 3], f64)> {
    if let Some(d) = clear_spacing(dim, min, max, target, cracks) {
        return Some((min, max, d));
    }
    (0..dim).find_map(|k| {
        let (a, b) = grow(k, min, max)?;
        clear_spacing(dim, a, b, target, cracks).map(|d| (a, b, d))
    })
}

/// The FE cell size h of a box mesh (its largest cell side).
pub fn cell_size(dim: usize, lo: [f64; 3], hi: [f64; 3], cells: &[usize]) -> f64 {
    (0..dim).map(|k| (hi[k] - lo[k]) / cells[k] as f64).fold(0.0, f64::max)
}

/// The FE cell size of any simplex mesh where the box `lo..hi` lies: the
/// mean over the cells whose bounding boxes meet it of |det J|^(1/d), the
/// side of the cube that d! such cells would fill (h for a box mesh's Kuhn
/// simplices, so the same measure as [`cell_size`]; 0.89 × the edge of a
/// regular tetrahedron). None when no cell meets the box.
pub fn cell_size_in(mesh: &Mesh, lo: [f64; 3], hi: [f64; 3]) -> Option<f64> {
    let d = mesh.dim;
    let (mut x, mut grads) = ([[0.0; 3]; 4], [[0.0; 3]; 4]);
    let (mut sum, mut n) = (0.0, 0usize);
    for c in 0..mesh.n_cells() {
        mesh.cell_coords(c, &mut x);
        let meets = (0..d).all(|k| {
            let (a, b) = x[..=d].iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[k]), b.max(p[k])));
            b > lo[k] && a < hi[k]
        });
        if !meets {
            continue;
        }
        // |det J| = d! × the cell's volume (a degenerate cell has none)
        if let Some(volume) = crate::fe::p1_gradients(d, &x, &mut grads) {
            let factorial = if d == 2 { 2.0 } else { 6.0 };
            sum += (factorial * volume).powf(1.0 / d as f64);
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Step 3: the largest spacing ≤ `target` (in steps of 1.3 %) whose lattice
/// keeps every particle `CLEARANCE` δ away from every crack; None when 60
/// steps find none.
pub fn clear_spacing(dim: usize, min: [f64; 3], max: [f64; 3], target: f64, cracks: &[Crack]) -> Option<f64> {
    // the count at the smallest spacing tried
    let count: f64 = (0..dim).map(|k| (max[k] - min[k]) / (target / 1.013f64.powi(59)) + 1.0).product();
    if count.is_nan() || count > MAX_PARTICLES {
        // no lattice built here for a cloud the memory guard will refuse
        return Some(target);
    }
    (0..60).map(|j| target / 1.013f64.powi(j)).find(|&d| {
        let pos = crate::particles::lattice(dim, min, max, d);
        cracks.iter().all(|c| pos.iter().all(|p| c.distance_to(p) > CLEARANCE * d))
    })
}

/// Step 3 with the fallback: when no spacing clears the cracks (a crack
/// along a lattice diagonal of a square box, say), the box grows by one FE
/// cell in one coordinate (at its max side, or its min side where the max
/// is the body's), the first coordinate that works. Returns the box and δ.
pub fn clear_region(
    dim: usize,
    (lo, hi, cells): ([f64; 3], [f64; 3], &[usize]),
    (min, max): ([f64; 3], [f64; 3]),
    target: f64,
    cracks: &[Crack],
) -> Option<([f64; 3], [f64; 3], f64)> {
    clear_or_grow(dim, (min, max), target, cracks, |k, mut a, mut b| {
        let h = (hi[k] - lo[k]) / cells[k] as f64;
        // the next mesh line by index, exact on the lines
        let line = |x: f64| ((x - lo[k]) / h).round();
        if b[k] + 0.5 * h < hi[k] {
            let i = line(b[k]) + 1.0;
            b[k] = if i as usize >= cells[k] { hi[k] } else { lo[k] + h * i };
        } else if a[k] - 0.5 * h > lo[k] {
            let i = line(a[k]) - 1.0;
            a[k] = if i <= 0.0 { lo[k] } else { lo[k] + h * i };
        } else {
            return None;
        }
        Some((a, b))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crack::Criterion;

    #[test]
    fn boxes_closer_than_the_gap_pair_up() {
        let b = |x0: f64, x1: f64| ([x0, 0.0, 0.0], [x1, 1.0, 0.0]);
        // 0.3 apart along x: paired at a gap of 0.4, not at 0.2
        let boxes = [b(0.0, 1.0), b(1.3, 2.0), b(5.0, 6.0)];
        assert_eq!(close_pair(2, &boxes, 0.4), Some((0, 1)));
        assert_eq!(close_pair(2, &boxes, 0.2), None);
        // apart in y alone is apart
        let above = [b(0.0, 1.0), ([0.0, 1.5, 0.0], [1.0, 2.0, 0.0])];
        assert_eq!(close_pair(2, &above, 0.4), None);
        assert_eq!(close_pair(2, &above, 0.6), Some((0, 1)));
        // overlapping boxes always pair
        assert_eq!(close_pair(2, &[b(0.0, 1.0), b(0.5, 1.5)], 0.0), Some((0, 1)));
    }

    #[test]
    fn the_edge_crack_box_is_snapped_clipped_and_keeps_the_mouth() {
        // crack_plate_2d: [0, 2]² with 20 cells, crack (0, 1) → (0.5, 1)
        let (lo, hi) = ([0.0, 0.0, 0.0], [2.0, 2.0, 0.0]);
        let pts = [[0.0, 1.0, 0.0], [0.5, 1.0, 0.0]];
        let (min, max) = region_box(2, lo, hi, &[20, 20], &pts, 6.0);
        assert_eq!(min[0], 0.0, "clipped to the body: the mouth stays on the boundary");
        for (got, want) in [(max[0], 1.1), (min[1], 0.4), (max[1], 1.6)] {
            assert!((got - want).abs() < 1e-12, "{got} against {want}");
        }
        // a margin off the mesh lines rounds outward to them
        let (min, max) = region_box(2, lo, hi, &[20, 20], &pts, 2.5);
        for (got, want) in [(max[0], 0.8), (min[1], 0.7), (max[1], 1.3)] {
            assert!((got - want).abs() < 1e-12, "{got} against {want}");
        }
        let crack = Crack::new(0, 2, pts.to_vec(), Criterion::Visibility, min, max).unwrap();
        assert_eq!(crack.tip_frames().len(), 1, "the end on x = 0 is a mouth, not a tip");
    }

    #[test]
    fn the_cell_size_in_a_box_is_a_box_meshs_cell_side() {
        // Kuhn simplices of cells 0.25 × 0.5 (× 0.125): h = (cell volume)^(1/d)
        let m = crate::mesh::box_mesh([0.0; 3], [1.0, 1.0, 0.0], &[4, 2]);
        let h = cell_size_in(&m, [0.3, 0.3, 0.0], [0.6, 0.6, 0.0]).unwrap();
        assert!((h - 0.125f64.sqrt()).abs() < 1e-14, "{h}");
        let m = crate::mesh::box_mesh([0.0; 3], [1.0, 1.0, 0.5], &[4, 4, 4]);
        let h = cell_size_in(&m, [0.3, 0.3, 0.1], [0.6, 0.6, 0.2]).unwrap();
        assert!((h - (0.25f64 * 0.25 * 0.125).cbrt()).abs() < 1e-14, "{h}");
        assert_eq!(cell_size_in(&m, [2.0; 3], [3.0; 3]), None, "no cell meets a box outside the mesh");
    }

    #[test]
    fn on_a_gmsh_mesh_the_box_is_clipped_not_snapped_and_the_boundary_is_found() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/meshes");
        let m = crate::mesh::read_gmsh(&dir.join("plate_hole_2d.msh")).unwrap();
        let (all, nc) = (Locator::new(&m, (0..m.n_cells() as u32).collect()), m.node_cells());
        let boundary = |x: [f64; 3]| {
            let (c, l) = all.find(&m, &x).expect("in the body");
            on_boundary(&m, &nc, c, &l)
        };
        // a node of the hole's arc, a point on an edge x = 0, a point inside
        let arc = m.coords().iter().copied().find(|x| (x[0].hypot(x[1]) - 1.0).abs() < 1e-9 && x[0] > 0.3 && x[1] > 0.3).unwrap();
        assert!(boundary(arc), "{arc:?} on the hole");
        assert!(boundary([0.0, 5.0, 0.0]), "on x = 0");
        assert!(!boundary([5.0, 5.0, 0.0]), "inside");
        assert!(all.find(&m, &[0.2, 0.2, 0.0]).is_none(), "in the hole");
        // h: the mean edge of the cell at the point; the box clipped at x = 0, off the mesh lines
        let h = local_size(&m, &all, &[[0.0, 5.0, 0.0], [1.5, 5.0, 0.0]]).unwrap();
        assert!(h > 0.1 && h < 2.0, "{h}");
        let (min, max) = region_box_unstructured(2, [0.0; 3], [10.0, 10.0, 0.0], &[[0.0, 5.0, 0.0], [1.5, 5.0, 0.0]], 3.0, h);
        assert_eq!(min[0], 0.0);
        for (got, want) in [(max[0], 1.5 + 3.0 * h), (min[1], 5.0 - 3.0 * h), (max[1], 5.0 + 3.0 * h)] {
            assert!((got - want).abs() < 1e-12, "{got} against {want}");
        }
    }

    #[test]
    fn the_spacing_steps_off_a_lattice_row_on_the_crack() {
        let (min, max) = ([0.0, 0.4, 0.0], [1.1, 1.6, 0.0]);
        let crack = Crack::new(0, 2, vec![[0.0, 1.0, 0.0], [0.5, 1.0, 0.0]], Criterion::Visibility, min, max).unwrap();
        // δ = 0.04 puts a row on y = 1 (0.4 + 15 δ)
        let d = clear_spacing(2, min, max, 0.04, std::slice::from_ref(&crack)).unwrap();
        assert!(d < 0.04 && d > 0.037, "{d}");
        let pos = crate::particles::lattice(2, min, max, d);
        assert!(pos.iter().all(|p| (p[1] - 1.0).abs() > 1e-2 * d || p[0] > 0.5));
    }
}
