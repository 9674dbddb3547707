//! Mesh generation and Gmsh import (no MPI, no PETSc).
use femfree::fe;
use femfree::mesh::{box_mesh, read_gmsh, Mesh};

fn measure(m: &Mesh) -> (f64, Vec<f64>) {
    let mut vol = 0.0;
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    for c in 0..m.n_cells() {
        m.cell_coords(c, &mut x);
        vol += fe::p1_gradients(m.dim, &x, &mut g).expect("no degenerate cells");
    }
    let mut area = vec![0.0; m.boundary_names.len()];
    for f in 0..m.n_facets() {
        let p: Vec<[f64; 3]> = m.facet(f).iter().map(|&n| *m.x(n as usize)).collect();
        let a = if m.dim == 2 {
            let t = [p[1][0] - p[0][0], p[1][1] - p[0][1], 0.0];
            (t[0] * t[0] + t[1] * t[1]).sqrt()
        } else {
            let u = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
            let v = [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]];
            let c = femfree::mesh::cross(u, v);
            0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
        };
        area[m.facet_tags[f] as usize] += a;
    }
    (vol, area)
}

#[test]
fn box_meshes_fill_the_box_and_name_its_faces() {
    let m = box_mesh([0.0, 0.0, 0.0], [2.0, 1.0, 3.0], &[3, 2, 4]);
    assert_eq!(m.n_nodes(), 4 * 3 * 5);
    assert_eq!(m.n_cells(), 6 * 3 * 2 * 4);
    let (vol, area) = measure(&m);
    assert!((vol - 6.0).abs() < 1e-12);
    let want = [3.0, 3.0, 6.0, 6.0, 2.0, 2.0];
    for (a, w) in area.iter().zip(want) {
        assert!((a - w).abs() < 1e-12, "{area:?}");
    }
    // Conforming: every interior face is shared by exactly two tets.
    let mut faces = std::collections::HashMap::new();
    for c in 0..m.n_cells() {
        let n = m.cell(c);
        for skip in 0..4 {
            let mut f: Vec<u32> = (0..4).filter(|&k| k != skip).map(|k| n[k]).collect();
            f.sort();
            *faces.entry(f).or_insert(0) += 1;
        }
    }
    let boundary = faces.values().filter(|&&k| k == 1).count();
    assert!(faces.values().all(|&k| k <= 2));
    assert_eq!(boundary, m.n_facets(), "boundary faces of the tets are exactly the named facets");
    let m2 = box_mesh([0.0; 3], [2.0, 1.0, 0.0], &[4, 3]);
    let (a2, l2) = measure(&m2);
    assert!((a2 - 2.0).abs() < 1e-12);
    assert_eq!(l2.len(), 4);
    assert!((l2[0] - 1.0).abs() < 1e-12 && (l2[2] - 2.0).abs() < 1e-12);
}

#[test]
fn normals_point_out_of_the_box() {
    let m = box_mesh([0.0; 3], [1.0; 3], &[2, 2, 2]);
    let nc = m.node_cells();
    let want = [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]];
    for f in 0..m.n_facets() {
        let n = m.facet_normal(f, &nc);
        let w = want[m.facet_tags[f] as usize];
        assert!((0..3).all(|k| (n[k] - w[k]).abs() < 1e-12), "facet {f}: {n:?} vs {w:?}");
    }
}

#[test]
fn a_ranks_own_rows_are_the_whole_lists_rows_and_orient_its_facets() {
    // a rank keeps the cells and the neighbours of its own nodes only: those
    // rows equal the whole lists' rows, the others are empty, and a facet
    // with one own node (its first or not) still finds its cell
    let m = box_mesh([0.0; 3], [1.0; 3], &[3, 2, 2]);
    let (nc, ng) = (m.node_cells(), m.node_graph(&m.node_cells()));
    let own = |v: usize| m.x(v)[0] > 0.5;
    let (nc_own, ng_own) = (m.node_cells_where(own), m.node_graph(&m.node_cells_where(own)));
    assert_eq!(ng.keep_rows(own).idx, ng_own.idx);
    assert_eq!(nc.keep_rows(own).ptr, nc_own.ptr);
    let (mut kept, mut dropped) = (0, 0);
    for v in 0..m.n_nodes() {
        if own(v) {
            assert_eq!(nc_own.row(v), nc.row(v), "node {v}");
            assert_eq!(ng_own.row(v), ng.row(v), "node {v}");
            kept += 1;
        } else {
            assert!(nc_own.row(v).is_empty() && ng_own.row(v).is_empty(), "node {v}");
            dropped += 1;
        }
    }
    assert!(kept > 0 && dropped > 0);
    let mut not_first = 0;
    for f in (0..m.n_facets()).filter(|&f| m.facet(f).iter().any(|&v| own(v as usize))) {
        not_first += usize::from(!own(m.facet(f)[0] as usize));
        assert_eq!(m.facet_normal(f, &nc_own), m.facet_normal(f, &nc), "facet {f}");
    }
    assert!(not_first > 0, "some facet's first node is another rank's");
}

#[test]
fn a_cut_mesh_keeps_natural_ids_the_cells_it_was_given_and_their_facets() {
    // a rank's cut: the cells of its own nodes and one more, by natural
    // ids; their nodes and cells read as in the whole mesh, the lists of its
    // own nodes made on the cut are the whole mesh's rows, and the facets it
    // keeps are the whole mesh's with all their nodes kept
    let m = box_mesh([0.0; 3], [1.0; 3], &[3, 2, 2]);
    let nc = m.node_cells();
    let own = |v: usize| m.x(v)[0] > 0.5;
    let mut cells = vec![false; m.n_cells()];
    (0..m.n_nodes()).filter(|&v| own(v)).for_each(|v| nc.row(v).iter().for_each(|&c| cells[c as usize] = true));
    let extra = (0..m.n_cells()).find(|&c| !cells[c]).expect("a cell away from the own nodes");
    cells[extra] = true;
    let cut = m.cut(&cells, &vec![false; m.n_nodes()]);
    assert!(!cut.is_whole() && m.is_whole());
    assert_eq!((cut.n_nodes(), cut.n_cells()), (m.n_nodes(), m.n_cells()), "the whole mesh's counts");
    let ids: Vec<usize> = cut.cell_ids().collect();
    assert_eq!(ids, (0..m.n_cells()).filter(|&c| cells[c]).collect::<Vec<_>>());
    for &c in &ids {
        assert_eq!(cut.cell(c), m.cell(c), "cell {c}");
        cut.cell(c).iter().for_each(|&v| assert_eq!(cut.x(v as usize), m.x(v as usize), "node {v}"));
    }
    let nodes: Vec<usize> = cut.node_ids().collect();
    assert!(nodes.len() < m.n_nodes() && nodes.iter().all(|&v| ids.iter().any(|&c| m.cell(c).contains(&(v as u32)))));
    let nc_cut = cut.node_cells_where(own);
    for v in (0..m.n_nodes()).filter(|&v| own(v)) {
        assert_eq!(nc_cut.row(v), nc.row(v), "node {v}");
    }
    let kept = |f: usize| m.facet(f).iter().all(|v| nodes.contains(&(*v as usize)));
    let facets: Vec<&[u32]> = (0..m.n_facets()).filter(|&f| kept(f)).map(|f| m.facet(f)).collect();
    assert_eq!((0..cut.n_facets()).map(|f| cut.facet(f)).collect::<Vec<_>>(), facets);
    assert!(cut.n_facets() < m.n_facets() && cut.n_facets() > 0);
}

#[test]
#[should_panic(expected = "is not kept on this rank")]
fn a_cut_mesh_refuses_a_cell_it_does_not_keep() {
    let m = box_mesh([0.0; 3], [1.0; 3], &[2, 2, 2]);
    let mut cells = vec![false; m.n_cells()];
    cells[0] = true;
    let _ = m.cut(&cells, &vec![false; m.n_nodes()]).cell(1);
}

#[test]
fn gmsh_plate_with_hole_is_read_with_its_physical_names() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/meshes/plate_hole_2d.msh");
    let m = read_gmsh(&path).unwrap();
    assert_eq!(m.dim, 2);
    for b in ["bottom", "right", "top", "left", "hole"] {
        assert!(m.boundary_names.iter().any(|n| n == b), "{b} missing in {:?}", m.boundary_names);
    }
    let (area, len) = measure(&m);
    let exact = 100.0 - std::f64::consts::PI / 4.0;
    assert!((area - exact).abs() < 2e-3, "area {area} vs {exact}");
    let hole = len[m.boundary_names.iter().position(|n| n == "hole").unwrap()];
    assert!((hole - std::f64::consts::PI / 2.0).abs() < 1e-3);
    let right = len[m.boundary_names.iter().position(|n| n == "right").unwrap()];
    assert!((right - 10.0).abs() < 1e-12);
}

#[test]
fn gmsh_reader_handles_sparse_tags_and_rejects_bad_files() {
    let dir = std::env::temp_dir().join(format!("femfree-gmsh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // two triangles, node tags 10/20/30/40, one physical line
    let good = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n1\n1 7 \"left edge\"\n$EndPhysicalNames\n\
$Entities\n0 1 1 0\n3 0 0 0 0 1 0 1 7 0\n1 0 0 0 1 1 0 0 0\n$EndEntities\n\
$Nodes\n1 4 10 40\n2 1 0 4\n10\n20\n30\n40\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n$EndNodes\n\
$Elements\n2 3 1 3\n1 3 1 1\n1 40 10\n2 1 2 2\n2 10 20 30\n3 10 30 40\n$EndElements\n";
    let p = dir.join("good.msh");
    std::fs::write(&p, good).unwrap();
    let m = read_gmsh(&p).unwrap();
    assert_eq!((m.n_nodes(), m.n_cells(), m.n_facets()), (4, 2, 1));
    assert_eq!(m.boundary_names, vec!["left edge".to_string()]);
    assert_eq!(m.facet(0), &[3, 0]);
    for (name, text, want) in [
        ("v2.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n", "version 2.2 is not supported"),
        ("bin.msh", "$MeshFormat\n4.1 1 8\n$EndMeshFormat\n", "binary"),
        ("junk.msh", "hello\n", "not a Gmsh"),
        ("trunc.msh", "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 2 1 2\n2 1 0 2\n1\n", "line"),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let e = read_gmsh(&p).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains(name), "{name}: {e}");
    }
    let e = read_gmsh(&dir.join("missing.msh")).unwrap_err().to_string();
    assert!(e.contains("cannot read") && e.contains("missing.msh"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gmsh_node_tags_far_apart_or_outside_the_header_range_are_found() {
    let dir = std::env::temp_dir().join(format!("femfree-gmsh-tags-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = |header: &str, tags: [u64; 4]| {
        let [a, b, c, d] = tags;
        format!(
            "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n{header}\n2 1 0 4\n{a}\n{b}\n{c}\n{d}\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n$EndNodes\n\
$Elements\n1 2 1 2\n2 1 2 2\n1 {a} {b} {c}\n2 {a} {c} {d}\n$EndElements\n"
        )
    };
    // a table over the tag range (dense), a map (far apart), and a tag
    // beyond the range the header gives (the table gives way to the map)
    for (name, text) in [
        ("dense.msh", mesh("1 4 1 4", [1, 2, 3, 4])),
        ("sparse.msh", mesh("1 4 7 9000000000", [7, 9000000000, 12, 500000])),
        ("beyond.msh", mesh("1 4 1 4", [1, 2, 3, 40])),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let m = read_gmsh(&p).unwrap();
        assert_eq!((m.n_nodes(), m.n_cells()), (4, 2), "{name}");
        assert_eq!((m.cell(0), m.cell(1)), (&[0, 1, 2][..], &[0, 2, 3][..]), "{name}");
    }
    // the elements name nodes: $Nodes comes first
    let p = dir.join("order.msh");
    std::fs::write(&p, "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Elements\n1 1 1 1\n2 1 2 1\n1 1 2 3\n$EndElements\n").unwrap();
    let e = read_gmsh(&p).unwrap_err().to_string();
    assert!(e.contains("$Elements before $Nodes") && e.contains("order.msh"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gmsh_3d_plate_with_hole_is_read_with_its_physical_names() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/meshes/plate_hole_3d.msh");
    let m = read_gmsh(&path).unwrap();
    assert_eq!(m.dim, 3);
    for b in ["left", "bottom", "right", "top", "back", "front", "hole"] {
        assert!(m.boundary_names.iter().any(|n| n == b), "{b} missing in {:?}", m.boundary_names);
    }
    let (vol, area) = measure(&m);
    let exact = 100.0 - std::f64::consts::PI / 4.0;
    assert!((vol - exact).abs() < 0.02, "volume {vol} vs {exact} (faceted hole)");
    let right = area[m.boundary_names.iter().position(|n| n == "right").unwrap()];
    assert!((right - 10.0).abs() < 1e-9, "right face area {right}");
    let hole = area[m.boundary_names.iter().position(|n| n == "hole").unwrap()];
    assert!((hole - std::f64::consts::PI / 2.0).abs() < 0.02, "hole area {hole}");
}

#[test]
fn gmsh_physical_volumes_name_their_cells() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/meshes/bar_two_materials_3d.msh");
    let m = read_gmsh(&path).unwrap();
    assert_eq!(m.group_names, vec!["steel".to_string(), "aluminium".to_string()]);
    assert_eq!(m.cell_groups.len(), m.n_cells());
    let mut vol = [0.0; 2];
    for c in 0..m.n_cells() {
        let x = m.centroid(c);
        let g = m.group_of(c).expect("every cell is in a volume");
        assert_eq!(g == "steel", x[0] < 1.0, "cell {c} at {x:?} in {g}");
        let mut p = [[0.0; 3]; 4];
        m.cell_coords(c, &mut p);
        let mut g4 = [[0.0; 3]; 4];
        vol[(g == "aluminium") as usize] += femfree::fe::p1_gradients(3, &p, &mut g4).unwrap();
    }
    assert!(vol.iter().all(|v| (v - 0.04).abs() < 1e-12), "each volume is 1 × 0.2 × 0.2: {vol:?}");
    let b = box_mesh([0.0; 3], [1.0; 3], &[2, 2, 2]);
    assert!(b.cell_groups.is_empty() && b.group_of(0).is_none(), "a box mesh has no groups");
}

/// A rank's part of a box, made from the grid alone, is the whole mesh's
/// cut to the same marks: the same cells, nodes, positions and facets in
/// the same order; and the grid's node graph, cells around a node and
/// centroids are the whole mesh's.
#[test]
fn a_box_made_by_parts_is_the_whole_box_cut() {
    use femfree::mesh::BoxGrid;
    for (max, cells) in [([2.0, 1.0, 0.0], vec![5, 3]), ([1.0, 0.7, 1.3], vec![3, 4, 2])] {
        let grid = BoxGrid::new([0.1, -0.2, 0.0], max, &cells);
        let whole = box_mesh([0.1, -0.2, 0.0], max, &cells);
        assert_eq!((grid.n_nodes(), grid.n_cells()), (whole.n_nodes(), whole.n_cells()));
        let nc = whole.node_cells();
        let graph = whole.node_graph(&nc);
        let g = grid.graph();
        assert_eq!((&g.ptr, &g.idx), (&graph.ptr, &graph.idx));
        let mut around = Vec::new();
        for v in 0..whole.n_nodes() {
            grid.cells_around(v, &mut around);
            assert_eq!(around, nc.row(v), "node {v}");
            assert_eq!(grid.x(v), *whole.x(v));
        }
        for c in 0..whole.n_cells() {
            assert_eq!(grid.centroid(c), whole.centroid(c));
        }
        // a part: the cells of the nodes with a low x, and a few more nodes
        let nodes: Vec<bool> = (0..whole.n_nodes()).map(|v| whole.x(v)[0] < 0.5 || v % 7 == 0).collect();
        let mut marks = vec![false; whole.n_cells()];
        for v in (0..whole.n_nodes()).filter(|&v| whole.x(v)[0] < 0.5) {
            nc.row(v).iter().for_each(|&c| marks[c as usize] = true);
        }
        let (a, b) = (grid.part(&marks, &nodes), whole.cut(&marks, &nodes));
        assert!(a.n_kept_cells() > 0 && a.n_kept_cells() < whole.n_cells());
        assert_eq!(a.cell_ids().collect::<Vec<_>>(), b.cell_ids().collect::<Vec<_>>());
        assert_eq!(a.node_ids().collect::<Vec<_>>(), b.node_ids().collect::<Vec<_>>());
        for c in b.cell_ids() {
            assert_eq!(a.cell(c), b.cell(c));
        }
        for v in b.node_ids() {
            assert_eq!(a.x(v), b.x(v));
        }
        assert_eq!((&a.facets, &a.facet_tags, &a.boundary_names), (&b.facets, &b.facet_tags, &b.boundary_names));
        assert_eq!((a.n_nodes(), a.n_cells()), (whole.n_nodes(), whole.n_cells()));
    }
}
