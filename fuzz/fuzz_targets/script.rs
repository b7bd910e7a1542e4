//! Scene scripts: any text runs to a program or an error with a position, within the
//! sandbox's limits (operations, sizes, depth).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let limits = brewster_script::Limits {
        max_operations: 200_000,
        max_voxels: 1 << 20,
        ..brewster_script::Limits::default()
    };
    let dir = std::env::temp_dir().join("brewster-fuzz-script");
    let _ = std::fs::create_dir_all(&dir);
    let _ = brewster_script::run_source(text, std::path::Path::new("fuzz.rhai"), &dir, &limits);
});
