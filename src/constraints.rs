//! Dirichlet constraints of the FE subdomain, and the check that a set of
//! constrained dofs holds the body (no rigid-body mode left free).
use crate::mesh::{Mesh, MeshError};
use crate::scene::Scene;

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum ConstraintError {
    #[error("the body is not held: the Dirichlet conditions and springs leave {free} rigid-body mode(s) free (a floating body has no unique solution); add a `[[dirichlet]]` condition (or a `[[spring]]`) on enough boundaries/components")]
    Floating { free: usize },
    #[error("{key}: boundary \"{name}\" has no facets in this mesh")]
    EmptyBoundary { key: String, name: String },
    #[error("{key} = {given:?}: component {component} does not exist in this {dim}D mesh; the components are 0..{last}")]
    Component { key: String, given: Vec<usize>, component: usize, dim: usize, last: usize },
    #[error(transparent)]
    Mesh(#[from] MeshError),
}

/// A constrained dof: natural node, component, value.
#[derive(Clone, Copy, Debug)]
pub struct Constraint {
    pub node: u32,
    pub comp: u8,
    pub value: f64,
}

/// The components `dirichlet[k]` holds in a `d`-dimensional problem: the
/// given ones, or all d (a scene with a Gmsh mesh alone learns d from the
/// mesh); a component ≥ d is an error naming the key.
pub fn components(dc: &crate::scene::Dirichlet, k: usize, d: usize) -> Result<Vec<usize>, ConstraintError> {
    match &dc.given {
        None => Ok((0..d).collect()),
        Some(c) => match c.iter().find(|&&i| i >= d) {
            None => Ok(c.clone()),
            Some(&component) => Err(ConstraintError::Component {
                key: format!("dirichlet[{k}].components"),
                given: c.clone(),
                component,
                dim: d,
                last: d - 1,
            }),
        },
    }
}

/// All Dirichlet constraints of a whole mesh (every rank computes the same
/// list), by node and component. Whether they hold the body is [`held`]'s
/// question: in a coupled scene the meshfree side's faces may hold it
/// instead.
pub fn dirichlet_constraints(scene: &Scene, mesh: &Mesh) -> Result<Vec<Constraint>, ConstraintError> {
    dirichlet_at(scene, mesh, |_| true, |any| any)
}

/// The Dirichlet constraints of the nodes `keep` keeps, from the facets
/// `mesh` holds (of a cut mesh: those whose nodes it keeps), by node and
/// component. `anywhere` says whether any part holds a facet of a
/// condition's boundary, given whether `mesh` does (on a rank's part: a
/// reduction over the ranks, which all reach it, the names and components
/// being checked alike on every rank); the errors come in the conditions'
/// order.
pub fn dirichlet_at(
    scene: &Scene,
    mesh: &Mesh,
    keep: impl Fn(u32) -> bool,
    anywhere: impl Fn(bool) -> bool,
) -> Result<Vec<Constraint>, ConstraintError> {
    let d = mesh.dim;
    // (dof, value), a later condition's value winning at a node two share
    let mut values: Vec<(usize, f64)> = Vec::new();
    for (k, dc) in scene.dirichlet.iter().enumerate() {
        let key = format!("dirichlet[{k}].boundary");
        let tag = mesh.boundary_id(&dc.boundary, &key)?;
        let components = components(dc, k, d)?;
        let mut any = false;
        for f in (0..mesh.n_facets()).filter(|&f| mesh.facet_tags[f] == tag) {
            any = true;
            for &n in mesh.facet(f).iter().filter(|&&n| keep(n)) {
                let x = *mesh.x(n as usize);
                let u = dc.value.at(scene.exact.as_ref(), &x, |e, p| e.displacement(p, d));
                values.extend(components.iter().map(|&c| (n as usize * d + c, u[c])));
            }
        }
        if !anywhere(any) {
            return Err(ConstraintError::EmptyBoundary { key, name: dc.boundary.clone() });
        }
    }
    // stable: each dof's entries stay in the conditions' order, the last wins
    values.sort_by_key(|&(dof, _)| dof);
    let mut list: Vec<Constraint> = Vec::new();
    for (dof, value) in values {
        let c = Constraint { node: (dof / d) as u32, comp: (dof % d) as u8, value };
        match list.last_mut() {
            Some(l) if (l.node, l.comp) == (c.node, c.comp) => *l = c,
            _ => list.push(c),
        }
    }
    Ok(list)
}

/// The constrained dofs (`Constraint::node` indexing `coords`), and the
/// nodes held along a direction (`along`: normal springs), hold the body:
/// the rigid-body modes restricted to them have full rank.
pub fn held(d: usize, coords: &[[f64; 3]], constrained: &[Constraint], along: &[(u32, [f64; 3])]) -> Result<(), ConstraintError> {
    match free_rigid_modes_along(d, coords, constrained, along) {
        0 => Ok(()),
        free => Err(ConstraintError::Floating { free }),
    }
}

/// Number of rigid-body modes that the constrained dofs leave free: the
/// rank deficiency of the Gram matrix of the modes on those dofs.
pub fn free_rigid_modes(mesh: &Mesh, constrained: &[Constraint]) -> usize {
    free_rigid_modes_at(mesh.dim, mesh.coords(), constrained)
}

/// [`free_rigid_modes`] for any point set (`Constraint::node` indexes `coords`).
pub fn free_rigid_modes_at(d: usize, coords: &[[f64; 3]], constrained: &[Constraint]) -> usize {
    free_rigid_modes_along(d, coords, constrained, &[])
}

/// [`free_rigid_modes_at`] with nodes also held along directions: the
/// mode's displacement there projected on the direction.
pub fn free_rigid_modes_along(d: usize, coords: &[[f64; 3]], constrained: &[Constraint], along: &[(u32, [f64; 3])]) -> usize {
    free_of_gram(d, &rigid_gram(d, crate::mesh::bounds_of(coords), |n| coords[n as usize], constrained, along))
}

/// The Gram matrix (row-major, 3 or 6 modes) of the rigid-body modes on
/// the constrained dofs and along the directions given, about the centre of
/// the body's box `lo..hi` and scaled by its size; `x` gives a node's
/// position. A sum over disjoint sets of rows is the Gram of their union,
/// so the ranks may sum theirs.
pub fn rigid_gram(
    d: usize,
    (lo, hi): ([f64; 3], [f64; 3]),
    x: impl Fn(u32) -> [f64; 3],
    constrained: &[Constraint],
    along: &[(u32, [f64; 3])],
) -> Vec<f64> {
    let nm = if d == 2 { 3 } else { 6 };
    let c: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let l = (0..d).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max).max(f64::MIN_POSITIVE);
    let mut g = vec![0.0; nm * nm];
    let unit = |i: usize| std::array::from_fn::<f64, 3, _>(|k| if k == i { 1.0 } else { 0.0 });
    let rows = constrained.iter().map(|k| (k.node, unit(k.comp as usize))).chain(along.iter().copied());
    for (node, dir) in rows {
        let x = x(node);
        let r: Vec<f64> = (0..3).map(|i| (x[i] - c[i]) / l).collect();
        let mut m = vec![0.0; nm];
        // each mode's displacement at x, along dir: translations, then rotations ω × r
        m[..d].copy_from_slice(&dir[..d]);
        if d == 2 {
            m[2] = -r[1] * dir[0] + r[0] * dir[1];
        } else {
            let rot = [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]];
            for (q, row) in rot.iter().enumerate() {
                m[3 + q] = (0..3).map(|i| row[i] * dir[i]).sum();
            }
        }
        for a in 0..nm {
            for b in 0..nm {
                g[a * nm + b] += m[a] * m[b];
            }
        }
    }
    g
}

/// The rigid-body modes a [`rigid_gram`] leaves free: its rank deficiency
/// (singular values above 1e-10 of the largest count).
pub fn free_of_gram(d: usize, g: &[f64]) -> usize {
    let nm = if d == 2 { 3 } else { 6 };
    let gm = faer::Mat::from_fn(nm, nm, |a, b| g[a * nm + b]);
    let sv = gm.singular_values().expect("the SVD of a small symmetric matrix converges");
    let tol = 1e-10 * sv.first().copied().unwrap_or(0.0).max(f64::MIN_POSITIVE);
    nm - sv.iter().filter(|&&s| s > tol).count()
}
