//! The coupling core (serial): overlap band, energy weights, M, R and the
//! transfer operator π = M⁻¹R reproducing constants and linear fields.
use femfree::coupling::{coupling, for_each_band_point, mass, overlap, r_rule, transfer, Multipliers};
use femfree::crack::Cracks;
use femfree::efg::{Background, Efg};
use femfree::fe::quadrature;
use femfree::mesh::box_mesh;
use femfree::mls::{Basis, Mls, Weight};
use femfree::particles::{Cloud, Placement};

#[test]
fn the_band_is_element_aligned_and_alpha_ramps_across_it() {
    // h = 0.125; the meshfree box is 8h × 4h, aligned with the mesh lines
    let m = box_mesh([0.0; 3], [2.0, 1.0, 0.0], &[16, 8]);
    let nc = m.node_cells();
    let (min, max) = ([0.5, 0.25, 0.0], [1.5, 0.75, 0.0]);
    let ov = overlap(&m, &nc, min, max, 1).unwrap();
    let area = |cells: &mut dyn Iterator<Item = usize>| {
        let mut a = 0.0;
        let mut x = [[0.0; 3]; 4];
        let mut g = [[0.0; 3]; 4];
        for c in cells {
            m.cell_coords(c, &mut x);
            a += femfree::fe::p1_gradients(2, &x, &mut g).unwrap();
        }
        a
    };
    let h = 0.125;
    assert!((area(&mut ov.cells.iter().map(|&c| c as usize)) - 20.0 * h * h).abs() < 1e-12, "band: 8h×4h less the 6h×2h core");
    assert!((area(&mut (0..m.n_cells()).filter(|&c| ov.removed[c])) - 12.0 * h * h).abs() < 1e-12, "core removed");
    for (v, x) in m.coords().iter().enumerate() {
        let strictly_in = x[0] > 0.5 + 1e-9 && x[0] < 1.5 - 1e-9 && x[1] > 0.25 + 1e-9 && x[1] < 0.75 - 1e-9;
        let want = if strictly_in { 0.0 } else { 1.0 };
        assert!((ov.alpha_fe[v] - want).abs() < 1e-15, "α_I at {x:?}: {}", ov.alpha_fe[v]);
    }
    let ov2 = overlap(&m, &nc, min, max, 2).unwrap();
    let mid = m.coords().iter().position(|x| (x[0] - 1.0).abs() < 1e-12 && (x[1] - 0.375).abs() < 1e-12).unwrap();
    assert!((ov2.alpha_fe[mid] - 0.5).abs() < 1e-15, "halfway across a two-layer band");
    let e = overlap(&m, &nc, [0.51, 0.26, 0.0], [0.6, 0.3, 0.0], 1).unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
}

// (with the paper's multipliers and with the dual ones: M diagonal, π a
// quasi-interpolant that reproduces the FE space)
#[test]
fn the_transfer_operator_reproduces_constants_and_linear_fields() {
    for ((dim, cells, min, max, spacing), mult) in BANDS.into_iter().flat_map(|b| [(b, Multipliers::Standard), (b, Multipliers::Dual)]) {
        let m = band_mesh(dim, cells);
        let nc = m.node_cells();
        let ov = overlap(&m, &nc, min, max, 1).unwrap();
        let mm = mass(&m, &ov, mult);
        for placement in [Placement::Lattice, Placement::Jittered { amount: 0.4, seed: 5 }] {
            let cloud = Cloud::build(dim, min, max, spacing, 2.6, &placement).unwrap();
            let bg = background(dim, min, max, spacing);
            let cracks = Cracks::new(Vec::new());
            let efg = quartic_linear(dim, &cloud, &cracks, &bg);
            let r = coupling(&m, &ov, &efg, &r_rule(dim, 3), mult).unwrap();
            for field in 0..=dim {
                let g = |x: &[f64; 3]| if field == 0 { 1.0 } else { 0.3 + 2.0 * x[field - 1] };
                let u: Vec<f64> = cloud.positions().iter().map(g).collect();
                let pu = transfer(&mm, &r, &u).unwrap();
                let err = ov.nodes.iter().zip(&pu).map(|(&s, v)| (v - g(m.x(s as usize))).abs()).fold(0.0, f64::max);
                println!("{dim}D {placement:?} {mult:?} field {field}: max π error {err:e}");
                assert!(err < 1e-12, "{dim}D {placement:?} {mult:?} field {field}: π error {err:e}");
            }
        }
    }
}

// R's default rule (the symmetric degree-5 one: 14 points per tetrahedron,
// 7 per triangle) against the Duffy rule of 3 points per direction it
// replaced (27 and 9 points, degree 3 and 4), both measured against a
// Duffy rule of 8 points per direction. φ_a is smooth only inside its
// support, whose edges cross the cells (δ < h here), so neither rule's
// degree is reached: both are a few % off entry by entry (the sums over
// the particles are exact for linear fields: the test above), and the new
// rule is as close with about half the points (measured: 2.93 % against
// 3.13 % in 3D, 6.36 % against 6.32 % in 2D).
#[test]
fn r_by_the_degree5_rule_is_as_close_to_the_exact_integral_as_by_the_denser_duffy_rule() {
    for (dim, cells, min, max, spacing) in BANDS {
        let m = band_mesh(dim, cells);
        let ov = overlap(&m, &m.node_cells(), min, max, 1).unwrap();
        let cloud = Cloud::build(dim, min, max, spacing, 1.6, &Placement::Lattice).unwrap();
        let bg = background(dim, min, max, spacing);
        let cracks = Cracks::new(Vec::new());
        let efg = quartic_linear(dim, &cloud, &cracks, &bg);
        let dense = |rule: &femfree::fe::quadrature::Rule| {
            let mut r = vec![0.0; ov.nodes.len() * cloud.len()];
            femfree::coupling::for_each_r(&m, &ov, &efg, rule, Multipliers::Standard, |s, a, v| {
                r[ov.nodes.binary_search(&s).unwrap() * cloud.len() + a as usize] += v
            })
            .unwrap();
            r
        };
        let reference = dense(&quadrature::simplex(dim, 8));
        let dist = |r: &[f64]| r.iter().zip(&reference).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let scale = reference.iter().map(|v| v * v).sum::<f64>().sqrt();
        let (new, old) = (dist(&dense(&r_rule(dim, 3))) / scale, dist(&dense(&quadrature::simplex(dim, 3))) / scale);
        println!("{dim}D: R's relative error, degree-5 rule {new:e}, 3-point Duffy {old:e}");
        assert!(new < 1.02 * old, "{dim}D: {new:e} against {old:e}");
    }
}

/// R's rows by the degree-5 rule, each point's particles searched and its
/// full shape functions computed: Σ w μ(ψ_s) φ_a, with the multiplier `mu`
/// a function of ψ_s (the identity for the paper's).
fn r_point_by_point(
    m: &femfree::mesh::Mesh,
    ov: &femfree::coupling::Overlap,
    efg: &Efg,
    mu: impl Fn(f64) -> f64,
) -> Vec<std::collections::BTreeMap<u32, f64>> {
    let mut want = vec![std::collections::BTreeMap::<u32, f64>::new(); ov.nodes.len()];
    let (mut ws, mut phi) = (femfree::efg::Workspace::default(), Vec::new());
    for_each_band_point(m, &ov.cells, &r_rule(m.dim, 3), |nodes, psi, x, w| {
        efg.shape_values(x, &mut ws, &mut phi)?;
        for (&s, &l) in nodes.iter().zip(psi) {
            let row = &mut want[ov.nodes.binary_search(&s).unwrap()];
            for &(a, v) in &phi {
                *row.entry(a).or_default() += w * mu(l) * v;
            }
        }
        Ok::<(), femfree::mls::MlsError>(())
    })
    .unwrap();
    want
}

// R is integrated with each band cell's particles searched once and φ
// alone computed: the same entries as a point-by-point search with the
// full shape functions.
#[test]
fn r_with_one_search_per_cell_equals_r_searched_point_by_point() {
    for (dim, cells, min, max, spacing) in BANDS {
        let m = band_mesh(dim, cells);
        let ov = overlap(&m, &m.node_cells(), min, max, 2).unwrap();
        for placement in [Placement::Lattice, Placement::Jittered { amount: 0.4, seed: 5 }] {
            let cloud = Cloud::build(dim, min, max, spacing, 1.9, &placement).unwrap();
            let bg = background(dim, min, max, spacing);
            let cracks = Cracks::new(Vec::new());
            let efg = quartic_linear(dim, &cloud, &cracks, &bg);
            let r = coupling(&m, &ov, &efg, &r_rule(dim, 3), Multipliers::Standard).unwrap();
            let want = r_point_by_point(&m, &ov, &efg, |l| l);
            let scale = want.iter().flat_map(|row| row.values()).fold(0.0f64, |m, v| m.max(v.abs()));
            for (k, row) in want.iter().enumerate() {
                let got: std::collections::BTreeMap<u32, f64> = r.rows[k].iter().copied().collect();
                let keys = |m: &std::collections::BTreeMap<u32, f64>| {
                    m.iter().filter(|e| e.1.abs() > 1e-14 * scale).map(|e| *e.0).collect::<Vec<_>>()
                };
                assert_eq!(keys(&got), keys(row), "{dim}D {placement:?}: the particles of R's row {k}");
                for (a, v) in row {
                    let g = got.get(a).copied().unwrap_or(0.0);
                    assert!((g - v).abs() <= 1e-13 * scale, "{dim}D {placement:?}: R[{k}][{a}] = {g:e}, point by point {v:e}");
                }
            }
        }
    }
}

/// A band case: dim, FE cells of the box [0, 2] × [0, 1] (2D) or of the
/// unit cube, the meshfree box's corners and the particle spacing.
type Band = (usize, &'static [usize], [f64; 3], [f64; 3], f64);

/// The 2D and 3D cases of the band tests.
const BANDS: [Band; 2] =
    [(2, &[16, 8], [0.5, 0.25, 0.0], [1.5, 0.75, 0.0], 0.05), (3, &[8, 8, 8], [0.25, 0.25, 0.25], [0.75, 0.75, 0.75], 0.0625)];

/// The FE mesh of a [`BANDS`] case.
fn band_mesh(dim: usize, cells: &[usize]) -> femfree::mesh::Mesh {
    box_mesh([0.0; 3], [if dim == 2 { 2.0 } else { 1.0 }, 1.0, if dim == 3 { 1.0 } else { 0.0 }], cells)
}

/// Background cells of the meshfree box, one per particle spacing.
fn background(dim: usize, min: [f64; 3], max: [f64; 3], spacing: f64) -> Background {
    let n_bg: Vec<usize> = (0..dim).map(|k| ((max[k] - min[k]) / spacing).round() as usize).collect();
    Background::new(dim, min, max, &n_bg, 2)
}

/// EFG with the quartic weight and the linear basis.
fn quartic_linear<'a>(dim: usize, cloud: &'a Cloud, cracks: &'a Cracks, bg: &'a Background) -> Efg<'a> {
    Efg { mls: Mls { dim, weight: Weight::Quartic, basis: Basis::Linear, min_rcond: 1e-12 }, cloud, cracks, bg }
}

/// A partition of n points on one rank (new = old).
fn one_part(n: usize) -> femfree::partition::Partition {
    femfree::partition::Partition {
        parts: 1,
        node_part: vec![0; n],
        new_of_old: (0..n as u32).collect(),
        old_of_new: (0..n as u32).collect(),
        node_start: vec![0, n],
        edge_cut: 0,
    }
}

// Requirement: M is symmetric positive definite on the nodes of Ξ (π = M⁻¹R exists).
#[test]
fn the_multiplier_mass_is_symmetric_positive_definite() {
    for (dim, cells, min, max, _) in BANDS {
        let m = band_mesh(dim, cells);
        let ov = overlap(&m, &m.node_cells(), min, max, 1).unwrap();
        let mm = mass(&m, &ov, Multipliers::Standard);
        let n = ov.nodes.len();
        let dense = faer::Mat::from_fn(n, n, |i, j| mm.rows[i].iter().find(|e| e.0 as usize == j).map_or(0.0, |e| e.1));
        let asym = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).map(|(i, j)| (dense[(i, j)] - dense[(j, i)]).abs()).fold(0.0, f64::max);
        assert!(asym < 1e-17, "{dim}D: M is symmetric ({asym:e})");
        let ev = dense.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
        println!("{dim}D: M on {n} nodes, eigenvalues {:.3e} … {:.3e}", ev[0], ev[n - 1]);
        assert!(ev[0] > 1e-3 * ev[n - 1], "{dim}D: M is positive definite and well conditioned: {:e} {:e}", ev[0], ev[n - 1]);
    }
}

// Requirement (method.md §4): the dual multipliers μ_s = (d + 2) ψ_s − 1
// are biorthogonal to the FE basis on each cell, ∫_T μ_s ψ_p = δ_sp |T| /
// (d + 1), so M is W exactly; R by them is (d + 2) R − the column sums of
// each cell's ∫ ψ_s φ_a, here against μ_s integrated point by point.
#[test]
fn the_dual_multipliers_are_biorthogonal_to_the_fe_basis_and_r_integrates_them() {
    for (dim, cells, min, max, spacing) in BANDS {
        let m = band_mesh(dim, cells);
        let ov = overlap(&m, &m.node_cells(), min, max, 1).unwrap();
        let mut gram = std::collections::BTreeMap::<(u32, u32), f64>::new();
        let mut volume = std::collections::BTreeMap::<u32, f64>::new();
        // the degree-5 rule integrates μ_s ψ_p (quadratic) exactly
        for_each_band_point(&m, &ov.cells, &r_rule(dim, 3), |nodes, psi, _, w| {
            for (i, &s) in nodes.iter().enumerate() {
                *volume.entry(s).or_default() += w * psi[i];
                for (j, &p) in nodes.iter().enumerate() {
                    *gram.entry((s, p)).or_default() += w * ((dim + 2) as f64 * psi[i] - 1.0) * psi[j];
                }
            }
            Ok::<(), ()>(())
        })
        .unwrap();
        let worst = gram.iter().map(|(&(s, p), &v)| (v - if s == p { volume[&s] } else { 0.0 }).abs()).fold(0.0, f64::max);
        println!("{dim}D: ∫ μ_s ψ_p − δ_sp W_s at most {worst:e}");
        assert!(worst < 1e-15, "{dim}D: {worst:e}");
        let dual = mass(&m, &ov, Multipliers::Dual);
        for (k, row) in dual.rows.iter().enumerate() {
            assert_eq!(row.len(), 1, "{dim}D: M is diagonal");
            assert!((row[0].1 - volume[&ov.nodes[k]]).abs() < 1e-15 * volume[&ov.nodes[k]].max(1.0));
        }
        let cloud = Cloud::build(dim, min, max, spacing, 1.6, &Placement::Jittered { amount: 0.4, seed: 5 }).unwrap();
        let (bg, cracks) = (background(dim, min, max, spacing), Cracks::new(Vec::new()));
        let efg = quartic_linear(dim, &cloud, &cracks, &bg);
        let r = coupling(&m, &ov, &efg, &r_rule(dim, 3), Multipliers::Dual).unwrap();
        let want = r_point_by_point(&m, &ov, &efg, |l| (dim + 2) as f64 * l - 1.0);
        let scale = want.iter().flat_map(|row| row.values()).fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = r
            .rows
            .iter()
            .zip(&want)
            .flat_map(|(row, w)| row.iter().map(move |&(a, v)| (v - w.get(&a).copied().unwrap_or(0.0)).abs()))
            .fold(0.0, f64::max);
        println!("{dim}D: R by the dual multipliers against μ_s point by point: {:e}", diff / scale);
        assert!(diff < 1e-13 * scale, "{dim}D: {:e}", diff / scale);
        assert_eq!(r.rows.iter().map(Vec::len).sum::<usize>(), want.iter().map(|w| w.len()).sum::<usize>());
    }
}

// Requirement: K_II (EFG, no boundary terms) is symmetric and holds the
// rigid-body modes in its kernel (linear MLS reproduces them exactly, so
// only round-off is left).
#[test]
fn the_meshfree_stiffness_is_symmetric_with_the_rigid_modes_in_its_kernel() {
    use femfree::efg::{assemble, Bc};
    for (dim, spacing) in [(2usize, 0.125), (3, 0.25)] {
        let (min, max) = ([0.0; 3], [1.0, 1.0, if dim == 3 { 1.0 } else { 0.0 }]);
        let cloud = Cloud::build(dim, min, max, spacing, 2.2, &Placement::Jittered { amount: 0.3, seed: 3 }).unwrap();
        let n_bg = vec![(1.0 / spacing) as usize; dim];
        let bg = Background::new(dim, min, max, &n_bg, 4);
        let cracks = Cracks::new(Vec::new());
        let efg = quartic_linear(dim, &cloud, &cracks, &bg);
        let mat = femfree::material::Material::new(1000.0, 0.3, false);
        let materials = femfree::material::Materials::uniform(mat);
        let bc = Bc::unloaded(&mat, &materials, 0.0);
        let part = one_part(cloud.len());
        let own = femfree::layout::Layout::of(dim, &part, 0);
        let k = assemble(&efg, &bc, &part, &own).unwrap().k;
        let get = |r: usize, c: usize| k.row(r).find(|e| e.0 as usize == c).map_or(0.0, |e| e.1);
        let scale = k.vals.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut asym: f64 = 0.0;
        for r in 0..k.rows() {
            for (c, v) in k.row(r) {
                asym = asym.max((v - get(c as usize, r)).abs());
            }
        }
        assert!(asym <= 1e-13 * scale, "{dim}D: K_II symmetric ({asym:e} of {scale:e})");
        // translations and the (infinitesimal) rotations, as coefficients
        // translation e_q (q < d) or rotation about axis q − d (ω × x)
        let mode = |q: usize, x: &[f64; 3]| -> [f64; 3] {
            match (dim, q) {
                (_, q) if q < dim => std::array::from_fn(|i| if i == q { 1.0 } else { 0.0 }),
                (2, _) => [-x[1], x[0], 0.0],
                (_, 3) => [0.0, -x[2], x[1]],
                (_, 4) => [x[2], 0.0, -x[0]],
                _ => [-x[1], x[0], 0.0],
            }
        };
        for q in 0..if dim == 2 { 3 } else { 6 } {
            let u: Vec<f64> = cloud.positions().iter().flat_map(|x| mode(q, x)[..dim].to_vec()).collect();
            let ku = (0..k.rows()).map(|r| k.row(r).map(|(c, v)| v * u[c as usize]).sum::<f64>().abs()).fold(0.0, f64::max);
            println!("{dim}D mode {q}: max |K_II r| = {ku:e} (max |K| {scale:e})");
            assert!(ku <= 1e-11 * scale, "{dim}D: rigid mode {q} in the kernel of K_II ({ku:e})");
        }
    }
}

#[test]
fn the_joint_partitions_pairs_are_the_band_cells_balls_and_hold_rs_pattern() {
    use femfree::coupling::{cell_ball, r_pairs};
    for (dim, cells, min, max, spacing) in BANDS {
        let m = band_mesh(dim, cells);
        let ov = overlap(&m, &m.node_cells(), min, max, 1).unwrap();
        let cloud = Cloud::build(dim, min, max, spacing, 2.6, &Placement::Jittered { amount: 0.4, seed: 5 }).unwrap();
        // the definition: each band cell's nodes with the particles within
        // its circumradius + ρ_max of its center, sorted, without repeats
        let mut want = Vec::new();
        let (mut near, mut x) = (Vec::new(), [[0.0; 3]; 4]);
        for &c in &ov.cells {
            let (center, radius) = cell_ball(&m, c, &mut x);
            cloud.within(&center, radius + cloud.rho_max(), &mut near);
            for &s in m.cell(c as usize) {
                want.extend(near.iter().map(|&a| (s, a)));
            }
        }
        want.sort_unstable();
        want.dedup();
        let got = r_pairs(&m, &ov, &cloud);
        assert_eq!(got, want, "{dim}D");
        let (bg, cracks) = (background(dim, min, max, spacing), Cracks::new(Vec::new()));
        let r = coupling(&m, &ov, &quartic_linear(dim, &cloud, &cracks, &bg), &r_rule(dim, 3), Multipliers::Standard).unwrap();
        for (k, row) in r.rows.iter().enumerate() {
            for &(a, _) in row {
                assert!(got.binary_search(&(ov.nodes[k], a)).is_ok(), "{dim}D: R's entry (node {}, particle {a})", ov.nodes[k]);
            }
        }
    }
}
