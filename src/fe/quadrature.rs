//! Quadrature on the reference simplex, in barycentric coordinates, weights
//! summing to 1 (multiply by the cell measure).
//!
//! `simplex(dim, n)` is the collapsed (Duffy) product of n-point Gauss–Legendre
//! rules: positive weights, exact for polynomials of degree 2n − 1 − (dim − 1)
//! in the barycentric coordinates (n = 2: degree 1 in 3D; n = 4: degree 5 in 3D).
//! `degree5(dim)` is the symmetric degree-5 rule with the fewest points
//! (7 on triangles, 14 on tetrahedra, against 16 and 64 of the Duffy rule).

/// Points as barycentric coordinates (dim + 1 of them) and weights.
#[derive(Clone, Debug)]
pub struct Rule {
    pub points: Vec<[f64; 4]>,
    pub weights: Vec<f64>,
}

/// Gauss–Legendre on [0, 1].
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        // Newton on P_n from the Chebyshev guess.
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            if n == 1 {
                p1 = z;
                p0 = 1.0;
            }
            dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = 0.5 * (1.0 - z);
        w[i] = 1.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

pub fn simplex(dim: usize, n: usize) -> Rule {
    let (x, w) = gauss_legendre(n);
    let mut points = Vec::new();
    let mut weights = Vec::new();
    let fact = if dim == 2 { 2.0 } else { 6.0 };
    match dim {
        1 => {
            for i in 0..n {
                points.push([1.0 - x[i], x[i], 0.0, 0.0]);
                weights.push(w[i]);
            }
        }
        2 => {
            for i in 0..n {
                for j in 0..n {
                    let (u, v) = (x[i], x[j] * (1.0 - x[i]));
                    points.push([1.0 - u - v, u, v, 0.0]);
                    weights.push(w[i] * w[j] * (1.0 - x[i]) * fact);
                }
            }
        }
        3 => {
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        let u = x[i];
                        let v = x[j] * (1.0 - u);
                        let t = x[k] * (1.0 - u) * (1.0 - x[j]);
                        points.push([1.0 - u - v - t, u, v, t]);
                        weights.push(w[i] * w[j] * w[k] * (1.0 - u) * (1.0 - u) * (1.0 - x[j]) * fact);
                    }
                }
            }
        }
        _ => panic!("simplex rules are for dim 1..=3"),
    }
    Rule { points, weights }
}

/// The symmetric degree-2 rule (3 points in 2D, 4 in 3D; 2-point Gauss on segments).
pub fn degree2(dim: usize) -> Rule {
    match dim {
        1 => simplex(1, 2),
        2 => {
            let (a, b) = (2.0 / 3.0, 1.0 / 6.0);
            Rule { points: vec![[a, b, b, 0.0], [b, a, b, 0.0], [b, b, a, 0.0]], weights: vec![1.0 / 3.0; 3] }
        }
        3 => {
            let (a, b) = (0.585_410_196_624_968_5, 0.138_196_601_125_010_5);
            Rule { points: vec![[a, b, b, b], [b, a, b, b], [b, b, a, b], [b, b, b, a]], weights: vec![0.25; 4] }
        }
        _ => panic!("degree2 rules are for dim 1..=3"),
    }
}

/// The symmetric degree-5 rules: Radon's 7 points on the triangle and
/// Walkington's 14 on the tetrahedron (4 + 4 points (a, a, a, 1 − 3a), 6
/// points (b, b, ½ − b, ½ − b)), all weights positive; 3-point Gauss on
/// segments. The tetrahedron's values were refined to 40 digits by Newton on
/// the moment equations (here rounded to double); `tests/fe_numerics.rs`
/// checks every monomial up to degree 5.
pub fn degree5(dim: usize) -> Rule {
    match dim {
        1 => simplex(1, 3),
        2 => {
            let s = 15f64.sqrt();
            let mut r = Rule { points: vec![[1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 0.0]], weights: vec![9.0 / 40.0] };
            for (a, w) in [((6.0 - s) / 21.0, (155.0 - s) / 1200.0), ((6.0 + s) / 21.0, (155.0 + s) / 1200.0)] {
                for i in 0..3 {
                    let mut l = [a, a, a, 0.0];
                    l[i] = 1.0 - 2.0 * a;
                    r.points.push(l);
                    r.weights.push(w);
                }
            }
            r
        }
        3 => {
            let mut r = Rule { points: Vec::with_capacity(14), weights: Vec::with_capacity(14) };
            for (a, w) in [(0.092_735_250_310_891_22, 0.073_493_043_116_361_96), (0.310_885_919_263_300_6, 0.112_687_925_718_015_85)] {
                for i in 0..4 {
                    let mut l = [a; 4];
                    l[i] = 1.0 - 3.0 * a;
                    r.points.push(l);
                    r.weights.push(w);
                }
            }
            let b = 0.045_503_704_125_649_65;
            for (i, j) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
                let mut l = [0.5 - b; 4];
                (l[i], l[j]) = (b, b);
                r.points.push(l);
                r.weights.push(0.042_546_020_777_081_466);
            }
            r
        }
        _ => panic!("degree5 rules are for dim 1..=3"),
    }
}
