//! MLS shape functions: consistency to round-off, gradients against finite
//! differences, and a clear error for a singular moment matrix.
use femfree::mls::{euclidean, Basis, Mls, MlsError, Neighbour, Shape, Weight};
use femfree::particles::{Cloud, Placement};

fn nbrs(cloud: &Cloud, x: &[f64; 3]) -> Vec<Neighbour> {
    let mut ids = Vec::new();
    cloud.near(x, &mut ids);
    ids.iter()
        .map(|&i| {
            let (dist, grad_dist) = euclidean(x, cloud.x(i));
            Neighbour { index: i, pos: *cloud.x(i), rho: cloud.rho(i), dist, grad_dist }
        })
        .collect()
}

fn clouds() -> Vec<(usize, Cloud, &'static str)> {
    clouds_at(0.1)
}

fn clouds_at(spacing: f64) -> Vec<(usize, Cloud, &'static str)> {
    let mut v = Vec::new();
    for dim in [2usize, 3] {
        let max = [1.0, 0.8, if dim == 3 { 0.6 } else { 0.0 }];
        let min = [0.0, 0.0, 0.0];
        let f = if dim == 2 { 2.6 } else { 2.4 };
        v.push((dim, Cloud::build(dim, min, max, spacing, f, &Placement::Lattice).unwrap(), "lattice"));
        let jittered = Placement::Jittered { amount: 0.4, seed: 3 };
        v.push((dim, Cloud::build(dim, min, max, spacing, f + 0.4, &jittered).unwrap(), "jittered"));
        let clustered = Placement::Clustered { center: [0.3, 0.2, 0.1], grading: 6.0 };
        v.push((dim, Cloud::build(dim, min, max, spacing, f, &clustered).unwrap(), "clustered"));
    }
    v
}

#[test]
fn a_clustered_cloud_is_graded_toward_its_point_and_keeps_the_box() {
    let (min, max) = ([0.0, 0.0, 0.0], [1.0, 0.8, 0.0]);
    let c = Cloud::build(2, min, max, 0.05, 2.5, &Placement::Clustered { center: [0.3, 0.4, 0.0], grading: 6.0 }).unwrap();
    let lattice = Cloud::build(2, min, max, 0.05, 2.5, &Placement::Lattice).unwrap();
    assert_eq!(c.len(), lattice.len());
    // every particle inside the box, the box's corners kept
    assert!(c.positions().iter().all(|x| (0..2).all(|k| x[k] >= min[k] - 1e-12 && x[k] <= max[k] + 1e-12)));
    for corner in [[0.0, 0.0], [1.0, 0.8]] {
        assert!(c.positions().iter().any(|x| (x[0] - corner[0]).abs() < 1e-12 && (x[1] - corner[1]).abs() < 1e-12), "{corner:?}");
    }
    // ρ follows the local spacing: the ratio of the largest to the smallest
    // is the grading (up to the lattice's sampling of the ramp)
    let (lo, hi) = (0..c.len() as u32).map(|i| c.rho(i)).fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r), b.max(r)));
    assert!(hi / lo > 4.5 && hi / lo <= 6.0 + 1e-12, "{lo} {hi}");
    // denser near the point than far from it
    let near = |p: [f64; 2], r: f64| c.positions().iter().filter(|x| (x[0] - p[0]).hypot(x[1] - p[1]) < r).count();
    assert!(near([0.3, 0.4], 0.1) > 3 * near([0.9, 0.1], 0.1), "{} {}", near([0.3, 0.4], 0.1), near([0.9, 0.1], 0.1));
}

#[test]
fn a_jittered_cloud_made_in_parts_is_the_whole_one() {
    // what a rank that makes only its own particles needs: particle i
    // alone, in any order, is the whole cloud's particle i, bit for bit
    for dim in [2usize, 3] {
        let (min, max) = ([0.1, -0.2, 0.3], [1.0, 0.6, if dim == 3 { 0.9 } else { 0.0 }]);
        let spacing = 0.05;
        let n = femfree::particles::lattice_counts(dim, min, max, spacing);
        for (placement, amount, seed) in [(Placement::Lattice, 0.0, 0), (Placement::Jittered { amount: 0.3, seed: 7 }, 0.3, 7)] {
            let whole = Cloud::build(dim, min, max, spacing, 1.6, &placement).unwrap();
            assert_eq!(whole.len(), femfree::particles::lattice_len(dim, min, max, spacing));
            // the lattice as it was made before particles were made alone:
            // three loops, x fastest
            let mut looped = Vec::new();
            for k in 0..if dim == 3 { n[2] + 1 } else { 1 } {
                for j in 0..=n[1] {
                    for i in 0..=n[0] {
                        let mut x = [0.0; 3];
                        for (a, idx) in [i, j, k].into_iter().enumerate().take(dim) {
                            x[a] = min[a] + (max[a] - min[a]) * idx as f64 / n[a] as f64;
                        }
                        looped.push(x);
                    }
                }
            }
            assert_eq!(femfree::particles::lattice(dim, min, max, spacing), looped, "{dim}D");
            for i in (0..whole.len()).rev().step_by(7) {
                let alone = match placement {
                    Placement::Lattice => femfree::particles::lattice_point(dim, min, max, &n, i),
                    _ => femfree::particles::jittered_point(dim, min, max, &n, i, amount, seed),
                };
                assert_eq!(alone, *whole.x(i as u32), "{dim}D particle {i}");
            }
            if amount > 0.0 {
                // moved within ±amount/2 of a spacing, in the box, faces kept,
                // and the offsets spread over that range (not all alike)
                let lattice = femfree::particles::lattice(dim, min, max, spacing);
                let mut moved = Vec::new();
                // (a particle's offsets along x and y, and along x of it and of the next)
                let (mut xy, mut next) = (Vec::new(), Vec::new());
                for (p, (x, y)) in whole.positions().iter().zip(&lattice).enumerate() {
                    let off = |a: usize, x: &[f64; 3], y: &[f64; 3]| (x[a] - y[a]) * n[a] as f64 / (max[a] - min[a]);
                    if off(0, x, y) != 0.0 && off(1, x, y) != 0.0 {
                        xy.push((off(0, x, y), off(1, x, y)));
                    }
                    if let Some((x2, y2)) = whole.positions().get(p + 1).zip(lattice.get(p + 1)) {
                        if off(0, x, y) != 0.0 && off(0, x2, y2) != 0.0 {
                            next.push((off(0, x, y), off(0, x2, y2)));
                        }
                    }
                    for a in 0..dim {
                        let h = (max[a] - min[a]) / n[a] as f64;
                        let off = (x[a] - y[a]) / h;
                        assert!(off.abs() <= amount / 2.0 + 1e-12, "{off}");
                        if (y[a] - min[a]).abs() < 1e-9 * h || (y[a] - max[a]).abs() < 1e-9 * h {
                            assert_eq!(off, 0.0, "a particle on a face stays on it");
                        } else {
                            moved.push(off);
                        }
                    }
                }
                let mean = moved.iter().sum::<f64>() / moved.len() as f64;
                let var = moved.iter().map(|o| (o - mean).powi(2)).sum::<f64>() / moved.len() as f64;
                // uniform on ±amount/2: mean 0 and variance amount²/12,
                // within four standard errors of N draws (a uniform's
                // variance estimate has relative variance 0.8/N)
                let n = moved.len() as f64;
                let sd = amount / 12f64.sqrt();
                assert!(mean.abs() < 4.0 * sd / n.sqrt(), "{dim}D: mean {mean} of {n} offsets");
                assert!((var / (sd * sd) - 1.0).abs() < 4.0 * (0.8 / n).sqrt(), "{dim}D: variance {var} of {n} offsets");
                // independent draws: no correlation beyond four standard errors
                for (pairs, what) in [(&xy, "x and y of a particle"), (&next, "x of neighbours")] {
                    let m = pairs.len() as f64;
                    let r = pairs.iter().map(|(a, b)| a * b).sum::<f64>() / m / (sd * sd);
                    assert!(r.abs() < 4.0 / m.sqrt(), "{dim}D: offsets of {what} correlate: {r} over {m}");
                }
            }
        }
    }
}

#[test]
fn the_nearest_particle_is_the_lowest_id_among_the_equally_near() {
    // lattice cells' centres, faces' and edges' midpoints are equally near
    // to several particles; the answer against every particle's distance
    let (min, max) = ([0.0, 0.0, 0.0], [1.0, 0.75, 0.5]);
    let cloud = Cloud::build(3, min, max, 0.125, 1.6, &Placement::Lattice).unwrap();
    let d2 = |x: &[f64; 3], y: &[f64; 3]| (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f64>();
    let oracle =
        |x: &[f64; 3]| (0..cloud.len() as u32).min_by(|&a, &b| d2(x, cloud.x(a)).total_cmp(&d2(x, cloud.x(b))).then(a.cmp(&b))).unwrap();
    let (mut ties, mut points) = (0, 0);
    for i in 0..8 {
        for j in 0..6 {
            for k in 0..4 {
                for off in [[0.5, 0.5, 0.5], [0.5, 0.5, 0.0], [0.0, 0.5, 0.0], [0.3, 0.5, 0.5], [0.5, 0.0, 0.0]] {
                    let x = [(i as f64 + off[0]) * 0.125, (j as f64 + off[1]) * 0.125, (k as f64 + off[2]) * 0.125];
                    let best = d2(&x, cloud.x(oracle(&x)));
                    ties += usize::from(cloud.positions().iter().filter(|y| d2(&x, y) == best).count() > 1);
                    points += 1;
                    assert_eq!(cloud.nearest(&x), oracle(&x), "{x:?}");
                }
            }
        }
    }
    assert_eq!(ties, points, "every point chosen is a tie");
}

/// A point of the box from a hash of (k, axis): the points the cut
/// cloud is asked about.
fn sample(dim: usize, max: &[f64; 3], k: u64) -> [f64; 3] {
    let mut x = [0.0; 3];
    for (a, xa) in x.iter_mut().enumerate().take(dim) {
        let h = (k * 3 + a as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let h = (h ^ (h >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        *xa = max[a] * ((h >> 11) as f64 / (1u64 << 53) as f64);
    }
    x
}

#[test]
fn a_cut_cloud_answers_as_the_whole_one_where_it_keeps_the_particles() {
    // a rank's own particles: those left of a plane; it keeps them and
    // those within 2 ρ_max of them (what femfree keeps for the nearest one)
    for (dim, whole, kind) in clouds_at(0.04) {
        let max = [1.0, 0.8, if dim == 3 { 0.6 } else { 0.0 }];
        let own = |i: u32| whole.x(i)[0] + 0.3 * whole.x(i)[1] < 0.35;
        let r2 = 2.0 * whole.rho_max();
        let mut keep = vec![false; whole.len()];
        let mut near = Vec::new();
        for i in (0..whole.len() as u32).filter(|&i| own(i)) {
            whole.within(whole.x(i), r2 * (1.0 + 1e-9), &mut near);
            near.iter().for_each(|&j| keep[j as usize] = true);
        }
        let cut = whole.cut(&keep);
        // (a clustered cloud's ρ_max is its coarsest support: 2 ρ_max then
        // reaches across this box)
        assert!(cut.len() == whole.len() && !cut.is_whole(), "{dim}D {kind}");
        assert!(kind == "clustered" || cut.kept_len() < whole.len() * 3 / 4, "{dim}D {kind}: {} of {} kept", cut.kept_len(), whole.len());
        assert_eq!(cut.kept().collect::<Vec<_>>(), (0..whole.len() as u32).filter(|&i| keep[i as usize]).collect::<Vec<_>>());
        for i in cut.kept() {
            assert_eq!((cut.x(i), cut.rho(i)), (whole.x(i), whole.rho(i)), "{dim}D {kind} particle {i}");
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let (mut asked, mut mine) = (0, 0);
        for k in 0..4000 {
            let x = sample(dim, &max, k);
            // which particle is nearest: decided alike for every point a
            // particle lies within ρ_max of
            let nearest = whole.nearest(&x);
            let claims = cut.nearest_within(&x, whole.rho_max()).filter(|&i| own(i));
            assert_eq!(claims, Some(nearest).filter(|&i| own(i)), "{dim}D {kind} at {x:?}");
            mine += usize::from(claims.is_some());
            // the points whose supports' particles are all kept: the same
            // lists, sorted, bit for bit
            whole.near(&x, &mut a);
            if a.iter().all(|&i| keep[i as usize]) {
                cut.near(&x, &mut b);
                assert_eq!(a, b, "{dim}D {kind} near {x:?}");
                assert!(a.windows(2).all(|w| w[0] < w[1]));
                asked += 1;
            }
            whole.within(&x, 0.1, &mut a);
            if a.iter().all(|&i| keep[i as usize]) {
                cut.within(&x, 0.1, &mut b);
                assert_eq!(a, b, "{dim}D {kind} within {x:?}");
            }
        }
        assert!(asked > 1000 && mine > 500 && mine < 3500, "{dim}D {kind}: {asked} points asked, {mine} claimed");
    }
}

#[test]
#[should_panic(expected = "does not keep it")]
fn a_cut_cloud_refuses_a_particle_it_does_not_keep() {
    let whole = Cloud::build(2, [0.0; 3], [1.0, 1.0, 0.0], 0.1, 2.0, &Placement::Lattice).unwrap();
    let keep: Vec<bool> = (0..whole.len()).map(|i| i < 10).collect();
    let _ = whole.cut(&keep).x(50);
}

#[test]
fn shape_functions_reproduce_their_basis_to_round_off() {
    let points = [[0.43, 0.31, 0.27], [0.0, 0.0, 0.0], [0.97, 0.79, 0.6], [0.55, 0.05, 0.33]];
    for (dim, cloud, kind) in clouds() {
        for basis in [Basis::Linear, Basis::Quadratic] {
            for weight in [Weight::Cubic, Weight::Quartic, Weight::Wendland] {
                let mls = Mls { dim, weight, basis, min_rcond: 1e-12 };
                let mut sh = Shape::default();
                for x0 in points {
                    let mut x = x0;
                    if dim == 2 {
                        x[2] = 0.0;
                    }
                    let nb = nbrs(&cloud, &x);
                    mls.shape(&x, &nb, &mut sh).unwrap_or_else(|e| panic!("{dim}D {kind} {basis:?} {weight:?}: {e}"));
                    let tag = format!("{dim}D {kind} {basis:?} {weight:?} at {x:?}");
                    let sum: f64 = sh.phi.iter().sum();
                    assert!((sum - 1.0).abs() < 1e-12, "{tag}: Σφ = {sum}");
                    for k in 0..dim {
                        let lin: f64 = sh.phi.iter().zip(&nb).map(|(p, b)| p * b.pos[k]).sum();
                        assert!((lin - x[k]).abs() < 1e-12, "{tag}: Σφ x_{k} = {lin}");
                        let g: f64 = sh.dphi.iter().map(|g| g[k]).sum();
                        assert!(g.abs() < 1e-10, "{tag}: Σ∂φ = {g}");
                        for l in 0..dim {
                            let gl: f64 = sh.dphi.iter().zip(&nb).map(|(g, b)| g[l] * b.pos[k]).sum();
                            let want = if k == l { 1.0 } else { 0.0 };
                            assert!((gl - want).abs() < 1e-10, "{tag}: Σ x_{k} ∂_{l}φ = {gl}");
                        }
                        if basis == Basis::Quadratic {
                            for l in 0..dim {
                                let q: f64 = sh.phi.iter().zip(&nb).map(|(p, b)| p * b.pos[k] * b.pos[l]).sum();
                                assert!((q - x[k] * x[l]).abs() < 1e-12, "{tag}: quadratic reproduction {q}");
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn gradients_match_finite_differences() {
    for (dim, cloud, kind) in clouds() {
        let mls = Mls { dim, weight: Weight::Quartic, basis: Basis::Linear, min_rcond: 1e-12 };
        let x = [0.437, 0.3127, if dim == 3 { 0.271 } else { 0.0 }];
        let nb = nbrs(&cloud, &x);
        let mut sh = Shape::default();
        mls.shape(&x, &nb, &mut sh).unwrap();
        let h = 1e-6;
        for k in 0..dim {
            let mut xp = x;
            let mut xm = x;
            xp[k] += h;
            xm[k] -= h;
            // the same neighbour set, distances recomputed at the shifted points
            let at = |y: &[f64; 3]| {
                let nbs: Vec<Neighbour> = nb
                    .iter()
                    .map(|b| {
                        let (dist, grad_dist) = euclidean(y, &b.pos);
                        Neighbour { dist, grad_dist, ..*b }
                    })
                    .collect();
                let mut s = Shape::default();
                mls.shape(y, &nbs, &mut s).unwrap();
                s.phi
            };
            let (pp, pm) = (at(&xp), at(&xm));
            for i in 0..nb.len() {
                let fd = (pp[i] - pm[i]) / (2.0 * h);
                assert!((fd - sh.dphi[i][k]).abs() < 1e-6, "{dim}D {kind}: ∂_{k}φ_{i} {} vs FD {fd}", sh.dphi[i][k]);
            }
        }
    }
}

#[test]
fn the_values_alone_are_the_same_bits_as_the_full_shape_functions_and_fail_alike() {
    let points = [[0.43, 0.31, 0.27], [0.0, 0.0, 0.0], [0.97, 0.79, 0.6], [0.55, 0.05, 0.33]];
    for (dim, cloud, kind) in clouds() {
        for basis in [Basis::Linear, Basis::Quadratic] {
            for weight in [Weight::Cubic, Weight::Quartic, Weight::Wendland] {
                let mls = Mls { dim, weight, basis, min_rcond: 1e-12 };
                let (mut full, mut vals) = (Shape::default(), Shape::default());
                for x0 in points {
                    let x = if dim == 2 { [x0[0], x0[1], 0.0] } else { x0 };
                    let nb = nbrs(&cloud, &x);
                    mls.shape(&x, &nb, &mut full).unwrap();
                    mls.values(&x, &nb, &mut vals).unwrap();
                    assert_eq!(full.phi, vals.phi, "{dim}D {kind} {basis:?} {weight:?} at {x:?}");
                }
            }
        }
    }
    // a singular moment matrix is the same error
    let cloud = Cloud::build(2, [0.0; 3], [1.0, 1.0, 0.0], 0.1, 0.65, &Placement::Lattice).unwrap();
    let mls = Mls { dim: 2, weight: Weight::Cubic, basis: Basis::Linear, min_rcond: 1e-12 };
    let x = [0.52, 0.5, 0.0];
    let nb = nbrs(&cloud, &x);
    let (a, b) = (mls.shape(&x, &nb, &mut Shape::default()).unwrap_err(), mls.values(&x, &nb, &mut Shape::default()).unwrap_err());
    assert_eq!(a.to_string(), b.to_string());
}

#[test]
fn too_small_a_support_is_a_clear_error() {
    let cloud = Cloud::build(2, [0.0; 3], [1.0, 1.0, 0.0], 0.1, 0.65, &Placement::Lattice).unwrap();
    let mls = Mls { dim: 2, weight: Weight::Cubic, basis: Basis::Linear, min_rcond: 1e-12 };
    let x = [0.52, 0.5, 0.0];
    let nb = nbrs(&cloud, &x);
    let e = mls.shape(&x, &nb, &mut Shape::default()).unwrap_err();
    let MlsError::SingularMoment { neighbours, .. } = &e;
    assert!(*neighbours < 3);
    let msg = e.to_string();
    assert!(msg.contains("singular") && msg.contains("dilatation") && msg.contains("0.52"), "{msg}");
    // collinear supports: enough particles, all on one line
    let line: Vec<Neighbour> = (0..5)
        .map(|i| {
            let p = [0.5 + 0.01 * i as f64, 0.5, 0.0];
            let (dist, grad_dist) = euclidean(&x, &p);
            Neighbour { index: i, pos: p, rho: 0.3, dist, grad_dist }
        })
        .collect();
    let e = mls.shape(&x, &line, &mut Shape::default()).unwrap_err().to_string();
    assert!(e.contains("5 particle(s)") && e.contains("rcond"), "{e}");
}
