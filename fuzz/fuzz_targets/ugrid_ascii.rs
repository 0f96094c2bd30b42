// Reader target; its seed corpus (fuzz/seeds/ugrid_ascii) holds small AFLR3 grids in this variant.
#![no_main]
use libfuzzer_sys::fuzz_target;

mod reader;

fuzz_target!(|data: &[u8]| reader::read(data, "fuzz.ugrid"));
