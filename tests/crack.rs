//! Crack geometry: visibility in 2D and 3D, diffraction around the tip.
use femfree::crack::{Crack, Cracks, Criterion};

const MIN: [f64; 3] = [0.0, 0.0, 0.0];
const MAX: [f64; 3] = [1.0, 1.0, 1.0];

#[test]
fn a_2d_crack_hides_particles_across_it_only() {
    let c = Cracks::new(vec![
        Crack::new(0, 2, vec![[0.0, 0.5, 0.0], [0.3, 0.5, 0.0], [0.5, 0.55, 0.0]], Criterion::Visibility, MIN, MAX).unwrap()
    ]);
    let above = [0.2, 0.6, 0.0];
    let below = [0.2, 0.4, 0.0];
    assert!(c.distance(&above, &below).is_none(), "across the crack");
    assert!(c.distance(&[0.7, 0.6, 0.0], &[0.7, 0.4, 0.0]).is_some(), "ahead of the tip");
    let (d, g) = c.distance(&above, &[0.25, 0.62, 0.0]).unwrap();
    assert!((d - (0.05f64 * 0.05 + 0.02 * 0.02).sqrt()).abs() < 1e-15 && (g[0] * g[0] + g[1] * g[1] - 1.0).abs() < 1e-14);
    assert!(c.tests() >= 3);
}

#[test]
fn a_3d_crack_polygon_hides_particles_across_it_only() {
    let sq = vec![[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [0.5, 1.0, 0.5], [0.0, 1.0, 0.5]];
    let c = Cracks::new(vec![Crack::new(0, 3, sq, Criterion::Visibility, MIN, MAX).unwrap()]);
    assert!(c.distance(&[0.2, 0.5, 0.6], &[0.2, 0.5, 0.4]).is_none(), "through the polygon");
    assert!(c.distance(&[0.7, 0.5, 0.6], &[0.7, 0.5, 0.4]).is_some(), "beside the polygon");
    assert!(c.distance(&[0.2, 0.5, 0.6], &[0.3, 0.4, 0.7]).is_some(), "same side");
    let e = Crack::new(0, 3, vec![[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [0.5, 1.0, 0.6], [0.0, 1.0, 0.4]], Criterion::Visibility, MIN, MAX)
        .unwrap_err();
    assert!(e.to_string().contains("not planar"), "{e}");
    let e = Crack::new(1, 3, vec![[0.0, 0.0, 0.5], [1.5, 0.0, 0.5], [0.5, 1.0, 0.5]], Criterion::Visibility, MIN, MAX).unwrap_err();
    assert!(e.to_string().contains("crack[1].points") && e.to_string().contains("outside"), "{e}");
}

#[test]
fn diffraction_bends_rays_around_the_tip_continuously() {
    let c = Cracks::new(vec![Crack::new(0, 2, vec![[0.0, 0.5, 0.0], [0.5, 0.5, 0.0]], Criterion::Diffraction, MIN, MAX).unwrap()]);
    let xi = [0.45, 0.45, 0.0];
    // just left of the line x_i → tip continued: blocked, diffracted; just right: seen directly
    let blocked = c.distance(&[0.49, 0.56, 0.0], &xi).unwrap();
    let direct = (0.04f64.powi(2) + 0.11f64.powi(2)).sqrt();
    assert!(blocked.0 > direct, "a blocked ray is longer than the straight one");
    // continuity across the shadow line x_i → tip → beyond
    let dir = [0.05, 0.05];
    let on = |s: f64, off: f64| [0.5 + s * dir[0] - off, 0.5 + s * dir[1] + off, 0.0];
    let a = c.distance(&on(1.0, 1e-9), &xi).unwrap().0;
    let b = c.distance(&on(1.0, -1e-9), &xi).unwrap().0;
    assert!((a - b).abs() < 1e-7, "continuous across the shadow line: {a} vs {b}");
    // its gradient matches finite differences
    let x = [0.47, 0.58, 0.0];
    let (_, g) = c.distance(&x, &xi).unwrap();
    let h = 1e-7;
    for k in 0..2 {
        let (mut xp, mut xm) = (x, x);
        xp[k] += h;
        xm[k] -= h;
        let fd = (c.distance(&xp, &xi).unwrap().0 - c.distance(&xm, &xi).unwrap().0) / (2.0 * h);
        assert!((fd - g[k]).abs() < 1e-6, "∂_{k} d = {} vs FD {fd}", g[k]);
    }
}

#[test]
fn a_crack_meets_the_cells_it_crosses_touches_or_runs_along() {
    let c = Crack::new(0, 2, vec![[0.0, 0.5, 0.0], [0.5, 0.5, 0.0]], Criterion::Visibility, MIN, MAX).unwrap();
    let tri = |a: [f64; 2], b: [f64; 2], d: [f64; 2]| [[a[0], a[1], 0.0], [b[0], b[1], 0.0], [d[0], d[1], 0.0]];
    assert!(c.cuts(&tri([0.2, 0.4], [0.3, 0.4], [0.25, 0.6])), "crossed");
    assert!(c.cuts(&tri([0.4, 0.4], [0.6, 0.4], [0.6, 0.6])), "holds the tip");
    assert!(c.cuts(&tri([0.1, 0.5], [0.2, 0.5], [0.15, 0.6])), "runs along an edge");
    assert!(c.cuts(&tri([0.5, 0.5], [0.6, 0.4], [0.6, 0.6])), "touches a vertex");
    assert!(!c.cuts(&tri([0.6, 0.4], [0.7, 0.4], [0.7, 0.6])), "ahead of the tip");
    assert!(!c.cuts(&tri([0.1, 0.6], [0.2, 0.6], [0.15, 0.7])), "above");
    let sq = vec![[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [0.5, 1.0, 0.5], [0.0, 1.0, 0.5]];
    let p = Crack::new(0, 3, sq, Criterion::Visibility, MIN, MAX).unwrap();
    let tet = [[0.2, 0.2, 0.4], [0.3, 0.2, 0.4], [0.2, 0.3, 0.4], [0.2, 0.2, 0.6]];
    assert!(p.cuts(&tet), "crossed");
    let on = [[0.2, 0.2, 0.5], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5], [0.2, 0.2, 0.6]];
    assert!(p.cuts(&on), "a face on the crack");
    let beside = [[0.7, 0.2, 0.4], [0.8, 0.2, 0.4], [0.7, 0.3, 0.4], [0.7, 0.2, 0.6]];
    assert!(!p.cuts(&beside), "beside the polygon");
    let above = [[0.2, 0.2, 0.6], [0.3, 0.2, 0.6], [0.2, 0.3, 0.6], [0.2, 0.2, 0.7]];
    assert!(!p.cuts(&above), "above the plane");
}
