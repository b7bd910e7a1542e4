//! Meshes: the first byte picks OBJ, PLY or STL; a mesh or an error naming the file.
#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&k, rest)) = data.split_first() else { return };
    let name = ["in.obj", "in.ply", "in.stl"][k as usize % 3];
    let p = common::file(name, rest);
    if let Err(e) = brewster_geometry::load_mesh(&p) {
        assert!(e.to_string().contains(name), "error does not name the file: {e}");
    }
});
