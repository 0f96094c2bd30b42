// Reader target; its seed corpus (fuzz/seeds/ugrid_b8) holds small AFLR3 grids in this variant.
#![no_main]
use libfuzzer_sys::fuzz_target;

mod reader;

fuzz_target!(|data: &[u8]| reader::read(data, "fuzz.b8.ugrid"));
