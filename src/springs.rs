//! Elastic supports: springs that tie a boundary to the ground, with a
//! stiffness per unit area k_i for each component (a Winkler foundation),
//! or k_n along the outward normal (a curved boundary on a foundation),
//!
//!   a(u, v) += ∫_Γ Σ_i k_i u_i v_i    or    ∫_Γ k_n (u·n)(v·n).
//!
//! On the FE side the facets' P1 mass goes into K_I's rows (the facet's
//! nodes share a cell, so the pattern already holds the entries); on the
//! meshfree side the same term is integrated on the box face
//! ([`crate::efg`]). A spring holds the components it acts on in the
//! floating-body check (a normal spring: the displacement along the normal).
use crate::constraints::Constraint;
use crate::mesh::{Mesh, MeshError};
use crate::partition::Partition;
use crate::sparse::LocalCsr;

/// `[[spring]]`: a boundary and its stiffness per unit area (per component;
/// 0 leaves a component free).
#[derive(Clone, Debug, PartialEq)]
pub struct Spring {
    pub boundary: String,
    /// Per component (0 when the spring acts along the normal).
    pub stiffness: [f64; 3],
    /// Along the outward normal (0 when it acts per component).
    pub normal: f64,
    /// How many components the scene gave (0: one number for all), checked
    /// against a Gmsh mesh's dimension once it is read.
    pub given: usize,
}

impl Spring {
    /// The per-component stiffness on a face whose normal is axis `axis`
    /// (the meshfree box's faces).
    pub fn on_axis(&self, axis: usize) -> [f64; 3] {
        if self.normal > 0.0 {
            let mut k = [0.0; 3];
            k[axis] = self.normal;
            k
        } else {
            self.stiffness
        }
    }
}

/// The measure of facet f (a length in 2D, an area in 3D).
pub fn facet_measure(mesh: &Mesh, f: usize) -> f64 {
    let n = mesh.facet(f);
    let x0 = *mesh.x(n[0] as usize);
    let t = crate::mesh::sub(*mesh.x(n[1] as usize), x0);
    if mesh.dim == 2 {
        crate::mesh::dot(t, t).sqrt()
    } else {
        let c = crate::mesh::cross(t, crate::mesh::sub(*mesh.x(n[2] as usize), x0));
        0.5 * crate::mesh::dot(c, c).sqrt()
    }
}

/// Adds ∫ k_i w φ_a φ_b into this rank's rows of K_I (FE numbering: dof =
/// new node · d + component; `first_row` = the rank's first dof), with the
/// weight w(x) (α_I of a coupled problem, linear on a facet) integrated by a
/// rule exact to degree 3.
pub fn add_fe(
    mesh: &Mesh,
    node_cells: &crate::mesh::Csr,
    part: &Partition,
    rank: usize,
    springs: &[Spring],
    first_row: usize,
    weight: &dyn Fn(&[f64; 3]) -> f64,
    k: &mut LocalCsr,
) -> Result<(), MeshError> {
    let d = mesh.dim;
    let rule = crate::fe::quadrature::simplex(d - 1, 2);
    for (s, sp) in springs.iter().enumerate() {
        let tag = mesh.boundary_id(&sp.boundary, &format!("spring[{s}].boundary"))?;
        for f in (0..mesh.n_facets()).filter(|&f| mesh.facet_tags[f] == tag) {
            let nodes = mesh.facet(f);
            if nodes.iter().all(|&a| part.node_part[a as usize] != rank as u32) {
                continue;
            }
            // m_ab = ∫_f w φ_a φ_b (φ = the barycentric coordinates on the facet)
            let area = facet_measure(mesh, f);
            let mut m = [[0.0; 3]; 3];
            for (l, wq) in rule.points.iter().zip(&rule.weights) {
                let mut x = [0.0; 3];
                for (a, &n) in nodes.iter().enumerate() {
                    for k in 0..3 {
                        x[k] += l[a] * mesh.x(n as usize)[k];
                    }
                }
                let w = wq * area * weight(&x);
                for a in 0..d {
                    for b in 0..d {
                        m[a][b] += w * l[a] * l[b];
                    }
                }
            }
            // the d × d stiffness of the spring: diag(k) or k_n n nᵀ
            let n = if sp.normal > 0.0 { mesh.facet_normal(f, node_cells) } else { [0.0; 3] };
            let kij = |i: usize, j: usize| {
                if sp.normal > 0.0 {
                    sp.normal * n[i] * n[j]
                } else if i == j {
                    sp.stiffness[i]
                } else {
                    0.0
                }
            };
            for (ia, &a) in nodes.iter().enumerate() {
                if part.node_part[a as usize] != rank as u32 {
                    continue;
                }
                let an = part.new_of_old[a as usize] as usize;
                for (ib, &b) in nodes.iter().enumerate() {
                    let bn = part.new_of_old[b as usize] as usize;
                    let m = m[ia][ib];
                    for i in 0..d {
                        let row = an * d + i - first_row;
                        let (r0, r1) = (k.rowptr[row] as usize, k.rowptr[row + 1] as usize);
                        for j in 0..d {
                            let v = kij(i, j);
                            if v == 0.0 {
                                continue;
                            }
                            let col = (bn * d + j) as crate::petsc::Int;
                            let at = k.cols[r0..r1].binary_search(&col).expect("a facet's nodes share a cell: the pattern holds them");
                            k.vals[r0 + at] += v * m;
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// What the springs hold, for the floating-body check (natural node ids):
/// the (node, component) pairs of per-component springs, and the nodes of
/// normal springs with the facet's normal.
pub fn held_fe(mesh: &Mesh, node_cells: &crate::mesh::Csr, springs: &[Spring]) -> (Vec<Constraint>, Vec<(u32, [f64; 3])>) {
    let (mut held, mut along) = (Vec::new(), Vec::new());
    for sp in springs {
        let Ok(tag) = mesh.boundary_id(&sp.boundary, "") else { continue };
        for f in (0..mesh.n_facets()).filter(|&f| mesh.facet_tags[f] == tag) {
            if sp.normal > 0.0 {
                let n = mesh.facet_normal(f, node_cells);
                along.extend(mesh.facet(f).iter().map(|&v| (v, n)));
            } else {
                for &v in mesh.facet(f) {
                    held.extend((0..mesh.dim).filter(|&i| sp.stiffness[i] > 0.0).map(|comp| Constraint {
                        node: v,
                        comp: comp as u8,
                        value: 0.0,
                    }));
                }
            }
        }
    }
    (held, along)
}
