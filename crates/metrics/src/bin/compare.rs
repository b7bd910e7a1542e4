//! `compare IMAGE REFERENCE`: PSNR, SSIM, maximum and RMS error of one picture against
//! another, as JSON on stdout (for `scripts/bench-vtk.sh` and other peers' pictures).

use anyhow::Result;
use std::path::PathBuf;

fn main() -> Result<()> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [image, reference] = args.as_slice() else {
        anyhow::bail!("usage: compare IMAGE REFERENCE");
    };
    let a = brewster_metrics::load(image)?;
    let b = brewster_metrics::load(reference)?;
    let e = brewster_metrics::compare(&a, &b)
        .map_err(|e| anyhow::anyhow!("{}: {e}", image.display()))?;
    println!("{}", serde_json::to_string(&e)?);
    Ok(())
}
