//! A file per fuzz process, rewritten for every input: the loaders read paths.
use std::path::PathBuf;

pub fn file(name: &str, data: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("brewster-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).expect("temp dir");
    }
    std::fs::write(&p, data).expect("write input");
    p
}
