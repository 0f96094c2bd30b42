// STL feature surfaces (ASCII and binary): any input may fail, but only with an error naming
// the file; a panic, a hang or an unbounded allocation is a bug.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.stl");
    if let Err(e) = overmend::io::stl::parse_stl(path, data) {
        assert!(e.to_string().contains("fuzz.stl"), "{e}");
    }
});
