//! The coupling core (serial): overlap band, energy weights, M, R and the
//! transfer operator π = M⁻¹R reproducing constants and linear fields.
use femfree::coupling::{coupling, mass, overlap, transfer};
use femfree::crack::Cracks;
use femfree::efg::{Background, Efg};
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
    for (v, x) in m.coords.iter().enumerate() {
        let strictly_in = x[0] > 0.5 + 1e-9 && x[0] < 1.5 - 1e-9 && x[1] > 0.25 + 1e-9 && x[1] < 0.75 - 1e-9;
        let want = if strictly_in { 0.0 } else { 1.0 };
        assert!((ov.alpha_fe[v] - want).abs() < 1e-15, "α_I at {x:?}: {}", ov.alpha_fe[v]);
    }
    let ov2 = overlap(&m, &nc, min, max, 2).unwrap();
    let mid = m.coords.iter().position(|x| (x[0] - 1.0).abs() < 1e-12 && (x[1] - 0.375).abs() < 1e-12).unwrap();
    assert!((ov2.alpha_fe[mid] - 0.5).abs() < 1e-15, "halfway across a two-layer band");
    let e = overlap(&m, &nc, [0.51, 0.26, 0.0], [0.6, 0.3, 0.0], 1).unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
}

#[test]
fn the_transfer_operator_reproduces_constants_and_linear_fields() {
    for (dim, cells, min, max, spacing) in [
        (2usize, vec![16usize, 8], [0.5, 0.25, 0.0], [1.5, 0.75, 0.0], 0.05),
        (3, vec![8, 8, 8], [0.25, 0.25, 0.25], [0.75, 0.75, 0.75], 0.0625),
    ] {
        let m = box_mesh([0.0; 3], [if dim == 2 { 2.0 } else { 1.0 }, 1.0, if dim == 3 { 1.0 } else { 0.0 }], &cells);
        let nc = m.node_cells();
        let ov = overlap(&m, &nc, min, max, 1).unwrap();
        let mm = mass(&m, &ov);
        for placement in [Placement::Lattice, Placement::Jittered { amount: 0.4, seed: 5 }] {
            let cloud = Cloud::build(dim, min, max, spacing, 2.6, &placement).unwrap();
            let n_bg: Vec<usize> = (0..dim).map(|k| ((max[k] - min[k]) / spacing).round() as usize).collect();
            let bg = Background::new(dim, min, max, &n_bg, 2);
            let cracks = Cracks::new(Vec::new());
            let efg = Efg {
                mls: Mls { dim, weight: Weight::Quartic, basis: Basis::Linear, min_rcond: 1e-12 },
                cloud: &cloud,
                cracks: &cracks,
                bg: &bg,
            };
            let r = coupling(&m, &ov, &efg, 3).unwrap();
            for field in 0..=dim {
                let g = |x: &[f64; 3]| if field == 0 { 1.0 } else { 0.3 + 2.0 * x[field - 1] };
                let u: Vec<f64> = cloud.pos.iter().map(g).collect();
                let pu = transfer(&mm, &r, &u, 1e-15);
                let err = ov.nodes.iter().zip(&pu).map(|(&s, v)| (v - g(&m.coords[s as usize])).abs()).fold(0.0, f64::max);
                println!("{dim}D {placement:?} field {field}: max π error {err:e}");
                assert!(err < 1e-12, "{dim}D {placement:?} field {field}: π error {err:e}");
            }
        }
    }
}
