//! Compiles the C++ shims in `cpp/` against Debian's CGAL 5.5 and TetGen 1.5.
//!
//! Each heavy CGAL instantiation lives in its own translation unit so that `cc` builds them in
//! parallel; the shims are optimised even in debug builds (CGAL at -O0 is 10–50× slower).

#[cfg_attr(not(any(feature = "cgal", feature = "tetgen")), allow(dead_code))]
const FIX: &str =
    "install them with: apt-get install libcgal-dev libtet1.5-dev libgmp-dev libmpfr-dev \
                   (or build with --no-default-features --features native)";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=cpp");
    #[cfg(feature = "cgal")]
    cpp::build_cgal();
    #[cfg(feature = "tetgen")]
    cpp::build_tetgen();
    #[cfg(feature = "cgns")]
    cgns::generate();
}

/// The CGNS binding: bindgen over Debian's <cgnslib.h>, the mid-level `cg_*` API and its
/// enums only; linked against libcgns (which brings HDF5).
#[cfg(feature = "cgns")]
mod cgns {
    use std::path::{Path, PathBuf};

    const FIX: &str = "install it with: apt-get install libcgns-dev libclang-dev \
                       (or build without the `cgns` feature: --no-default-features \
                       --features cgal,tetgen)";

    pub fn generate() {
        let header = ["/usr/include/cgnslib.h", "/usr/include/cgns/cgnslib.h"]
            .into_iter()
            .map(Path::new)
            .find(|p| p.exists())
            .unwrap_or_else(|| {
                panic!("\n\novermend: header <cgnslib.h> (Debian package libcgns-dev) not found; {FIX}\n")
            });
        println!("cargo:rerun-if-changed={}", header.display());
        let bindings = bindgen::Builder::default()
            .header(header.to_string_lossy())
            .allowlist_function("cg_.*")
            .allowlist_type("(CG_|cg).*")
            .allowlist_type(".*_t")
            .allowlist_var("CG_.*")
            .default_enum_style(bindgen::EnumVariation::Consts)
            .layout_tests(false)
            .generate()
            .unwrap_or_else(|e| {
                panic!(
                    "\n\novermend: bindgen on {}: {e}; {FIX}\n",
                    header.display()
                )
            });
        let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
        bindings
            .write_to_file(out.join("cgns_sys.rs"))
            .expect("writing the CGNS binding");
        println!("cargo:rustc-link-lib=cgns");
    }
}

#[cfg(any(feature = "cgal", feature = "tetgen"))]
mod cpp {
    use super::FIX;
    use std::path::Path;

    fn include_dirs() -> Vec<String> {
        let mut dirs = vec!["/usr/include".to_string()];
        if let Some(extra) = std::env::var_os("OVERMEND_INCLUDE_DIR") {
            dirs.insert(0, extra.to_string_lossy().into_owned());
        }
        dirs
    }

    fn probe_header(rel: &str, package: &str) {
        if !include_dirs()
            .iter()
            .any(|d| Path::new(d).join(rel).exists())
        {
            panic!(
                "\n\novermend: header <{rel}> (Debian package {package}) not found; {FIX}\n\
             (set OVERMEND_INCLUDE_DIR to look elsewhere)\n"
            );
        }
    }

    fn probe_library(name: &str, package: &str) {
        let dirs = [
            "/usr/lib/x86_64-linux-gnu",
            "/usr/lib/aarch64-linux-gnu",
            "/usr/lib",
            "/usr/local/lib",
        ];
        let extra = std::env::var("OVERMEND_LIB_DIR").ok();
        let found = extra.iter().map(String::as_str).chain(dirs).any(|d| {
            let d = Path::new(d);
            d.join(format!("lib{name}.so")).exists() || d.join(format!("lib{name}.a")).exists()
        });
        if !found {
            panic!(
                "\n\novermend: library lib{name} (Debian package {package}) not found; {FIX}\n\
             (set OVERMEND_LIB_DIR to look elsewhere)\n"
            );
        }
        if let Some(d) = extra {
            println!("cargo:rustc-link-search=native={d}");
        }
    }

    fn common(build: &mut cc::Build) {
        build
            .std("c++17")
            .opt_level(2)
            .debug(false)
            .include("cpp")
            .flag_if_supported("-Wno-unused-parameter")
            .flag_if_supported("-Wno-deprecated-declarations");
        for d in include_dirs().iter().skip_while(|d| *d == "/usr/include") {
            build.include(d);
        }
    }

    /// Bridges (Rust side) and shims (C++ side) for CGAL; one heavy instantiation per file.
    #[cfg(feature = "cgal")]
    const CGAL_BRIDGES: &[&str] = &[
        "src/kernels/cgal/cdt2.rs",
        "src/kernels/cgal/delaunay2.rs",
        "src/kernels/cgal/delaunay3.rs",
        "src/kernels/cgal/aabb.rs",
    ];
    #[cfg(feature = "cgal")]
    const CGAL_SHIMS: &[&str] = &[
        "cpp/cgal_cdt2.cpp",
        "cpp/cgal_delaunay2.cpp",
        "cpp/cgal_delaunay3.cpp",
        "cpp/cgal_aabb.cpp",
    ];

    #[cfg(feature = "cgal")]
    pub fn build_cgal() {
        probe_header("CGAL/version.h", "libcgal-dev");
        probe_header("gmpxx.h", "libgmp-dev");
        probe_header("mpfr.h", "libmpfr-dev");
        probe_library("gmp", "libgmp-dev");
        probe_library("mpfr", "libmpfr-dev");
        let mut build = cxx_build::bridges(CGAL_BRIDGES);
        common(&mut build);
        // CGAL's interval arithmetic switches the FPU rounding mode; without this flag the
        // compiler may fold it away and the exact predicates become wrong.
        build
            .flag("-frounding-math")
            .define("CGAL_DISABLE_ROUNDING_MATH_CHECK", None)
            .files(CGAL_SHIMS)
            .compile("overmend_cgal");
        for f in CGAL_BRIDGES.iter().chain(CGAL_SHIMS) {
            println!("cargo:rerun-if-changed={f}");
        }
        println!("cargo:rustc-link-lib=mpfr");
        println!("cargo:rustc-link-lib=gmp");
    }

    #[cfg(feature = "tetgen")]
    const TETGEN_BRIDGES: &[&str] = &["src/kernels/tetgen/mod.rs"];
    #[cfg(feature = "tetgen")]
    const TETGEN_SHIMS: &[&str] = &["cpp/tetgen_shim.cpp", "cpp/tetgen_terminate.cpp"];

    #[cfg(feature = "tetgen")]
    pub fn build_tetgen() {
        probe_header("tetgen.h", "libtet1.5-dev");
        probe_library("tet", "libtet1.5-dev");
        let mut build = cxx_build::bridges(TETGEN_BRIDGES);
        common(&mut build);
        // Without TETLIBRARY the header's inline terminatetetgen() calls exit().
        build
            .define("TETLIBRARY", None)
            .files(TETGEN_SHIMS)
            .compile("overmend_tetgen");
        for f in TETGEN_BRIDGES.iter().chain(TETGEN_SHIMS) {
            println!("cargo:rerun-if-changed={f}");
        }
        println!("cargo:rustc-link-lib=tet");
        // cpp/tetgen_terminate.cpp replaces libtet's terminatetetgen() (whose failure path
        // double-frees); libtet only calls the replacement if the executable exports it.
        // Linkers usually do so unasked (libtet defines the symbol too), this makes it sure
        // for this package's binaries and tests. tetgen::failure_path_is_safe() checks.
        println!(
            "cargo:rustc-link-arg=-Wl,--export-dynamic-symbol=_Z15terminatetetgenP10tetgenmeshi"
        );
    }
}
