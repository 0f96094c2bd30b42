// Shared body of the reader targets: read `data` as the format of `name`'s extension. Any
// input may fail, but only with an error naming the file; a panic, a hang or an unbounded
// allocation is a bug. A mesh that reads is then validated, which must not panic either.
use std::path::Path;

use overmend::Error;

pub fn read(data: &[u8], name: &str) {
    let path = Path::new(name);
    match overmend::io::read_mesh_bytes(data, path) {
        Ok(mesh) => {
            let _ = overmend::mesh::validate(&mesh);
        }
        Err(Error::Parse { file, .. }) => assert_eq!(file, path),
        Err(e) => {
            let text = e.to_string();
            assert!(text.contains(name), "error does not name the file: {text}");
        }
    }
}
