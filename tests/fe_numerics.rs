//! Pure numerics of the FE half (no MPI, no PETSc): element kernels,
//! quadrature, manufactured solutions, rigid-body detection.
use femfree::constraints::{free_rigid_modes, free_rigid_modes_along, Constraint};
use femfree::exact::Exact;
use femfree::fe::{self, quadrature, Material};
use femfree::mesh::box_mesh;

fn tet() -> [[f64; 3]; 4] {
    [[0.1, 0.0, 0.2], [1.3, 0.1, 0.0], [0.2, 0.9, 0.1], [0.3, 0.2, 1.1]]
}
fn tri() -> [[f64; 3]; 4] {
    [[0.1, 0.0, 0.0], [1.3, 0.2, 0.0], [0.4, 0.9, 0.0], [0.0; 3]]
}

#[test]
fn barycentric_gradients_reproduce_linear_functions() {
    for (dim, x) in [(2, tri()), (3, tet())] {
        let mut g = [[0.0; 3]; 4];
        let vol = fe::p1_gradients(dim, &x, &mut g).unwrap();
        assert!(vol > 0.0);
        // Σ_a ∇ψ_a = 0 and Σ_a x_a ⊗ ∇ψ_a = I.
        for k in 0..dim {
            let s: f64 = (0..=dim).map(|a| g[a][k]).sum();
            assert!(s.abs() < 1e-13);
            for l in 0..dim {
                let m: f64 = (0..=dim).map(|a| x[a][k] * g[a][l]).sum();
                assert!((m - if k == l { 1.0 } else { 0.0 }).abs() < 1e-13, "dim {dim} ({k},{l}) = {m}");
            }
        }
    }
}

#[test]
fn element_stiffness_is_symmetric_and_annihilates_rigid_motions() {
    let m = Material::new(210e3, 0.3, false);
    for (dim, x) in [(2, tri()), (3, tet())] {
        let n = (dim + 1) * dim;
        let mut ke = vec![0.0; n * n];
        fe::p1_stiffness(dim, &m, &x, &mut ke).unwrap();
        let scale = ke.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        for i in 0..n {
            for j in 0..n {
                assert!((ke[i * n + j] - ke[j * n + i]).abs() < 1e-12 * scale);
            }
        }
        // translations and the rotations ω × x
        let mut modes: Vec<Vec<f64>> = (0..dim).map(|c| (0..n).map(|r| if r % dim == c { 1.0 } else { 0.0 }).collect()).collect();
        let rot = |a: usize, c: usize| -> f64 {
            let p = x[a];
            match (dim, c) {
                (2, 0) => -p[1],
                (2, 1) => p[0],
                _ => unreachable!(),
            }
        };
        if dim == 2 {
            modes.push((0..n).map(|r| rot(r / 2, r % 2)).collect());
        } else {
            for w in 0..3 {
                let mut om = [0.0; 3];
                om[w] = 1.0;
                modes.push(
                    (0..n)
                        .map(|r| {
                            let p = x[r / 3];
                            let c = femfree::mesh::cross(om, p);
                            c[r % 3]
                        })
                        .collect(),
                );
            }
        }
        for md in modes {
            for i in 0..n {
                let f: f64 = (0..n).map(|j| ke[i * n + j] * md[j]).sum();
                assert!(f.abs() < 1e-11 * scale, "rigid mode gives force {f}");
            }
        }
        // positive on a pure strain
        let u: Vec<f64> = (0..n).map(|r| if r % dim == 0 { x[r / dim][0] } else { 0.0 }).collect();
        let e: f64 = (0..n).map(|i| u[i] * (0..n).map(|j| ke[i * n + j] * u[j]).sum::<f64>()).sum();
        assert!(e > 0.0);
    }
}

fn fact(n: u32) -> f64 {
    (1..=n).map(|k| k as f64).product()
}

/// ∫_T λ1^a λ2^b λ3^c / |T| by the rule (weights summing to 1).
fn monomial(r: &quadrature::Rule, [a, b, c]: [u32; 3]) -> f64 {
    r.points.iter().zip(&r.weights).map(|(p, w)| w * p[1].powi(a as i32) * p[2].powi(b as i32) * p[3].powi(c as i32)).sum()
}

/// ∫_T λ1^a λ2^b λ3^c = a! b! c! d! / (a+b+c+d)! |T| (normalised weights: × d!).
fn exact_monomial(dim: usize, [a, b, c]: [u32; 3]) -> f64 {
    fact(a) * fact(b) * fact(c) * fact(dim as u32) / fact(a + b + c + dim as u32)
}

#[test]
fn duffy_rules_are_exact_to_their_degree() {
    for dim in [2usize, 3] {
        for n in [2usize, 3, 4] {
            let deg = 2 * n - 1 - (dim - 1);
            let r = quadrature::simplex(dim, n);
            let wsum: f64 = r.weights.iter().sum();
            assert!((wsum - 1.0).abs() < 1e-14);
            for a in 0..=deg as u32 {
                for b in 0..=(deg as u32 - a) {
                    let c = if dim == 3 { deg as u32 - a - b } else { 0 };
                    let (q, exact) = (monomial(&r, [a, b, c]), exact_monomial(dim, [a, b, c]));
                    assert!((q - exact).abs() < 1e-13, "dim {dim} n {n} ({a},{b},{c}): {q} vs {exact}");
                }
            }
        }
        let r = quadrature::degree2(dim);
        assert!((monomial(&r, [2, 0, 0]) - exact_monomial(dim, [2, 0, 0])).abs() < 1e-14);
    }
}

#[test]
fn the_degree5_rules_integrate_every_monomial_up_to_degree_5() {
    for (dim, points) in [(2usize, 7usize), (3, 14)] {
        let r = quadrature::degree5(dim);
        assert_eq!(r.points.len(), points);
        assert!(r.weights.iter().all(|&w| w > 0.0));
        for p in &r.points {
            assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-15 && p.iter().all(|&l| l >= 0.0), "{p:?}");
        }
        let c_max = if dim == 3 { 5 } else { 0 };
        for a in 0..=5u32 {
            for b in 0..=5 - a {
                for c in 0..=c_max.min(5 - a - b) {
                    let (q, exact) = (monomial(&r, [a, b, c]), exact_monomial(dim, [a, b, c]));
                    assert!((q - exact).abs() < 1e-15, "dim {dim} ({a},{b},{c}): {q} vs {exact}");
                }
            }
        }
        // and not beyond: λ1⁶ is off
        let (q, exact) = (monomial(&r, [6, 0, 0]), exact_monomial(dim, [6, 0, 0]));
        assert!((q - exact).abs() > 1e-8, "dim {dim}: degree 6 integrated exactly?");
    }
}

#[test]
fn manufactured_body_force_is_minus_div_sigma() {
    // Central differences of σ(u) against the closed-form f.
    let ex = Exact::Trig { amplitude: [0.01, -0.02, 0.015], wavenumber: [1.3, 1.1, 0.9], phase: [0.3, 0.5, 0.7] };
    for (dim, m) in
        [(3usize, Material::new(1000.0, 0.3, false)), (2, Material::new(1000.0, 0.25, true)), (2, Material::new(5.0, 0.1, false))]
    {
        let x = [0.37, 0.61, 0.23];
        let h = 1e-5;
        let f = ex.body_force(&x, dim, &m);
        for i in 0..dim {
            let mut div = 0.0;
            for j in 0..dim {
                let (mut xp, mut xm) = (x, x);
                xp[j] += h;
                xm[j] -= h;
                div += (ex.stress(&xp, dim, &m)[i][j] - ex.stress(&xm, dim, &m)[i][j]) / (2.0 * h);
            }
            assert!((f[i] + div).abs() < 1e-6 * (1.0 + f[i].abs()), "dim {dim} comp {i}: f {} vs -div σ {}", f[i], -div);
        }
    }
}

#[test]
fn rigid_modes_left_free_by_the_constraints() {
    let m = box_mesh([0.0; 3], [1.0; 3], &[2, 2, 2]);
    let face = |tag: u32| -> Vec<u32> {
        let mut v: Vec<u32> = (0..m.n_facets()).filter(|&f| m.facet_tags[f] == tag).flat_map(|f| m.facet(f).to_vec()).collect();
        v.sort();
        v.dedup();
        v
    };
    let cons = |nodes: &[u32], comps: &[u8]| -> Vec<Constraint> {
        nodes.iter().flat_map(|&n| comps.iter().map(move |&c| Constraint { node: n, comp: c, value: 0.0 })).collect()
    };
    assert_eq!(free_rigid_modes(&m, &[]), 6);
    assert_eq!(free_rigid_modes(&m, &cons(&face(0), &[0, 1, 2])), 0, "a clamped face holds the body");
    // x-component on x = 0 only: y, z translations and the rotation about x stay free
    assert_eq!(free_rigid_modes(&m, &cons(&face(0), &[0])), 3);
    // symmetry planes x=0 (ux), y=0 (uy), z=0 (uz) hold it
    let mut c = cons(&face(0), &[0]);
    c.extend(cons(&face(2), &[1]));
    c.extend(cons(&face(4), &[2]));
    assert_eq!(free_rigid_modes(&m, &c), 0);
    let m2 = box_mesh([0.0; 3], [2.0, 1.0, 0.0], &[4, 2]);
    let left: Vec<u32> = (0..m2.n_facets()).filter(|&f| m2.facet_tags[f] == 0).flat_map(|f| m2.facet(f).to_vec()).collect();
    assert_eq!(free_rigid_modes(&m2, &cons(&left, &[0])), 1, "2D: ux on a line leaves uy free");
    assert_eq!(free_rigid_modes(&m2, &cons(&left, &[0, 1])), 0);
    // held along directions (normal springs): radial on an arc, the rotation
    // about its centre stays free; normal on a square's sides, nothing does
    let arc: Vec<[f64; 3]> =
        (0..9).map(|k| (k as f64 * std::f64::consts::FRAC_PI_2 / 8.0).sin_cos()).map(|(s, c)| [2.0 * c, 2.0 * s, 0.0]).collect();
    let radial: Vec<(u32, [f64; 3])> = arc.iter().enumerate().map(|(i, x)| (i as u32, [x[0] / 2.0, x[1] / 2.0, 0.0])).collect();
    assert_eq!(free_rigid_modes_along(2, &arc, &[], &radial), 1, "normal springs on an arc leave the rotation about its centre");
    let sq: Vec<[f64; 3]> = vec![[0.5, 0.0, 0.0], [1.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.5, 0.0], [0.2, 0.0, 0.0], [1.0, 0.8, 0.0]];
    let normals = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]];
    let along: Vec<(u32, [f64; 3])> = normals.iter().enumerate().map(|(i, n)| (i as u32, *n)).collect();
    assert_eq!(free_rigid_modes_along(2, &sq, &[], &along), 0, "normal springs around a square hold it");
    assert_eq!(free_rigid_modes_along(2, &sq, &[], &along[..1]), 2);
    // the directions reproduce the components: e_x at every node = comp 0
    let ex: Vec<(u32, [f64; 3])> = left.iter().map(|&n| (n, [1.0, 0.0, 0.0])).collect();
    assert_eq!(free_rigid_modes_along(2, m2.coords(), &[], &ex), 1);
}

#[test]
fn the_williams_fields_are_in_equilibrium_with_traction_free_faces() {
    // mode I, mode II and both, plane strain and plane stress
    for (m, k2) in
        [(Material::new(1000.0, 0.3, false), 0.0), (Material::new(70.0, 0.25, true), 0.0), (Material::new(1000.0, 0.3, false), 1.5)]
    {
        let nu = m.poisson;
        let kappa = if m.plane_stress { (3.0 - nu) / (1.0 + nu) } else { 3.0 - 4.0 * nu };
        let ex = Exact::Williams { tip: [0.1, -0.2, 0.0], k1: 2.0, k2, k3: 0.0, mu: m.mu, kappa };
        let h = 1e-6;
        for x in [[0.4, 0.1, 0.0], [-0.3, 0.25, 0.0], [-0.5, -0.05, 0.0], [0.2, -0.6, 0.0]] {
            // ∇u against central differences of u
            let g = ex.gradient(&x, 2);
            for j in 0..2 {
                let (mut xp, mut xm) = (x, x);
                xp[j] += h;
                xm[j] -= h;
                let (up, um) = (ex.displacement(&xp, 2), ex.displacement(&xm, 2));
                for i in 0..2 {
                    let fd = (up[i] - um[i]) / (2.0 * h);
                    assert!((g[i][j] - fd).abs() < 1e-6 * (1.0 + fd.abs()), "∂u{i}/∂x{j} at {x:?}: {} vs {fd}", g[i][j]);
                }
            }
            // div σ = 0 (no body force)
            let s = 1e-4;
            for i in 0..2 {
                let mut div = 0.0;
                for j in 0..2 {
                    let (mut xp, mut xm) = (x, x);
                    xp[j] += s;
                    xm[j] -= s;
                    div += (ex.stress(&xp, 2, &m)[i][j] - ex.stress(&xm, 2, &m)[i][j]) / (2.0 * s);
                }
                let scale = ex.stress(&x, 2, &m)[i][i].abs() / 0.1;
                assert!(div.abs() < 1e-5 * scale, "div σ_{i} = {div} at {x:?}");
            }
            assert_eq!(ex.body_force(&x, 2, &m), [0.0; 3]);
        }
        // the crack faces (y = tip_y ± 0, x < tip_x) carry no traction σ·(0, ±1)
        for sgn in [1.0, -1.0] {
            let st = ex.stress(&[-0.4, -0.2 + sgn * 1e-12, 0.0], 2, &m);
            let open = ex.displacement(&[-0.4, -0.2 + sgn * 1e-12, 0.0], 2)[1];
            assert!(st[1][1].abs() < 1e-9 && st[0][1].abs() < 1e-9, "{st:?}");
            assert!(sgn * open > 0.0, "the faces open: {open}");
        }
    }
}

/// What each rank of a box made by parts finds of the Dirichlet conditions
/// (its own nodes', on its part) joins into the whole mesh's list, the same
/// values in the same order, where two conditions share nodes (the later
/// wins); and the rigid-mode Gram matrices of the parts sum to the whole's
/// verdict.
#[test]
fn dirichlet_conditions_found_by_parts_join_into_the_whole_ones() {
    use femfree::constraints::{dirichlet_at, dirichlet_constraints, free_of_gram, rigid_gram};
    use femfree::mesh::BoxGrid;
    let text = r#"
name = "parts"
[mesh]
kind = "box"
min = [0.0, 0.0, 0.0]
max = [2.0, 1.0, 1.5]
cells = [5, 3, 4]
[material]
E = 1.0
nu = 0.3
[[dirichlet]]
boundary = "xmin"
value = [0.0, "0.1 * y", "z * z"]
[[dirichlet]]
boundary = "ymin"
components = [1]
value = [0.0, "x + 2 * z", 0.0]
[[dirichlet]]
boundary = "zmax"
components = [0, 2]
value = ["y", 0.0, "-x"]
"#;
    let scene = femfree::scene::load_text(std::path::Path::new("parts.toml"), text, &[]).unwrap();
    let cells = [5, 3, 4];
    let (grid, whole) = (BoxGrid::new([0.0; 3], [2.0, 1.0, 1.5], &cells), box_mesh([0.0; 3], [2.0, 1.0, 1.5], &cells));
    let want = dirichlet_constraints(&scene, &whole).unwrap();
    let nc = whole.node_cells();
    // three "ranks", by slabs in x
    let rank_of = |v: usize| (whole.x(v)[0] / 0.7) as usize;
    let (mut joined, mut gram) = (Vec::new(), vec![0.0; 36]);
    for r in 0..3 {
        let own: Vec<bool> = (0..whole.n_nodes()).map(|v| rank_of(v) == r).collect();
        let mut marks = vec![false; whole.n_cells()];
        (0..whole.n_nodes()).filter(|&v| own[v]).for_each(|v| nc.row(v).iter().for_each(|&c| marks[c as usize] = true));
        let part = grid.part(&marks, &own);
        let mine = dirichlet_at(&scene, &part, |v| own[v as usize], |_| true).unwrap();
        let g = rigid_gram(3, whole.bounds(), |v| *part.x(v as usize), &mine, &[]);
        gram.iter_mut().zip(g).for_each(|(a, b)| *a += b);
        joined.extend(mine);
    }
    joined.sort_by_key(|c| (c.node, c.comp));
    assert_eq!(joined.len(), want.len());
    for (a, b) in joined.iter().zip(&want) {
        assert_eq!((a.node, a.comp, a.value.to_bits()), (b.node, b.comp, b.value.to_bits()));
    }
    assert_eq!(free_of_gram(3, &gram), free_rigid_modes(&whole, &want));
    assert_eq!(free_of_gram(3, &gram), 0, "a clamped face holds the body");
}
