//! The CGNS mid-level C API as bindgen generates it from <cgnslib.h> (build.rs): raw and
//! unsafe, private to `io::cgns`, whose reader and writer are the safe layer.
#![allow(
    non_camel_case_types,
    non_upper_case_globals,
    non_snake_case,
    dead_code,
    clippy::all,
    clippy::pedantic,
    unsafe_op_in_unsafe_fn
)]

include!(concat!(env!("OUT_DIR"), "/cgns_sys.rs"));
