//! Cracks in the meshfree region: a polyline in 2D, a planar polygon or a
//! disc (a penny crack) in 3D.
//!
//! * Visibility: particle i does not influence x when the segment x_i → x
//!   crosses the crack; its weight there is zero (the crack faces are then
//!   traction-free: no stiffness couples the two sides).
//! * Diffraction (2D): a blocked ray bends around the nearer crack tip x_c
//!   (an end of the polyline inside the region; an end on its boundary is a mouth),
//!   d = ((s1 + s2)/s0)^2 s0 with s0 = |x − x_i|, s1 = |x_i − x_c|,
//!   s2 = |x − x_c| (Organ et al. 1996), which is continuous around the tip.
//!
//! Only scenes with a crack build one; `tests()` counts the segment tests run.
use std::cell::Cell;

use crate::mesh::{cross, dot, sub};

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Criterion {
    Visibility,
    Diffraction,
}

#[derive(Clone, Debug)]
pub struct Crack {
    pub points: Vec<[f64; 3]>,
    /// The points as the scene gave them (`points` pushes a mouth a little
    /// out of the region).
    pub given: Vec<[f64; 3]>,
    pub criterion: Criterion,
    /// 3D: unit normal and two in-plane axes of the polygon.
    frame: Option<([f64; 3], [f64; 3], [f64; 3])>,
    /// 2D: the polyline's ends inside the region (an end on the region's
    /// boundary is a crack mouth, not a tip).
    tips: Vec<[f64; 3]>,
    /// 3D disc: its centre and radius (`points` is then its rim, a 64-gon,
    /// and `in_polygon` the exact disc).
    disc: Option<([f64; 3], f64)>,
    /// 3D: the fronts the stress intensity factors run along.
    fronts: Vec<Front>,
}

/// A 3D crack front along which K_I, K_II and K_III are computed: a
/// polygon's edge that runs from the region's boundary to its boundary (a
/// through crack), or a disc's rim. An edge between two corners inside the
/// region gets none: the corners are singular points of their own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Front {
    /// From a to b; `e1` is the in-plane unit normal out of the crack.
    Straight { a: [f64; 3], b: [f64; 3], e1: [f64; 3] },
    /// The rim of a disc; (u, v, n) is a right-handed frame, n the normal.
    Circle { center: [f64; 3], radius: f64, u: [f64; 3], v: [f64; 3] },
}

impl Front {
    /// The point of the front where the path a → front → b is shortest,
    /// and its length: golden-section search along a straight front (the
    /// length is convex there), a coarse scan and a golden-section search
    /// round a rim.
    fn bend_point(&self, a: &[f64; 3], b: &[f64; 3]) -> ([f64; 3], f64) {
        let len = |p: [f64; 3]| norm(sub(*a, p)) + norm(sub(*b, p));
        let golden = |f: &dyn Fn(f64) -> [f64; 3], mut lo: f64, mut hi: f64| {
            let r = 0.5 * (5f64.sqrt() - 1.0);
            for _ in 0..60 {
                let (m1, m2) = (hi - r * (hi - lo), lo + r * (hi - lo));
                if len(f(m1)) < len(f(m2)) {
                    hi = m2;
                } else {
                    lo = m1;
                }
            }
            let p = f(0.5 * (lo + hi));
            (p, len(p))
        };
        match *self {
            Front::Straight { a: p, b: q, .. } => golden(&|t| [0, 1, 2].map(|k| p[k] + t * (q[k] - p[k])), 0.0, 1.0),
            Front::Circle { center, radius, u, v } => {
                let at = |phi: f64| {
                    let (s, c) = phi.sin_cos();
                    [0, 1, 2].map(|k| center[k] + radius * (c * u[k] + s * v[k]))
                };
                const SCAN: usize = 64;
                let step = 2.0 * std::f64::consts::PI / SCAN as f64;
                let best = (0..SCAN).min_by(|&i, &j| len(at(i as f64 * step)).total_cmp(&len(at(j as f64 * step)))).expect("a scan");
                golden(&at, (best as f64 - 1.0) * step, (best as f64 + 1.0) * step)
            }
        }
    }
}

/// Vertices of the polygon that stands for a disc's rim (visibility uses the
/// exact disc; the rim serves the cell tests and the region's placement).
const RIM: usize = 64;

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum CrackError {
    #[error("crack[{index}].points: {why}")]
    Shape { index: usize, why: String },
    #[error("particle {particle} at {point:?} lies on crack[{index}] (within {tol:.1e}): it would see both faces and bridge the crack; shift the cloud (meshfree.spacing, or the region) so that no particle sits on a crack")]
    ParticleOnCrack { index: usize, particle: usize, point: [f64; 3], tol: f64 },
    /// `tip`: a 2D tip (x, y), or a point of a 3D front (x, y, z).
    #[error("crack[{index}]: the SIF domain around the tip at {tip:?} (radius {radius:.4}) reaches a zone of another material, and the interaction integral assumes one material: move the zone (material.zone) at least that far from the tip")]
    MixedTipDomain { index: usize, tip: Vec<f64>, radius: f64 },
    #[error("crack[{index}].points: point {point:?} lies outside the meshfree region {min:?}..{max:?}")]
    Outside { index: usize, point: [f64; 3], min: [f64; 3], max: [f64; 3] },
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

impl Crack {
    pub fn new(
        index: usize,
        dim: usize,
        points: Vec<[f64; 3]>,
        criterion: Criterion,
        min: [f64; 3],
        max: [f64; 3],
    ) -> Result<Crack, CrackError> {
        let bad = |why: &str| CrackError::Shape { index, why: why.to_string() };
        for p in &points {
            let tol = 1e-12 * norm(sub(max, min));
            if (0..dim).any(|k| p[k] < min[k] - tol || p[k] > max[k] + tol) {
                return Err(CrackError::Outside { index, point: *p, min, max });
            }
        }
        let frame = if dim == 2 {
            if points.len() < 2 {
                return Err(bad("a 2D crack needs at least 2 points (a polyline)"));
            }
            None
        } else {
            if points.len() < 3 {
                return Err(bad("a 3D crack needs at least 3 points (a planar polygon)"));
            }
            let n = cross(sub(points[1], points[0]), sub(points[2], points[0]));
            if norm(n) == 0.0 {
                return Err(bad("the first three points are collinear"));
            }
            let n = [n[0] / norm(n), n[1] / norm(n), n[2] / norm(n)];
            let scale = norm(sub(points[1], points[0]));
            if points.iter().any(|p| dot(sub(*p, points[0]), n).abs() > 1e-9 * scale) {
                return Err(bad("the polygon is not planar"));
            }
            let e1 = sub(points[1], points[0]);
            let e1 = [e1[0] / norm(e1), e1[1] / norm(e1), e1[2] / norm(e1)];
            Some((n, e1, cross(n, e1)))
        };
        let on_boundary = |p: &[f64; 3]| (0..dim).any(|k| (p[k] - min[k]).abs() < 1e-12 || (p[k] - max[k]).abs() < 1e-12);
        let tips =
            if dim == 2 { [points[0], points[points.len() - 1]].into_iter().filter(|p| !on_boundary(p)).collect() } else { Vec::new() };
        // a mouth on the region's boundary is pushed out a little along its
        // segment: a ray between two boundary points (particles and Nitsche
        // points lie there) that passes through the mouth itself is then
        // blocked, not missed by the strict crossing test
        let given = points.clone();
        let fronts = match frame {
            Some((n, e1, e2)) => straight_fronts(&points, n, e1, e2, &on_boundary, min, max),
            None => Vec::new(),
        };
        let mut points = points;
        if dim == 3 {
            // a vertex on a face of the region is pushed out across it, so
            // that the polygon's edges along the region's faces are crossed
            // by rays between boundary points, not grazed
            let eps = 1e-6 * norm(sub(max, min));
            let n = frame.expect("3D").0;
            for p in points.iter_mut() {
                for k in 0..3 {
                    if n[k].abs() < 1.0 - 1e-12 {
                        if (p[k] - min[k]).abs() < 1e-12 {
                            p[k] -= eps;
                        } else if (p[k] - max[k]).abs() < 1e-12 {
                            p[k] += eps;
                        }
                    }
                }
            }
        }
        if dim == 2 {
            let eps = 1e-6 * norm(sub(max, min));
            let n = points.len();
            for (end, next) in [(0, 1), (n - 1, n - 2)] {
                if on_boundary(&points[end]) {
                    let t = sub(points[end], points[next]);
                    let l = norm(t);
                    for k in 0..3 {
                        points[end][k] += eps * t[k] / l;
                    }
                }
            }
        }
        if criterion == Criterion::Diffraction && dim == 3 && fronts.is_empty() {
            return Err(bad(
                "diffraction in 3D bends rays round a front, and this polygon has none (its edges end in corners inside the region): use criterion = \"visibility\", or a through crack or a disc",
            ));
        }
        Ok(Crack { points, given, criterion, frame, tips, disc: None, fronts })
    }

    /// A disc crack (3D): centre, normal (of any length) and radius, inside
    /// the region; or reaching past it where it leaves the body's box
    /// `body` too (a disc cut by a plane of symmetry: a quarter of a penny
    /// crack on the body's edge).
    pub fn disc(
        index: usize,
        (center, normal, radius): ([f64; 3], [f64; 3], f64),
        criterion: Criterion,
        (min, max): ([f64; 3], [f64; 3]),
        body: Option<([f64; 3], [f64; 3])>,
    ) -> Result<Crack, CrackError> {
        let bad = |why: &str| CrackError::Shape { index, why: why.to_string() };
        if !(radius.is_finite() && radius > 0.0) {
            return Err(bad("a disc needs a positive radius"));
        }
        if norm(normal) == 0.0 || normal.iter().any(|x| !x.is_finite()) {
            return Err(bad("a disc needs a nonzero normal"));
        }
        let (n, u, v) = disc_frame(normal);
        let rim = disc_rim(center, normal, radius);
        let tol = 1e-12 * norm(sub(max, min));
        for p in &rim {
            let off_body = body.is_some_and(|(lo, hi)| (0..3).any(|k| p[k] <= lo[k] + tol || p[k] >= hi[k] - tol));
            if (0..3).any(|k| p[k] < min[k] + tol || p[k] > max[k] - tol) && !off_body {
                return Err(CrackError::Outside { index, point: *p, min, max });
            }
        }
        Ok(Crack {
            given: rim.clone(),
            points: rim,
            criterion,
            frame: Some((n, u, v)),
            tips: Vec::new(),
            disc: Some((center, radius)),
            fronts: vec![Front::Circle { center, radius, u, v }],
        })
    }

    /// 3D: the fronts K_I, K_II and K_III are computed along.
    pub fn fronts(&self) -> &[Front] {
        &self.fronts
    }

    /// 3D: the unit normal of the crack's plane.
    pub fn normal(&self) -> Option<[f64; 3]> {
        self.frame.map(|f| f.0)
    }

    /// 2D: each tip and the unit direction the crack would extend in there
    /// (from its polyline's neighbouring point to the tip).
    pub fn tip_frames(&self) -> Vec<([f64; 3], [f64; 3])> {
        let n = self.points.len();
        self.tips
            .iter()
            .map(|&t| {
                let from = if t == self.points[0] { self.points[1] } else { self.points[n - 2] };
                let e = sub(t, from);
                let l = norm(e);
                (t, [e[0] / l, e[1] / l, e[2] / l])
            })
            .collect()
    }

    /// The distance from p to the crack (2D polyline; 3D polygon: the
    /// distance to its plane inside it, infinite outside).
    pub fn distance_to(&self, p: &[f64; 3]) -> f64 {
        match self.frame {
            None => self
                .points
                .windows(2)
                .map(|s| {
                    let (ab, ap) = (sub(s[1], s[0]), sub(*p, s[0]));
                    let t = (dot(ap, ab) / dot(ab, ab).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
                    norm(sub(ap, [ab[0] * t, ab[1] * t, ab[2] * t]))
                })
                .fold(f64::INFINITY, f64::min),
            Some((n, _, _)) => {
                let d = dot(sub(*p, self.points[0]), n);
                if self.in_polygon([p[0] - d * n[0], p[1] - d * n[1], p[2] - d * n[2]]) {
                    d.abs()
                } else {
                    f64::INFINITY
                }
            }
        }
    }

    /// True when the segment a → b (a particle, a point x) crosses the
    /// crack. An x on the crack itself (a Gauss point of a cell whose
    /// middle the crack runs through) counts as on the side the normal
    /// points to (2D: the left of the segment): seeing both faces, its
    /// shape functions would bridge the crack.
    fn blocks(&self, a: &[f64; 3], b: &[f64; 3]) -> bool {
        let tol = 1e-12 * norm(sub(*b, *a));
        match self.frame {
            None => self.points.windows(2).any(|s| {
                let (c, d) = (&s[0], &s[1]);
                let l = norm(sub(*d, *c));
                let ob = orient(c, d, b);
                let ob = if ob.abs() <= tol * l { tol * l } else { ob };
                orient(c, d, a) * ob < 0.0 && orient(a, b, c) * orient(a, b, d) < 0.0
            }),
            Some((n, _, _)) => {
                let p0 = self.points[0];
                let (da, db) = (dot(sub(*a, p0), n), dot(sub(*b, p0), n));
                let db = if db.abs() <= tol { tol } else { db };
                if da * db >= 0.0 {
                    return false;
                }
                let t = da / (da - db);
                self.in_polygon([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])])
            }
        }
    }

    /// 3D: whether q, a point of the polygon's plane, lies inside it
    /// (crossing number of the polygon's edges in the in-plane frame).
    fn in_polygon(&self, q: [f64; 3]) -> bool {
        let Some((_, e1, e2)) = self.frame else { return false };
        if let Some((c, r)) = self.disc {
            let d = sub(q, c);
            return dot(d, e1).powi(2) + dot(d, e2).powi(2) < r * r;
        }
        let p0 = self.points[0];
        let uv = |p: [f64; 3]| (dot(sub(p, p0), e1), dot(sub(p, p0), e2));
        let (qu, qv) = uv(q);
        let k = self.points.len();
        let mut inside = false;
        for i in 0..k {
            let (ui, vi) = uv(self.points[i]);
            let (uj, vj) = uv(self.points[(i + 1) % k]);
            if (vi > qv) != (vj > qv) && qu < ui + (qv - vi) * (uj - ui) / (vj - vi) {
                inside = !inside;
            }
        }
        inside
    }

    /// True when the crack meets the closed simplex with these vertices (3 in
    /// 2D, 4 in 3D): crossing it, touching it, or running along its faces.
    pub fn cuts(&self, verts: &[[f64; 3]]) -> bool {
        let n = verts.len();
        let size = (1..n).map(|i| norm(sub(verts[i], verts[0]))).fold(0.0, f64::max);
        let eps = 1e-9 * size;
        match self.frame {
            None => {
                let inside = |p: &[f64; 3]| {
                    let s: Vec<f64> = (0..3).map(|i| orient(&verts[i], &verts[(i + 1) % 3], p)).collect();
                    s.iter().all(|&x| x >= -eps * size) || s.iter().all(|&x| x <= eps * size)
                };
                self.points.iter().any(inside)
                    || self.points.windows(2).any(|s| (0..3).any(|i| segments_meet(&s[0], &s[1], &verts[i], &verts[(i + 1) % 3], eps)))
            }
            Some((nrm, _, _)) => {
                let p0 = self.points[0];
                let dist: Vec<f64> = verts.iter().map(|v| dot(sub(*v, p0), nrm)).collect();
                // the points where the tet's closed edges meet the plane
                for i in 0..n {
                    if dist[i].abs() <= eps && self.in_polygon(verts[i]) {
                        return true;
                    }
                    for j in i + 1..n {
                        if dist[i] * dist[j] < 0.0 {
                            let t = dist[i] / (dist[i] - dist[j]);
                            let q = [0, 1, 2].map(|k| verts[i][k] + t * (verts[j][k] - verts[i][k]));
                            if self.in_polygon(q) {
                                return true;
                            }
                        }
                    }
                }
                self.points.iter().any(|p| in_tet(verts, p))
            }
        }
    }
}

/// A disc's unit normal n and in-plane axes u, v (right-handed: n = u × v).
fn disc_frame(normal: [f64; 3]) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let n = normal.map(|x| x / norm(normal));
    // u: the axis least aligned with n, made normal to it
    let k = (0..3).min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs())).expect("3 axes");
    let mut u = [0.0; 3];
    u[k] = 1.0;
    let u = sub(u, n.map(|x| x * n[k]));
    let u = u.map(|x| x / norm(u));
    (n, u, cross(n, u))
}

/// The 64-gon on a disc's rim.
pub fn disc_rim(center: [f64; 3], normal: [f64; 3], radius: f64) -> Vec<[f64; 3]> {
    let (_, u, v) = disc_frame(normal);
    (0..RIM)
        .map(|i| {
            let (s, c) = (2.0 * std::f64::consts::PI * i as f64 / RIM as f64).sin_cos();
            [0, 1, 2].map(|j| center[j] + radius * (c * u[j] + s * v[j]))
        })
        .collect()
}

/// A polygon's edges that run from one face of the region to another
/// (through the region, not along a face): straight fronts, with the
/// in-plane unit normal pointing out of the polygon.
fn straight_fronts(
    points: &[[f64; 3]],
    n: [f64; 3],
    e1: [f64; 3],
    e2: [f64; 3],
    on_boundary: &dyn Fn(&[f64; 3]) -> bool,
    min: [f64; 3],
    max: [f64; 3],
) -> Vec<Front> {
    let k = points.len();
    // the polygon's orientation about n, from its signed area in (e1, e2)
    let uv = |p: [f64; 3]| (dot(sub(p, points[0]), e1), dot(sub(p, points[0]), e2));
    let area: f64 = (0..k)
        .map(|i| {
            let ((a, b), (c, d)) = (uv(points[i]), uv(points[(i + 1) % k]));
            a * d - b * c
        })
        .sum();
    let same_face = |a: &[f64; 3], b: &[f64; 3]| {
        (0..3).any(|j| {
            ((a[j] - min[j]).abs() < 1e-12 && (b[j] - min[j]).abs() < 1e-12)
                || ((a[j] - max[j]).abs() < 1e-12 && (b[j] - max[j]).abs() < 1e-12)
        })
    };
    (0..k)
        .filter_map(|i| {
            let (a, b) = (points[i], points[(i + 1) % k]);
            if !(on_boundary(&a) && on_boundary(&b)) || same_face(&a, &b) {
                return None;
            }
            let d = sub(b, a);
            let out = cross(d, n).map(|x| x * area.signum());
            Some(Front::Straight { a, b, e1: out.map(|x| x / norm(out)) })
        })
        .collect()
}

/// p inside the closed tetrahedron v.
fn in_tet(v: &[[f64; 3]], p: &[f64; 3]) -> bool {
    let vol = |a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]| dot(cross(sub(b, a), sub(c, a)), sub(d, a));
    let s = [vol(*p, v[1], v[2], v[3]), vol(v[0], *p, v[2], v[3]), vol(v[0], v[1], *p, v[3]), vol(v[0], v[1], v[2], *p)];
    s.iter().all(|&x| x >= 0.0) || s.iter().all(|&x| x <= 0.0)
}

/// The closed segments a–b and c–d meet (crossing, touching, or overlapping
/// when collinear), up to eps.
fn segments_meet(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3], eps: f64) -> bool {
    let l = norm(sub(*b, *a)).max(norm(sub(*d, *c))).max(f64::MIN_POSITIVE);
    let tol = eps * l;
    let (o1, o2, o3, o4) = (orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d));
    if o1.abs() <= tol && o2.abs() <= tol {
        // collinear: overlap of the projections on the longer direction
        let k = if (b[0] - a[0]).abs() + (d[0] - c[0]).abs() >= (b[1] - a[1]).abs() + (d[1] - c[1]).abs() { 0 } else { 1 };
        let (lo1, hi1) = (a[k].min(b[k]), a[k].max(b[k]));
        let (lo2, hi2) = (c[k].min(d[k]), c[k].max(d[k]));
        return lo1 <= hi2 + eps && lo2 <= hi1 + eps;
    }
    o1 * o2 <= tol * tol && o3 * o4 <= tol * tol
}

fn orient(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// 2D: the first pair of cracks (i ≤ j) that meet, with a point of the
/// later one's offending segment: a crack crossing itself (non-adjacent
/// segments meeting), or two cracks crossing or touching. Their faces and
/// tips would be undefined.
pub fn first_crossing(cracks: &[Crack], eps: f64) -> Option<(usize, usize, [f64; 3])> {
    for (j, cj) in cracks.iter().enumerate().filter(|(_, c)| c.frame.is_none()) {
        for (i, ci) in cracks[..=j].iter().enumerate() {
            for (sj, b) in cj.points.windows(2).enumerate() {
                for (si, a) in ci.points.windows(2).enumerate() {
                    if i == j && si + 1 >= sj {
                        // the same crack: a segment and its neighbours share an end
                        continue;
                    }
                    if segments_meet(&a[0], &a[1], &b[0], &b[1], eps) {
                        return Some((i, j, b[0]));
                    }
                }
            }
        }
    }
    None
}

/// All cracks of a scene, with a count of the segment tests made.
#[derive(Debug, Default)]
pub struct Cracks {
    pub list: Vec<Crack>,
    tests: Cell<u64>,
}

impl Cracks {
    pub fn new(list: Vec<Crack>) -> Cracks {
        Cracks { list, tests: Cell::new(0) }
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Refuses a particle lying on a crack (closer than 1e-6 δ): visibility
    /// is undefined for it, and it would glue the faces.
    pub fn check_particles(&self, pos: &[[f64; 3]], spacing: f64) -> Result<(), CrackError> {
        let tol = 1e-6 * spacing;
        for (index, c) in self.list.iter().enumerate() {
            for (particle, p) in pos.iter().enumerate() {
                if c.distance_to(p) <= tol {
                    return Err(CrackError::ParticleOnCrack { index, particle, point: *p, tol });
                }
            }
        }
        Ok(())
    }

    /// Visibility tests run so far on this rank.
    pub fn tests(&self) -> u64 {
        self.tests.get()
    }

    /// The distance from particle x_i to x and its gradient in x, as the
    /// cracks let it be seen; `None` when a crack hides x_i from x.
    pub fn distance(&self, x: &[f64; 3], xi: &[f64; 3]) -> Option<(f64, [f64; 3])> {
        let (s0, g0) = crate::mls::euclidean(x, xi);
        for c in &self.list {
            self.tests.set(self.tests.get() + 1);
            if !c.blocks(xi, x) {
                continue;
            }
            if c.criterion == Criterion::Visibility {
                return None;
            }
            // diffraction around the nearer tip inside the region (3D: the
            // point of a front where the bent path is shortest)
            let tip = if c.frame.is_none() {
                c.tips
                    .iter()
                    .copied()
                    .min_by(|p, q| (norm(sub(*xi, *p)) + norm(sub(*x, *p))).total_cmp(&(norm(sub(*xi, *q)) + norm(sub(*x, *q)))))?
            } else {
                c.fronts.iter().map(|f| f.bend_point(xi, x)).min_by(|p, q| p.1.total_cmp(&q.1))?.0
            };
            let s1 = norm(sub(*xi, tip));
            let (s2, g2) = crate::mls::euclidean(x, &tip);
            if s0 == 0.0 {
                return None;
            }
            let t = s1 + s2;
            let d = t * t / s0;
            let g = [0, 1, 2].map(|k| 2.0 * t / s0 * g2[k] - t * t / (s0 * s0) * g0[k]);
            return Some((d, g));
        }
        Some((s0, g0))
    }
}
#[cfg(test)]
mod front_tests {
    use super::*;

    const LO: [f64; 3] = [-0.5, -0.5, 0.0];
    const HI: [f64; 3] = [0.5, 0.5, 1.0];

    // Requirement: a polygon's edge from one face of the region to another
    // is a front, with e₁ out of the crack whatever the points' order; its
    // edges along the faces are mouths, and rays through them are blocked.
    #[test]
    fn a_through_crack_has_one_straight_front_pointing_out_of_it() {
        let pts = vec![[-0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [-0.5, 0.0, 1.0]];
        for order in [pts.clone(), pts.iter().rev().copied().collect()] {
            let c = Crack::new(0, 3, order, Criterion::Visibility, LO, HI).unwrap();
            assert_eq!(c.fronts().len(), 1, "{:?}", c.fronts());
            let Front::Straight { a, b, e1 } = c.fronts()[0] else { panic!("straight") };
            assert_eq!((a[0], b[0]), (0.0, 0.0), "the edge x = 0");
            assert!((e1[0] - 1.0).abs() < 1e-15, "out of the crack: {e1:?}");
            assert!(c.blocks(&[-0.3, 0.05, 0.5], &[-0.3, -0.05, 0.5]));
            assert!(!c.blocks(&[0.1, 0.05, 0.5], &[0.1, -0.05, 0.5]), "ahead of the front");
            // between two points of the mouth face x = −0.5, across y = 0
            assert!(c.blocks(&[-0.5, 0.05, 0.5], &[-0.5, -0.05, 0.5]), "through the mouth");
        }
        // an interior square: edges end in corners, no front
        let sq = vec![[-0.1, 0.0, 0.4], [0.1, 0.0, 0.4], [0.1, 0.0, 0.6], [-0.1, 0.0, 0.6]];
        assert!(Crack::new(0, 3, sq, Criterion::Visibility, LO, HI).unwrap().fronts().is_empty());
    }

    // Requirement: a point on the crack (a Gauss point in the middle of a
    // cell the crack halves) sees one face only, in 2D and 3D: before, it
    // saw both and its shape functions bridged the crack.
    #[test]
    fn a_point_on_the_crack_sees_one_face_only() {
        let c3 =
            Crack::new(0, 3, vec![[-0.5, 0.0, 0.0], [-0.5, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], Criterion::Visibility, LO, HI)
                .unwrap();
        let n = c3.normal().unwrap();
        assert_eq!(n, [0.0, 1.0, 0.0]);
        let on = [-0.2, 0.0, 0.5];
        assert!(!c3.blocks(&[-0.2, 0.05, 0.5], &on), "the side the normal points to");
        assert!(c3.blocks(&[-0.2, -0.05, 0.5], &on), "the other face");
        let c2 =
            Crack::new(0, 2, vec![[-0.5, 0.0, 0.0], [0.0, 0.0, 0.0]], Criterion::Visibility, [-0.5, -0.5, 0.0], [0.5, 0.5, 0.0]).unwrap();
        let on = [-0.2, 0.0, 0.0];
        assert!(!c2.blocks(&[-0.2, 0.05, 0.0], &on), "left of the segment");
        assert!(c2.blocks(&[-0.2, -0.05, 0.0], &on), "the right");
        assert!(!c2.blocks(&[0.2, -0.05, 0.0], &[0.2, 0.0, 0.0]), "off the crack, ahead of the tip");
    }

    // Requirement: diffraction in 3D bends a ray round the point of the
    // front where the bent path is shortest (on an edge and round a rim),
    // and is refused for a polygon without a front.
    #[test]
    fn diffraction_bends_round_the_nearest_point_of_a_front() {
        let edge = Front::Straight { a: [0.0, 0.0, 0.0], b: [0.0, 0.0, 1.0], e1: [1.0, 0.0, 0.0] };
        let (p, l) = edge.bend_point(&[-0.1, 0.1, 0.3], &[-0.1, -0.1, 0.5]);
        assert!((p[2] - 0.4).abs() < 1e-7 && p[0] == 0.0 && p[1] == 0.0, "{p:?}");
        assert!((l - 2.0 * (0.02_f64 + 0.01).sqrt()).abs() < 1e-12, "{l}");
        let rim = Front::Circle { center: [0.0; 3], radius: 0.2, u: [1.0, 0.0, 0.0], v: [0.0, 1.0, 0.0] };
        let (p, _) = rim.bend_point(&[0.1, 0.1, 0.05], &[0.1, 0.1, -0.05]);
        let r = 0.2 / 2f64.sqrt();
        assert!((p[0] - r).abs() < 1e-7 && (p[1] - r).abs() < 1e-7, "{p:?}");
        let sq = vec![[-0.1, 0.0, 0.4], [0.1, 0.0, 0.4], [0.1, 0.0, 0.6], [-0.1, 0.0, 0.6]];
        assert!(matches!(Crack::new(0, 3, sq, Criterion::Diffraction, LO, HI), Err(CrackError::Shape { .. })));
        let c =
            Crack::new(0, 3, vec![[-0.5, 0.0, 0.0], [-0.5, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], Criterion::Diffraction, LO, HI)
                .unwrap();
        let cracks = Cracks::new(vec![c]);
        let (xi, x) = ([-0.1, 0.05, 0.5], [-0.1, -0.05, 0.5]);
        let (d, _) = cracks.distance(&x, &xi).expect("bent round the front");
        let bent = 2.0 * (0.01_f64 + 0.0025).sqrt();
        assert!((d - bent * bent / 0.1).abs() < 1e-9, "{d}");
    }

    // Requirement: a disc blocks exactly the rays that cross it inside its
    // rim; it may leave the region only where it leaves the body too.
    #[test]
    fn a_disc_blocks_inside_its_rim_and_leaves_the_region_only_off_the_body() {
        let c = Crack::disc(0, ([0.0, 0.0, 0.5], [0.0, 0.0, 2.0], 0.2), Criterion::Visibility, (LO, HI), None).unwrap();
        assert!(c.blocks(&[0.19, 0.0, 0.45], &[0.19, 0.0, 0.55]));
        assert!(!c.blocks(&[0.21, 0.0, 0.45], &[0.21, 0.0, 0.55]));
        assert!(c.blocks(&[0.0, 0.139, 0.4], &[0.0, 0.14, 0.6]) && !c.blocks(&[0.15, 0.15, 0.4], &[0.15, 0.15, 0.6]));
        assert!(matches!(c.fronts(), [Front::Circle { .. }]));
        // a quarter disc on the region's corner: refused unless the body ends there
        let (lo, hi) = ([0.0, 0.0, 0.0], [0.4, 0.4, 1.0]);
        let e = Crack::disc(0, ([0.0, 0.0, 0.5], [0.0, 0.0, 1.0], 0.2), Criterion::Visibility, (lo, hi), Some(([-1.0; 3], [1.0; 3])));
        assert!(matches!(e, Err(CrackError::Outside { .. })), "{e:?}");
        let q =
            Crack::disc(0, ([0.0, 0.0, 0.5], [0.0, 0.0, 1.0], 0.2), Criterion::Visibility, (lo, hi), Some(([0.0, 0.0, -1.0], [1.0; 3])));
        assert!(q.is_ok(), "{q:?}");
    }
}
