//! Scene files: every shipped scene validates, and bad input gives an error
//! that names the key and says why (no MPI, no PETSc).
use femfree::scene::{self, Data, MeshSpec, PartitionStrategy, Preset, Transfer};
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs")
}

#[test]
fn every_shipped_scene_validates() {
    let mut n = 0;
    for e in std::fs::read_dir(configs()).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            scene::load(&p, &[]).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    // exact: every scene that configs/README.md lists, and no other
    let readme = std::fs::read_to_string(configs().join("README.md")).unwrap();
    let mut listed: Vec<&str> = readme.split('`').filter(|t| t.ends_with(".toml") && !t.contains('/')).collect();
    listed.sort();
    listed.dedup();
    assert_eq!(n, listed.len(), "scenes in configs/ against those its README lists: {listed:?}");
}

// Requirement (issue 13): random values of every key (wrong types, out of
// range, non-finite, huge) never make the reader panic: each document gives
// one error naming a key or a valid scene.
mod random_documents {
    use super::*;
    use proptest::prelude::*;

    const KEYS: &[&str] = &[
        "name",
        "mesh.kind",
        "mesh.cells",
        "mesh.min",
        "mesh.max",
        "mesh.file",
        "material.E",
        "material.nu",
        "material.plane",
        "exact.kind",
        "exact.gradient",
        "exact.offset",
        "exact.amplitude",
        "exact.wavenumber",
        "exact.phase",
        "exact.tip",
        "exact.k1",
        "exact.k2",
        "exact.remote",
        "exact.half_length",
        "exact.angle",
        "dirichlet.0.boundary",
        "dirichlet.0.value",
        "dirichlet.0.components",
        "neumann.0.traction",
        "body_force",
        "solver.preset",
        "solver.rtol",
        "solver.max_it",
        "solver.augment",
        "solver.matrix",
        "solver.petsc",
        "output.dir",
        "probes",
        "meshfree.min",
        "meshfree.max",
        "meshfree.spacing",
        "meshfree.dilatation",
        "meshfree.particles",
        "meshfree.jitter",
        "meshfree.weight",
        "meshfree.basis",
        "meshfree.cells",
        "meshfree.gauss",
        "meshfree.margin",
        "meshfree.nitsche",
        "meshfree.min_rcond",
        "meshfree.E",
        "meshfree.grading",
        "meshfree.cluster",
        "coupling.layers",
        "coupling.weights",
        "coupling.partition",
        "coupling.transfer",
        "crack.0.points",
        "crack.0.criterion",
        "no.such.key",
    ];

    fn value() -> impl Strategy<Value = String> {
        prop_oneof![
            Just("nan".to_string()),
            Just("inf".to_string()),
            Just("-inf".to_string()),
            Just("1e308".to_string()),
            Just("-1".to_string()),
            Just("0".to_string()),
            Just("9223372036854775807".to_string()),
            Just("true".to_string()),
            Just("\"\"".to_string()),
            Just("\"bogus\"".to_string()),
            Just("[]".to_string()),
            Just("[nan, 1.0]".to_string()),
            Just("[1e300, 1e300, 1e300]".to_string()),
            Just("[100000, 100000, 100000]".to_string()),
            Just("{ a = 1 }".to_string()),
            Just("[[0.0, 0.5], [0.5, 0.5]]".to_string()),
            Just("[\"1/x\", \"y^2\", 0]".to_string()),
            Just("[\"x + q\", \"2y\"]".to_string()),
            any::<f64>().prop_map(|x| format!("{x:e}")),
            any::<i64>().prop_map(|x| x.to_string()),
            proptest::collection::vec(any::<i32>(), 0..4).prop_map(|v| format!("{v:?}")),
            "[a-z]{0,8}".prop_map(|t| format!("\"{t}\"")),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]
        #[test]
        fn the_reader_never_panics(base in 0usize..4, sets in proptest::collection::vec((0..KEYS.len(), value()), 1..4)) {
            let file = ["fe_cube.toml", "mf_plate_2d.toml", "coupled_mms_2d.toml", "crack_edge_tension_2d.toml"][base];
            let text = std::fs::read_to_string(configs().join(file)).unwrap();
            let overrides: Vec<String> = sets.iter().map(|(k, v)| format!("{}={v}", KEYS[*k])).collect();
            match scene::load_text(&configs().join(file), &text, &overrides) {
                Ok(s) => {
                    // a valid scene's numbers are finite
                    prop_assert!(s.material.young.is_finite() && s.material.poisson.is_finite());
                    prop_assert!(s.solver.rtol.is_finite());
                    if let Some(m) = &s.meshfree {
                        prop_assert!(m.spacing.is_finite() && m.dilatation.is_finite() && m.nitsche.is_finite());
                    }
                }
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(!msg.is_empty() && !msg.contains('\n'), "one line: {msg}");
                }
            }
        }
    }
}

#[test]
fn overrides_reach_any_key() {
    let s = scene::load(
        &configs().join("fe_cube.toml"),
        &["mesh.cells=[4,5,6]".into(), "solver.preset=direct".into(), "material.nu=0.2".into(), "dirichlet.0.value=[0,0,0]".into()],
    )
    .unwrap();
    match s.mesh {
        Some(MeshSpec::Box { cells, .. }) => assert_eq!(cells, vec![4, 5, 6]),
        _ => panic!("box expected"),
    }
    assert_eq!(s.solver.preset, Preset::Direct);
    assert_eq!(s.material.poisson, 0.2);
    assert_eq!(s.dirichlet[0].value, Data::Constant([0.0; 3]));
}

// Requirement (issue 11, item 2): a 3D all-meshfree scene that names no
// preset gets "aux" (no factorisation), a 2D one CG + AMG as before; "aux"
// names an all-meshfree scene's route, and a scene with a mesh is told so.
#[test]
fn a_3d_all_meshfree_scene_gets_the_auxiliary_space_on_its_background_cells() {
    let load = |name: &str, o: &[&str]| scene::load(&configs().join(name), &o.iter().map(|s| s.to_string()).collect::<Vec<_>>());
    let s = load("mf_cube_3d.toml", &["!solver"]).unwrap();
    assert_eq!(s.solver.preset, Preset::Aux);
    assert!(s.solver.chosen.is_some_and(|w| w.contains("3D all-meshfree") && w.contains("background cells")), "{:?}", s.solver.chosen);
    // a named preset wins
    assert_eq!(load("mf_cube_3d.toml", &[]).unwrap().solver.preset, Preset::Direct);
    let s = load("mf_plate_2d.toml", &["!solver"]).unwrap();
    assert_eq!((s.solver.preset, s.solver.chosen), (Preset::Amg, None));
    // a graded cloud and coarser background cells are not measured: AMG
    for set in ["meshfree.particles=\"clustered\"", "meshfree.cells=[4,4,4]"] {
        assert_eq!(load("mf_cube_3d.toml", &["!solver", set]).unwrap().solver.preset, Preset::Amg, "{set}");
    }
    assert_eq!(load("mf_plate_2d.toml", &["solver.preset=\"aux\""]).unwrap().solver.preset, Preset::Aux);
    for name in ["fe_cube.toml", "coupled_mms_3d.toml"] {
        let e = load(name, &["solver.preset=\"aux\""]).unwrap_err().to_string();
        assert!(e.contains("solver.preset") && e.contains("all-meshfree") && e.contains("[mesh]"), "{name}: {e}");
    }
}

// Requirement (issue 11): a coupled scene that names no preset gets the
// elimination in 2D and 3D where AMG sees the supports (a lattice no finer
// than 0.9 of a cell, dilatation ≤ 1.8, no crack); else MUMPS in 2D up to
// 75 000 particles, where it is measured fastest, and "schur_patch" above
// on a lattice cloud; in 3D the factorisation-free
// "schur_aux" only where AMG is measured to work, "schur_patch" where the
// particles are finer than the FE cells, the supports are wide or a crack
// cuts them (springs or not: the auxiliary space holds them); a named
// preset wins, and "schur_amg" and "schur_aux" need a coupled scene.
#[test]
fn a_coupled_scene_gets_the_amg_schur_route_only_where_amg_works() {
    let load = |name: &str, o: &[&str]| scene::load(&configs().join(name), &o.iter().map(|s| s.to_string()).collect::<Vec<_>>());
    // the constraint eliminated, with the dual multipliers where the scene
    // names no transfer; "schur_aux" where it names the projection
    let s = load("coupled_mms_3d.toml", &[]).unwrap();
    assert_eq!((s.solver.preset, s.solver.augment), (Preset::Eliminate, 10.0));
    assert!(s.solver.chosen.is_some_and(|w| w.contains("lattice") && w.contains("eliminated")));
    assert_eq!(s.coupling.map(|c| (c.transfer, c.partition)), Some((Transfer::Dual, PartitionStrategy::Joint)));
    let p = load("coupled_mms_3d.toml", &["coupling.transfer=\"projection\""]).unwrap();
    assert_eq!((p.solver.preset, p.coupling.map(|c| c.transfer)), (Preset::SchurAux, Some(Transfer::Projection)));
    assert!(p.solver.chosen.is_some_and(|w| w.contains("projection")), "{:?}", p.solver.chosen);
    let i = load("coupled_mms_3d.toml", &["coupling.transfer=\"interpolation\""]).unwrap();
    assert_eq!((i.solver.preset, i.coupling.map(|c| c.transfer)), (Preset::Eliminate, Some(Transfer::Interpolation)));
    // the transfer does not follow a named solver (a "direct" oracle solves
    // the same problem); "eliminate" needs M diagonal
    for preset in ["schur_aux", "direct"] {
        let n = load("coupled_mms_3d.toml", &[&format!("solver.preset=\"{preset}\"")]).unwrap();
        assert_eq!(n.coupling.map(|c| c.transfer), Some(Transfer::Dual), "{preset}");
    }
    // where femfree's route is not the elimination, the projection
    let w = load("coupled_mms_3d.toml", &["meshfree.dilatation=2.2"]).unwrap();
    assert_eq!(w.coupling.map(|c| c.transfer), Some(Transfer::Projection));
    let e = load("coupled_mms_3d.toml", &["solver.preset=\"eliminate\"", "coupling.transfer=\"projection\""]).unwrap_err().to_string();
    assert!(e.contains("solver.preset") && e.contains("M diagonal") && e.contains("coupling.transfer = \"dual\""), "{e}");
    let e = load("fe_cube.toml", &["solver.preset=\"eliminate\""]).unwrap_err().to_string();
    assert!(e.contains("no [coupling]"), "{e}");
    // particles finer than 0.9 of a cell (2/3, and 0.55) get the block smoother
    for spacing in ["meshfree.spacing=0.08333333333333333", "meshfree.spacing=0.06875"] {
        let s = load("coupled_mms_3d.toml", &[spacing]).unwrap();
        assert_eq!((s.solver.preset, s.solver.augment), (Preset::SchurPatch, 10.0), "{spacing}");
        assert!(s.solver.chosen.is_some_and(|w| w.contains("block smoother")), "{spacing}: {:?}", s.solver.chosen);
    }
    let sprung = load("coupled_mms_3d.toml", &["!dirichlet", "spring=[{boundary=\"xmin\", stiffness=50.0}]"]).unwrap();
    assert_eq!((sprung.solver.preset, sprung.solver.augment), (Preset::Eliminate, 10.0));
    // wide supports and cracks: the block smoother (with wide supports its
    // patches cover the core too, aux.rs), springs or not
    let wide = load("coupled_mms_3d.toml", &["meshfree.dilatation=2.2"]).unwrap();
    assert_eq!(wide.solver.preset, Preset::SchurPatch);
    assert!(wide.solver.chosen.is_some_and(|w| w.contains("dilatation") && w.contains("core")), "{:?}", wide.solver.chosen);
    for (set, why) in [(&["!solver"][..], "dilatation"), (&["!solver", "meshfree.dilatation=1.8"][..], "crack")] {
        let s = load("crack_block_3d.toml", set).unwrap();
        assert_eq!((s.solver.preset, s.solver.augment), (Preset::SchurPatch, 10.0), "{set:?}");
        assert!(s.solver.chosen.is_some_and(|w| w.contains(why)), "{set:?}: {:?}", s.solver.chosen);
    }
    let sprung = load("crack_block_3d.toml", &["!solver", "!dirichlet", "spring=[{boundary=\"zmin\", stiffness=50.0}]"]).unwrap();
    assert_eq!(sprung.solver.preset, Preset::SchurPatch);
    // its glue kept on one rank: the joint partition, unless one is named
    assert_eq!(s.coupling.map(|c| c.partition), Some(PartitionStrategy::Joint));
    let s = load("coupled_mms_3d.toml", &["coupling.partition=\"separate\""]).unwrap();
    assert_eq!(s.coupling.map(|c| c.partition), Some(PartitionStrategy::Separate));
    // the dual multipliers with the elimination femfree chose, and the
    // transfer the scene names
    assert_eq!(s.coupling.map(|c| c.transfer), Some(Transfer::Dual));
    let s = load("coupled_mms_3d.toml", &["coupling.transfer=\"interpolation\""]).unwrap();
    assert_eq!(s.coupling.map(|c| c.transfer), Some(Transfer::Interpolation));
    let s = load("coupled_mms_3d.toml", &["coupling.transfer=\"dual\""]).unwrap();
    assert_eq!(s.coupling.map(|c| c.transfer), Some(Transfer::Dual));
    let e = load("coupled_mms_3d.toml", &["coupling.transfer=\"nodal\""]).unwrap_err().to_string();
    assert!(e.contains("coupling.transfer") && e.contains("\"nodal\"") && e.contains("\"interpolation\""), "{e}");
    // a meshfree.E within 100 times E (1000): the auxiliary space takes it;
    for set in ["meshfree.E=10.0", "meshfree.E=100000.0"] {
        assert_eq!(load("coupled_mms_3d.toml", &[set]).unwrap().solver.preset, Preset::Eliminate, "{set}");
    }
    // a zone within 100 times E takes the route of the scene without it
    // (γ and the Schur preconditioner follow E across Ξ); one farther apart
    // keeps MUMPS
    let zoned = load("crack_block_3d.toml", &["!solver", "material.zone=[{min=[0.0,0.0,0.0], max=[0.5,1.0,1.0], E=100.0}]"]).unwrap();
    assert_eq!(zoned.solver.preset, Preset::SchurPatch);
    let far = load("crack_block_3d.toml", &["!solver", "material.zone=[{min=[0.0,0.0,0.0], max=[0.5,1.0,1.0], E=1.0}]"]).unwrap();
    assert_eq!(far.solver.preset, Preset::Schur);
    assert!(far.solver.chosen.is_some_and(|w| w.contains("zone") && w.contains("100 times")), "{:?}", far.solver.chosen);
    // two zones each within 100 times E (50 times) but 2 500 times apart
    // from each other
    let two = "material.zone=[{min=[0.0,0.0,0.0], max=[0.5,1.0,1.0], E=20.0}, {min=[0.5,0.0,0.0], max=[1.0,1.0,1.0], E=50000.0}]";
    assert_eq!(load("crack_block_3d.toml", &["!solver", two]).unwrap().solver.preset, Preset::Schur);
    for (set, why) in [
        ("meshfree.particles=\"clustered\"", "not a lattice"),
        ("meshfree.E=1.0", "100 times apart"),
        ("meshfree.E=1000000.0", "100 times apart"),
        // 8³ cells of 1/8: particles 1/16 apart, half a cell
        ("meshfree.spacing=0.0625", "finer"),
    ] {
        let s = load("coupled_mms_3d.toml", &[set]).unwrap();
        assert_eq!((s.solver.preset, s.solver.augment), (Preset::Schur, 100.0), "{set}");
        assert!(s.solver.chosen.is_some_and(|w| w.contains(why)), "{set}: {:?}", s.solver.chosen);
        assert_eq!(s.coupling.map(|c| c.partition), Some(PartitionStrategy::Separate), "{set}");
    }
    // on a Gmsh mesh, the cells where the patch lies (the shaft's box:
    // 0.151, so 0.075 is finer than 0.52 of a cell, 0.1 than 0.9, and 0.14
    // is not)
    let shaft = |spacing: &str| {
        let set = ["!crack", "!solver", "meshfree.dilatation=1.6", spacing];
        load("crack_shaft_shoulder_3d.toml", &set).unwrap().solver
    };
    let s = shaft("meshfree.spacing=0.075");
    assert_eq!((s.preset, s.augment), (Preset::Schur, 100.0));
    assert!(s.chosen.is_some_and(|w| w.contains("finer")), "{:?}", s.chosen);
    assert_eq!(shaft("meshfree.spacing=0.1").preset, Preset::SchurPatch);
    assert_eq!(shaft("meshfree.spacing=0.14").preset, Preset::Eliminate);
    // in 2D one factorisation of the whole saddle point, cracks or not, up
    // to 75 000 particles (K = 24 of the 2D series: 74 305)
    let k24 = ["!solver", "mesh.cells=[384,192]", "meshfree.spacing=0.0026041666666666665"];
    for (name, set) in [("crack_edge_tension_2d.toml", &[][..]), ("coupled_mms_2d.toml", &["!solver"][..]), ("coupled_mms_2d.toml", &k24)] {
        let s = load(name, set).unwrap();
        assert_eq!(s.solver.preset, Preset::Direct, "{name}");
        assert!(s.solver.chosen.is_some_and(|w| w.contains("2D")), "{name}: {:?}", s.solver.chosen);
    }
    // above, the block smoother on a lattice (or jittered) cloud, with the
    // joint partition, zones within 100 times E too; a graded cloud, zones
    // and a meshfree.E far apart keep the factorisation
    let k32 = ["!solver", "mesh.cells=[512,256]", "meshfree.spacing=0.001953125"];
    for extra in [&[][..], &["meshfree.particles=\"jittered\"", "meshfree.jitter=0.3"]] {
        let set: Vec<&str> = k32.iter().chain(extra).copied().collect();
        let s = load("coupled_mms_2d.toml", &set).unwrap();
        assert_eq!((s.solver.preset, s.solver.augment), (Preset::SchurPatch, 10.0), "{extra:?}");
        assert!(s.solver.chosen.is_some_and(|w| w.contains("2D") && w.contains("75 000")), "{:?}", s.solver.chosen);
        assert_eq!(s.coupling.map(|c| c.partition), Some(PartitionStrategy::Joint));
    }
    // (one material in an exact field: the plate hung from xmin instead)
    let hung = ["!exact", "!neumann", "body_force=[0.0,-1.0]", "dirichlet=[{boundary=\"xmin\",value=[0.0,0.0]}]"];
    let k32_hung: Vec<&str> = k32.iter().chain(&hung).copied().collect();
    for (extra, why) in [
        (&["meshfree.particles=\"clustered\""][..], "not a lattice"),
        (&["material.zone=[{min=[0.0,0.0],max=[0.7,1.0],E=1.0}]"][..], "zones"),
        // (each within 100 times E = 1000, 2 500 times apart from each other)
        (&["material.zone=[{min=[0.0,0.0],max=[0.7,1.0],E=20.0}, {min=[1.3,0.0],max=[2.0,1.0],E=50000.0}]"][..], "zones"),
        (&["meshfree.E=1e6"][..], "100 times"),
    ] {
        let set: Vec<&str> = k32_hung.iter().chain(extra).copied().collect();
        let s = load("coupled_mms_2d.toml", &set).unwrap();
        assert_eq!(s.solver.preset, Preset::Direct, "{extra:?}");
        assert!(s.solver.chosen.is_some_and(|w| w.contains("2D") && w.contains(why)), "{extra:?}: {:?}", s.solver.chosen);
    }
    let zoned: Vec<&str> = k32_hung.iter().chain(&["material.zone=[{min=[0.0,0.0],max=[0.7,1.0],E=100.0}]"]).copied().collect();
    let s = load("coupled_mms_2d.toml", &zoned).unwrap();
    assert_eq!(s.solver.preset, Preset::SchurPatch);
    assert!(s.solver.chosen.is_some_and(|w| w.contains("2D") && w.contains("75 000")), "{:?}", s.solver.chosen);
    assert_eq!(s.coupling.map(|c| c.partition), Some(PartitionStrategy::Joint));
    // in 2D too, the constraint eliminated where AMG sees the supports
    // (particles no finer than 0.9 of a cell, dilatation at most 1.8), at
    // any size (above 75 000 particles too), with the dual multipliers unless a transfer is named; zones
    // and a meshfree.E within 100 times E take it too
    let coarse = ["!solver", "meshfree.spacing=0.125", "meshfree.dilatation=1.6"];
    let with = |extra: &[&str]| -> Vec<String> { coarse.iter().chain(extra).map(|s| s.to_string()).collect() };
    for extra in [
        &[][..],
        &["mesh.cells=[512,256]", "meshfree.spacing=0.00390625"],
        // 131 841 particles, above DIRECT_2D_PARTICLES
        &["mesh.cells=[1024,512]", "meshfree.spacing=0.001953125"],
        &["meshfree.particles=\"jittered\"", "meshfree.jitter=0.3"],
        &["meshfree.dilatation=1.8"],
        // 0.9 of a cell of 1/8
        &["meshfree.spacing=0.1125"],
        &["meshfree.E=50000.0"],
    ] {
        let set = with(extra);
        let s = scene::load(&configs().join("coupled_mms_2d.toml"), &set).unwrap();
        assert_eq!((s.solver.preset, s.solver.augment), (Preset::Eliminate, 10.0), "{extra:?}");
        assert!(s.solver.chosen.is_some_and(|w| w.contains("2D") && w.contains("eliminated")), "{extra:?}: {:?}", s.solver.chosen);
        assert_eq!(s.coupling.map(|c| (c.transfer, c.partition)), Some((Transfer::Dual, PartitionStrategy::Joint)), "{extra:?}");
    }
    let zoned: Vec<&str> = coarse.iter().chain(&hung).chain(&["material.zone=[{min=[0.0,0.0],max=[0.7,1.0],E=100.0}]"]).copied().collect();
    assert_eq!(load("coupled_mms_2d.toml", &zoned).unwrap().solver.preset, Preset::Eliminate);
    // where Ξ's FE nodes are held: the route without the elimination, by
    // the particles' count, and "schur_aux" in 3D
    let fallback = |extra: &[&str]| {
        let s = scene::load(&configs().join("coupled_mms_2d.toml"), &with(extra)).unwrap();
        scene::held_overlap_route(2, s.meshfree.as_ref().unwrap())
    };
    assert_eq!(fallback(&[]), (Preset::Direct, scene::HELD_OVERLAP_2D));
    assert_eq!(fallback(&["mesh.cells=[1024,512]", "meshfree.spacing=0.001953125"]), (Preset::SchurPatch, scene::HELD_OVERLAP_2D));
    let s = load("coupled_mms_3d.toml", &[]).unwrap();
    assert_eq!(scene::held_overlap_route(3, s.meshfree.as_ref().unwrap()), (Preset::SchurAux, scene::HELD_OVERLAP));
    let i = scene::load(&configs().join("coupled_mms_2d.toml"), &with(&["coupling.transfer=\"interpolation\""])).unwrap();
    assert_eq!((i.solver.preset, i.coupling.map(|c| c.transfer)), (Preset::Eliminate, Some(Transfer::Interpolation)));
    // outside the class, the routes as before: the projection named, wider
    // supports, finer particles, a crack, zones far apart
    for extra in [&["coupling.transfer=\"projection\""][..], &["meshfree.dilatation=1.9"], &["meshfree.spacing=0.1"], &["meshfree.E=1e6"]] {
        let s = scene::load(&configs().join("coupled_mms_2d.toml"), &with(extra)).unwrap();
        assert_eq!(s.solver.preset, Preset::Direct, "{extra:?}");
        assert_ne!(s.coupling.map(|c| c.transfer), Some(Transfer::Dual), "{extra:?}");
    }
    let far: Vec<&str> = coarse.iter().chain(&hung).chain(&["material.zone=[{min=[0.0,0.0],max=[0.7,1.0],E=1.0}]"]).copied().collect();
    assert_eq!(load("coupled_mms_2d.toml", &far).unwrap().solver.preset, Preset::Direct);
    let cracked = load("crack_plate_2d.toml", &["!solver", "meshfree.dilatation=1.6", "meshfree.spacing=0.1"]).unwrap();
    assert_eq!(cracked.solver.preset, Preset::Direct);
    let s = load("crack_plate_2d.toml", &["solver.preset=\"schur_amg\""]).unwrap();
    assert_eq!((s.solver.preset, s.solver.chosen), (Preset::SchurAmg, None));
    let s = load("coupled_mms_3d.toml", &["solver.preset=\"schur\"", "solver.augment=5"]).unwrap();
    assert_eq!((s.solver.preset, s.solver.augment, s.solver.chosen), (Preset::Schur, 5.0, None));
    for p in ["schur_amg", "schur_aux", "schur_patch"] {
        let e = load("fe_cube.toml", &[&format!("solver.preset=\"{p}\"")]).unwrap_err().to_string();
        assert!(e.contains("solver.preset") && e.contains(&format!("\"{p}\"")) && e.contains("no [coupling]"), "{e}");
    }
}

fn err_of(text: &str, overrides: &[&str]) -> String {
    let dir = std::env::temp_dir().join(format!("femfree-scene-{}-{}", std::process::id(), text.len()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bad.toml");
    std::fs::write(&p, text).unwrap();
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let e = scene::load(&p, &o).expect_err("must fail").to_string();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(!e.contains('\n'), "one line: {e}");
    e
}

const BASE: &str =
    "[mesh]\nkind = \"box\"\ncells = [2, 2, 2]\n[material]\nE = 1.0\nnu = 0.3\n[[dirichlet]]\nboundary = \"xmin\"\nvalue = [0, 0, 0]\n";

#[test]
fn bad_input_names_key_value_and_reason() {
    let cases: &[(&str, &[&str], &[&str])] = &[
        (&format!("{BASE}colour = 3\n"), &[], &["line 10", "`colour = 3`", "unknown field `colour`"]),
        (&BASE.replace("E = 1.0", "E = \"stiff\""), &[], &["line 5", "`E = \"stiff\"`", "invalid type"]),
        (&BASE.replace("nu = 0.3", "nu = 0.5"), &[], &["material.nu", "0.5", "(-1, 0.5)"]),
        (&BASE.replace("E = 1.0", "E = -2.0"), &[], &["material.E", "-2", "positive"]),
        (&BASE.replace("cells = [2, 2, 2]", "cells = [2, 0, 2]"), &[], &["mesh.cells", "at least 1"]),
        (&BASE.replace("\"box\"", "\"sphere\""), &[], &["mesh.kind", "\"box\" or \"gmsh\""]),
        (&BASE.replace("[0, 0, 0]", "\"exact\""), &[], &["dirichlet[0].value", "no [exact]"]),
        (&BASE.replace("[0, 0, 0]", "[0, 0]"), &[], &["dirichlet[0].value", "3 numbers"]),
        (BASE, &["solver.preset=fast"], &["solver.preset", "\"fast\""]),
        (BASE, &["mesh.cellz=3"], &["--set mesh.cellz=3", "unknown field `cellz`"]),
        (BASE, &["novalue"], &["--set novalue", "key=value"]),
        (BASE, &["solver.rtol=2"], &["solver.rtol", "(0, 1)"]),
        (&format!("{BASE}[output]\ndir = 3\n"), &[], &["line 11", "`dir = 3`", "invalid type"]),
    ];
    for (text, ov, wants) in cases {
        let e = err_of(text, ov);
        for w in *wants {
            assert!(e.contains(w), "error `{e}` should contain `{w}`");
        }
    }
    let e = scene::load(Path::new("/nonexistent/scene.toml"), &[]).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/scene.toml") && e.contains("cannot read"), "{e}");
}

#[test]
fn a_clustered_cloud_checks_its_keys() {
    let p = configs().join("coupled_patch_2d.toml");
    let load = |o: &[&str]| scene::load(&p, &o.iter().map(|s| s.to_string()).collect::<Vec<_>>()).map(|_| ());
    assert!(load(&["meshfree.particles=\"clustered\""]).is_ok());
    let cases: &[(&[&str], &[&str])] = &[
        (&["meshfree.particles=\"clustered\"", "meshfree.grading=30"], &["meshfree.grading", "30", "[1, 20]"]),
        (&["meshfree.particles=\"clustered\"", "meshfree.cluster=[0.0,0.5]"], &["meshfree.cluster", "inside the meshfree region"]),
        (&["meshfree.particles=\"clustered\"", "meshfree.cluster=[1.5]"], &["meshfree.cluster", "2 numbers"]),
        (&["meshfree.particles=\"graded\""], &["meshfree.particles", "\"clustered\""]),
    ];
    for (ov, wants) in cases {
        let e = load(ov).expect_err("must fail").to_string();
        for w in *wants {
            assert!(e.contains(w), "error `{e}` should contain `{w}`");
        }
    }
}

// Requirement (issue 12, bad input): a disc crack's keys, and K_III, each
// refused naming the key: a disc with points too, one missing its radius, a
// zero normal, a disc in 2D, a disc that leaves the region inside the body,
// and k3 in a 2D field.
#[test]
fn a_disc_crack_and_k3_check_their_keys() {
    let penny = configs().join("crack_penny_3d.toml");
    let load = |p: &Path, o: &[&str]| scene::load(p, &o.iter().map(|s| s.to_string()).collect::<Vec<_>>()).map(|_| ());
    assert!(load(&penny, &[]).is_ok());
    let cases: &[(&[&str], &[&str])] = &[
        (&["crack.0.points=[[0.1,0.1,0.0],[0.2,0.1,0.0],[0.2,0.2,0.0]]"], &["crack[0].points", "either points", "or a disc"]),
        (&["crack.0={center = [0.0, 0.0, 0.0], normal = [0.0, 0.0, 1.0]}"], &["crack[0].radius", "missing", "center, normal and radius"]),
        (&["crack.0.normal=[0.0,0.0,0.0]"], &["crack[0].normal", "must not be zero"]),
        (&["crack.0.radius=-0.1"], &["crack[0].radius", "positive length"]),
        (&["crack.0.center=[0.2,0.2,0.0]"], &["crack[0].center", "outside the meshfree region"]),
    ];
    for (ov, wants) in cases {
        let e = load(&penny, ov).expect_err("must fail").to_string();
        for w in *wants {
            assert!(e.contains(w), "error `{e}` should contain `{w}`");
        }
    }
    let plate = configs().join("crack_mode_i_2d.toml");
    let e = load(&plate, &["crack.0={center = [0.0, 0.0], normal = [0.0, 1.0], radius = 0.1}"]).expect_err("2D disc").to_string();
    assert!(e.contains("crack[0].center") && e.contains("a disc crack is 3D"), "{e}");
    let e = load(&plate, &["exact.kind=\"williams\"", "exact.k3=0.5"]).expect_err("2D k3").to_string();
    assert!(e.contains("exact.k3") && e.contains("3D front"), "{e}");
}

// Requirement (issue 11, item 4): the guard's model of a factorisation-free
// coupled run counts the band's multipliers (exactly, for a box on the node
// planes: coupled_mms_3d at K = 4 has 4 570) and a meshfree dof's cost
// grows with its support; before the build the large scene is predicted
// at 1.63 GiB per rank on 2 ranks, where 1.46 GiB was measured (README
// "Large coupled runs", thirteenth and twenty-ninth parts).
#[test]
fn the_memory_model_sees_the_band_and_the_support() {
    let load = |name: &str, o: &[&str]| scene::load(&configs().join(name), &o.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
    let k4 = ["mesh.cells=[32,32,32]", "meshfree.spacing=0.03125", "coupling.layers=4"];
    let s = femfree::memory::size(&load("coupled_mms_3d.toml", &k4));
    assert_eq!(s.band_nodes, 4570.0);
    let wide = femfree::memory::size(&load("coupled_mms_3d.toml", &[&k4[..], &["meshfree.dilatation=1.8"]].concat()));
    let band =
        femfree::memory::size(&load("coupled_mms_3d.toml", &[&k4[..1], &["meshfree.spacing=0.03125", "coupling.layers=2"]].concat()));
    assert!(wide.per_rank(2) > s.per_rank(2) && band.per_rank(2) < s.per_rank(2), "{wide:?} {s:?} {band:?}");
    let large = femfree::memory::size(&load("coupled_large_3d.toml", &[])).per_rank(2) / 1024f64.powi(3);
    println!("coupled_large_3d before the build: {large:.3} GiB per rank on 2 ranks");
    assert!((1.6..1.9).contains(&large), "{large} GiB");
}

// Requirement (issue 11, item 4): the guard's model of the 2D elimination
// is within 30 % of the peaks measured on 2 ranks, before the build too
// (where the meshfree core's FE nodes are still counted): coupled_mms_2d
// at δ = h, dilatation 1.6, k = 48 (477 MiB per rank) and, with the box a
// sixteenth of the plate, k = 64 (544 MiB); the factorisation-free model
// fitted in 3D gave 1.66 and 1.89 of them on the built counts (README
// "Large coupled runs, twenty-ninth part").
#[test]
fn the_memory_model_of_the_2d_elimination_is_within_30_percent_above_or_10_below() {
    let mib = 1024f64.powi(2);
    for (k, lo, hi, peak) in [(48usize, [0.5, 0.25], [1.5, 0.75], 477.0), (64, [0.75, 0.375], [1.25, 0.625], 544.0)] {
        let o = [
            format!("mesh.cells=[{},{}]", 16 * k, 8 * k),
            format!("meshfree.spacing={}", 0.125 / k as f64),
            "meshfree.dilatation=1.6".into(),
            "!solver".into(),
            format!("meshfree.min=[{},{}]", lo[0], lo[1]),
            format!("meshfree.max=[{},{}]", hi[0], hi[1]),
        ];
        let s = scene::load(&configs().join("coupled_mms_2d.toml"), &o).unwrap();
        assert_eq!(s.solver.preset, scene::Preset::Eliminate, "k = {k}");
        let model = femfree::memory::size(&s).per_rank(2) / mib;
        println!("k = {k}: {model:.0} MiB per rank modelled, {peak} measured");
        assert!((0.9..1.3).contains(&(model / peak)), "k = {k}: {model:.0} MiB against {peak} MiB measured");
    }
}
