//! SSIM against a reference implementation: scikit-image's `structural_similarity` (Wang
//! et al.'s Gaussian window, σ = 1.5, data range 1) of stored grey pairs
//! (`scripts/make-ssim-reference.py`) equals `brewster_metrics::ssim` of the same pixels.

use std::path::Path;

fn grey(path: &Path) -> (Vec<f64>, usize, usize) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_luma16();
    let (w, h) = (img.width() as usize, img.height() as usize);
    (
        img.pixels().map(|p| p.0[0] as f64 / 65535.0).collect(),
        w,
        h,
    )
}

#[test]
fn ssim_equals_scikit_images_on_stored_pairs() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ssim");
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let cases = expected.as_object().unwrap();
    assert!(cases.len() >= 5);
    for (name, want) in cases {
        let (a, w, h) = grey(&dir.join(format!("{name}-a.png")));
        let (b, _, _) = grey(&dir.join(format!("{name}-b.png")));
        let got = brewster_metrics::ssim(&a, &b, w, h);
        let want = want.as_f64().unwrap();
        assert!(
            (got - want).abs() < 1e-6,
            "{name}: SSIM {got}, scikit-image {want}"
        );
    }
}
