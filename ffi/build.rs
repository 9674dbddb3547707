//! Generates the PETSc bindings into OUT_DIR and refuses a PETSc it cannot serve.
//!
//! The PETSc is found with pkg-config (`PETSc.pc`, Debian's `petsc-dev`). Its
//! `petscconf.h` and `petscversion.h` are read before bindgen runs, so an
//! unsupported build fails with a sentence instead of a link or type error.
use std::env;
use std::fs;
use std::path::{Path, PathBuf};

const WANT_MAJOR: u32 = 3;
const WANT_MINOR: u32 = 18;
const INSTALL_HINT: &str = "install Debian's PETSc with `apt-get install petsc-dev` \
     (PETSc 3.18, real double scalars, 32-bit indices, with hypre, MUMPS and HDF5), \
     or point PKG_CONFIG_PATH at such a build";

fn fail(msg: &str) -> ! {
    eprintln!("\nfemfree-ffi: {msg}\n");
    panic!("femfree-ffi: {msg}");
}

fn find_header(dirs: &[PathBuf], name: &str) -> PathBuf {
    dirs.iter()
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .unwrap_or_else(|| fail(&format!("{name} not found in the PETSc include path; {INSTALL_HINT}")))
}

fn defined(text: &str, macro_name: &str) -> bool {
    text.lines().any(|l| {
        let mut it = l.split_whitespace();
        it.next() == Some("#define") && it.next() == Some(macro_name)
    })
}

fn define_value(text: &str, macro_name: &str) -> Option<u32> {
    text.lines().find_map(|l| {
        let mut it = l.split_whitespace();
        if it.next() == Some("#define") && it.next() == Some(macro_name) {
            it.next()?.parse().ok()
        } else {
            None
        }
    })
}

fn check_configuration(petscconf: &Path, petscversion: &Path) {
    let conf = fs::read_to_string(petscconf).unwrap_or_else(|e| fail(&format!("cannot read {}: {e}", petscconf.display())));
    let ver = fs::read_to_string(petscversion).unwrap_or_else(|e| fail(&format!("cannot read {}: {e}", petscversion.display())));
    let major = define_value(&ver, "PETSC_VERSION_MAJOR").unwrap_or(0);
    let minor = define_value(&ver, "PETSC_VERSION_MINOR").unwrap_or(0);
    if (major, minor) != (WANT_MAJOR, WANT_MINOR) {
        fail(&format!(
            "found PETSc {major}.{minor}, but femfree's bindings are written for PETSc {WANT_MAJOR}.{WANT_MINOR}; {INSTALL_HINT}"
        ));
    }
    if defined(&conf, "PETSC_USE_COMPLEX") {
        fail(&format!("this PETSc uses complex scalars; femfree needs real scalars; {INSTALL_HINT}"));
    }
    if !defined(&conf, "PETSC_USE_REAL_DOUBLE") {
        fail(&format!("this PETSc does not use double-precision reals; {INSTALL_HINT}"));
    }
    if defined(&conf, "PETSC_USE_64BIT_INDICES") {
        fail(&format!("this PETSc uses 64-bit indices; femfree is written for 32-bit PetscInt; {INSTALL_HINT}"));
    }
    for (feature, what) in [
        ("PETSC_HAVE_HYPRE", "hypre (BoomerAMG, the default preconditioner)"),
        ("PETSC_HAVE_MUMPS", "MUMPS (the direct solver used as reference)"),
        ("PETSC_HAVE_HDF5", "HDF5 (the output format)"),
    ] {
        if !defined(&conf, feature) {
            fail(&format!("this PETSc was built without {what}; {INSTALL_HINT}"));
        }
    }
}

fn main() {
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");

    let petsc =
        pkg_config::Config::new().probe("PETSc").unwrap_or_else(|e| fail(&format!("pkg-config cannot find PETSc ({e}); {INSTALL_HINT}")));
    let mut includes: Vec<PathBuf> = petsc.include_paths.clone();
    check_configuration(&find_header(&includes, "petscconf.h"), &find_header(&includes, "petscversion.h"));

    // petsc.h includes mpi.h and petscviewerhdf5.h includes hdf5.h; both come
    // from the Open MPI builds that Debian's PETSc is linked against.
    for (pc, hint) in [("ompi-c", "libopenmpi-dev"), ("hdf5-openmpi", "libhdf5-openmpi-dev")] {
        match pkg_config::Config::new().cargo_metadata(false).probe(pc) {
            Ok(lib) => includes.extend(lib.include_paths),
            Err(e) => fail(&format!("pkg-config cannot find {pc} ({e}); install it with `apt-get install {hint}`")),
        }
    }

    let mut builder = bindgen::Builder::default()
        .header("wrapper.h")
        .allowlist_function("(Petsc|Vec|Mat|KSP|PC|IS|ISLocalToGlobalMapping|MatNullSpace)[A-Za-z0-9_]*")
        .allowlist_var("(PETSC|MAT|VEC|KSP|PC|IS)[A-Z0-9_]*")
        // PetscFree() is a macro over this pointer (arrays PETSc hands out)
        .allowlist_var("PetscTrFree")
        .allowlist_type("(Petsc|Vec|Mat|KSP|PC|IS|InsertMode|ScatterMode|NormType)[A-Za-z0-9_]*")
        // MPI comes from mpi-sys: a communicator from rsmpi is passed unchanged.
        .blocklist_type("(MPI|MPIX|PMPI|ompi|opal)_.*")
        .blocklist_function("(MPI|MPIX|PMPI)_.*")
        .blocklist_item("(MPI|MPIX|OMPI|OPAL)_.*")
        .default_enum_style(bindgen::EnumVariation::Consts)
        .prepend_enum_name(false)
        .layout_tests(false)
        .generate_comments(false)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
    for dir in &includes {
        builder = builder.clang_arg(format!("-I{}", dir.display()));
    }
    let bindings =
        builder.generate().unwrap_or_else(|e| fail(&format!("bindgen could not parse the PETSc headers ({e}); install libclang-dev")));
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    bindings.write_to_file(out.join("petsc.rs")).unwrap_or_else(|e| fail(&format!("cannot write the bindings: {e}")));
}
