//! Post-processing of a P1 solution on the owned cells: strains, stresses,
//! von Mises, and error norms against an exact solution.
use super::{p1_displacement_gradient, p1_gradients, quadrature, von_mises};
use crate::exact::Exact;
use crate::material::PerCell;
use crate::mesh::Mesh;
use crate::thermal::Thermal;

/// Symmetric tensor in XDMF `Tensor6` order: xx, xy, xz, yy, yz, zz.
pub type Sym6 = [f64; 6];

fn sym6(t: &[[f64; 3]; 3]) -> Sym6 {
    [t[0][0], t[0][1], t[0][2], t[1][1], t[1][2], t[2][2]]
}

/// Per owned cell: strain, stress and von Mises stress.
pub struct CellFields {
    pub strain: Vec<Sym6>,
    pub stress: Vec<Sym6>,
    pub von_mises: Vec<f64>,
}

/// Squared norms summed over this rank's cells (sum over ranks, then sqrt).
#[derive(Clone, Copy, Debug, Default)]
pub struct ErrorSums {
    pub l2: f64,
    pub h1: f64,
    pub exact_l2: f64,
    pub exact_h1: f64,
}

/// The cell fields of the owned cells and, with an exact solution, the
/// error sums, in one pass over the cells (their coordinates, gradients and
/// displacements gathered once). `u(c)` gives the nodal displacements of
/// cell c; each cell takes its material and the temperature change at its
/// centroid (σ = C ε − c ΔT I).
pub fn cell_fields(
    mesh: &Mesh,
    cells: &[u32],
    materials: &PerCell,
    thermal: Option<&Thermal>,
    exact: Option<&Exact>,
    u: impl Fn(usize) -> [[f64; 3]; 4],
) -> (CellFields, Option<ErrorSums>) {
    match mesh.dim {
        2 => cell_fields_d::<2>(mesh, cells, materials, thermal, exact, u),
        _ => cell_fields_d::<3>(mesh, cells, materials, thermal, exact, u),
    }
}

fn cell_fields_d<const D: usize>(
    mesh: &Mesh,
    cells: &[u32],
    materials: &PerCell,
    thermal: Option<&Thermal>,
    exact: Option<&Exact>,
    u: impl Fn(usize) -> [[f64; 3]; 4],
) -> (CellFields, Option<ErrorSums>) {
    let mut out = CellFields {
        strain: Vec::with_capacity(cells.len()),
        stress: Vec::with_capacity(cells.len()),
        von_mises: Vec::with_capacity(cells.len()),
    };
    let rule = quadrature::degree5(D);
    let mut errors = ErrorSums::default();
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    for &c in cells {
        let c = c as usize;
        mesh.cell_coords(c, &mut x);
        let vol = p1_gradients(D, &x, &mut g).unwrap_or(0.0);
        let uc = u(c);
        let gr = p1_displacement_gradient(D, &g, &uc);
        let mut eps = [[0.0; 3]; 3];
        for i in 0..D {
            for j in 0..D {
                eps[i][j] = 0.5 * (gr[i][j] + gr[j][i]);
            }
        }
        let m = materials.of(c);
        let dt = crate::thermal::dt(thermal, &mesh.centroid(c));
        if D == 2 && m.plane_stress {
            eps[2][2] = m.plane_stress_strain_zz(eps[0][0] + eps[1][1], dt);
        }
        let s = m.stress_with_temperature(&gr, D, dt);
        out.strain.push(sym6(&eps));
        out.stress.push(sym6(&s));
        out.von_mises.push(von_mises(&s));
        if let Some(e) = exact {
            let cell = cell_error_sums::<D>(&rule, &x, &uc, &gr, e);
            errors.l2 += vol * cell.l2;
            errors.exact_l2 += vol * cell.exact_l2;
            errors.h1 += vol * cell.h1;
            errors.exact_h1 += vol * cell.exact_h1;
        }
    }
    (out, exact.map(|_| errors))
}

/// ‖u − u_h‖²_L2 and |u − u_h|²_H1 (and the exact solution's) on one cell
/// of unit volume, by the symmetric degree-5 rule (14 points on a
/// tetrahedron): the exact field by angle addition from the centroid
/// ([`Exact::value_and_gradient_near`]).
fn cell_error_sums<const D: usize>(
    rule: &quadrature::Rule,
    x: &[[f64; 3]; 4],
    uc: &[[f64; 3]; 4],
    gh: &[[f64; 3]; 3],
    exact: &Exact,
) -> ErrorSums {
    let centroid: [f64; 3] = std::array::from_fn(|k| (0..=D).map(|a| x[a][k]).sum::<f64>() / (D + 1) as f64);
    let near = exact.near(&centroid, D);
    let mut c = ErrorSums::default();
    for (l, w) in rule.points.iter().zip(&rule.weights) {
        let mut p = [0.0; 3];
        let mut uh = [0.0; 3];
        for a in 0..=D {
            for k in 0..D {
                p[k] += l[a] * x[a][k];
                uh[k] += l[a] * uc[a][k];
            }
        }
        let (ue, ge) = exact.value_and_gradient_near(&near, &p, D);
        let (mut l2, mut el2, mut h1, mut eh1) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..D {
            l2 += (ue[i] - uh[i]).powi(2);
            el2 += ue[i].powi(2);
            for j in 0..D {
                h1 += (ge[i][j] - gh[i][j]).powi(2);
                eh1 += ge[i][j].powi(2);
            }
        }
        c.l2 += w * l2;
        c.exact_l2 += w * el2;
        c.h1 += w * h1;
        c.exact_h1 += w * eh1;
    }
    c
}
