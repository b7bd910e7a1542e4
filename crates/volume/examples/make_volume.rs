//! Write a synthetic raw u8 volume for the streaming benchmark
//! (`scripts/bench-streaming.sh`): concentric shells with a smooth ripple, so rays cross
//! empty space, semi-transparent layers and a dense core.
//!
//! `cargo run --release -p brewster-volume --example make_volume -- OUT NX NY NZ`

use std::io::{BufWriter, Write};

fn main() -> std::io::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        eprintln!("usage: make_volume OUT NX NY NZ");
        std::process::exit(2);
    }
    let dims: Vec<usize> = args[2..5]
        .iter()
        .map(|a| a.parse().expect("a whole number"))
        .collect();
    let (nx, ny, nz) = (dims[0], dims[1], dims[2]);
    let tmp = format!("{}.tmp", args[1]);
    let mut out = BufWriter::with_capacity(1 << 22, std::fs::File::create(&tmp)?);
    let c = [nx as f32 / 2.0, ny as f32 / 2.0, nz as f32 / 2.0];
    let r0 = nx.min(ny).min(nz) as f32 / 2.0;
    let mut row = vec![0u8; nx];
    for k in 0..nz {
        for j in 0..ny {
            for (i, v) in row.iter_mut().enumerate() {
                let (x, y, z) = (i as f32 - c[0], j as f32 - c[1], k as f32 - c[2]);
                let r = (x * x + y * y + z * z).sqrt() / r0;
                let ripple = 0.04 * ((x * 0.05).sin() + (y * 0.07).sin() + (z * 0.06).sin());
                let s = r + ripple;
                *v = if s < 0.35 {
                    220
                } else if (0.6..0.7).contains(&s) {
                    120
                } else if (0.85..0.9).contains(&s) {
                    60
                } else {
                    0
                };
            }
            out.write_all(&row)?;
        }
    }
    out.flush()?;
    drop(out);
    std::fs::rename(&tmp, &args[1])
}
