// Reader target; its seed corpus (fuzz/seeds/gmsh_v41_bin) decides which variant the mutations start from.
#![no_main]
use libfuzzer_sys::fuzz_target;

mod reader;

fuzz_target!(|data: &[u8]| reader::read(data, "fuzz.msh"));
