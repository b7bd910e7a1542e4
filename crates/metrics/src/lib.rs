//! Image error measures for the accuracy report and the comparison with other renderers:
//! PSNR, SSIM (Wang, Bovik, Sheikh & Simoncelli 2004: 11×11 Gaussian window, σ = 1.5,
//! K1 = 0.01, K2 = 0.03, on luma) and the largest per-channel error. Images are compared
//! as displayed: sRGB-encoded values in `[0, 1]`.
//!
//! SSIM is written here rather than taken from a crate: the maintained ones either carry
//! a copyleft licence (dssim) or compute a variant (per-channel hybrids, box windows)
//! whose figures cannot be compared with the usual reference implementations.

#![forbid(unsafe_code)]

/// An RGB image with channels in `[0, 1]` (display-encoded), row by row.
#[derive(Clone, Debug, PartialEq)]
pub struct Rgb {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width × height` pixels.
    pub pixels: Vec<[f32; 3]>,
}

/// How far one image is from a reference.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Errors {
    /// Peak signal-to-noise ratio in dB over all channels (∞ for identical images).
    pub psnr: f64,
    /// Mean structural similarity of the luma.
    pub ssim: f64,
    /// Largest absolute difference of any channel of any pixel.
    pub max_error: f64,
    /// Root mean square error over all channels.
    pub rmse: f64,
}

/// Why two images cannot be compared.
#[derive(Debug, PartialEq, Eq)]
pub struct SizeMismatch {
    /// The image's size.
    pub image: (usize, usize),
    /// The reference's size.
    pub reference: (usize, usize),
}

impl std::fmt::Display for SizeMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "image is {}×{} but the reference is {}×{}",
            self.image.0, self.image.1, self.reference.0, self.reference.1
        )
    }
}

impl std::error::Error for SizeMismatch {}

impl Rgb {
    /// Rec. 601 luma of every pixel (the weights SSIM implementations use on RGB).
    pub fn luma(&self) -> Vec<f64> {
        self.pixels
            .iter()
            .map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64)
            .collect()
    }
}

/// Compare `image` with `reference`.
pub fn compare(image: &Rgb, reference: &Rgb) -> Result<Errors, SizeMismatch> {
    if (image.width, image.height) != (reference.width, reference.height) {
        return Err(SizeMismatch {
            image: (image.width, image.height),
            reference: (reference.width, reference.height),
        });
    }
    let (mut se, mut max) = (0.0f64, 0.0f64);
    for (a, b) in image.pixels.iter().zip(&reference.pixels) {
        for c in 0..3 {
            let d = (a[c] - b[c]) as f64;
            se += d * d;
            max = max.max(d.abs());
        }
    }
    let mse = se / (3 * image.pixels.len().max(1)) as f64;
    let psnr = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (1.0 / mse).log10()
    };
    Ok(Errors {
        psnr,
        ssim: ssim(&image.luma(), &reference.luma(), image.width, image.height),
        max_error: max,
        rmse: mse.sqrt(),
    })
}

/// The normalised 1-D Gaussian of the SSIM window.
fn gaussian() -> [f64; 11] {
    let mut g = [0.0; 11];
    for (i, w) in g.iter_mut().enumerate() {
        let x = i as f64 - 5.0;
        *w = (-x * x / (2.0 * 1.5 * 1.5)).exp();
    }
    let s: f64 = g.iter().sum();
    g.map(|w| w / s)
}

/// Separable Gaussian filter over the positions where the whole window fits ("valid"
/// convolution, as in the reference MATLAB code).
fn filter(x: &[f64], w: usize, h: usize) -> (Vec<f64>, usize, usize) {
    let g = gaussian();
    let (ow, oh) = (w.saturating_sub(10), h.saturating_sub(10));
    let mut rows = vec![0.0; ow * h];
    for y in 0..h {
        for i in 0..ow {
            rows[y * ow + i] = (0..11).map(|k| g[k] * x[y * w + i + k]).sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for j in 0..oh {
        for i in 0..ow {
            out[j * ow + i] = (0..11).map(|k| g[k] * rows[(j + k) * ow + i]).sum();
        }
    }
    (out, ow, oh)
}

/// Mean SSIM of two `w × h` grey images with values in `[0, 1]`. Images smaller than the
/// window are compared with one window over all of them.
pub fn ssim(a: &[f64], b: &[f64], w: usize, h: usize) -> f64 {
    let (c1, c2) = ((0.01f64).powi(2), (0.03f64).powi(2));
    if w < 11 || h < 11 {
        let n = a.len().max(1) as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let va = a.iter().map(|x| (x - ma).powi(2)).sum::<f64>() / n;
        let vb = b.iter().map(|x| (x - mb).powi(2)).sum::<f64>() / n;
        let cov = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - ma) * (y - mb))
            .sum::<f64>()
            / n;
        return ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
            / ((ma * ma + mb * mb + c1) * (va + vb + c2));
    }
    let prod = |p: &[f64], q: &[f64]| -> Vec<f64> { p.iter().zip(q).map(|(x, y)| x * y).collect() };
    let (mu_a, ow, oh) = filter(a, w, h);
    let (mu_b, _, _) = filter(b, w, h);
    let (aa, _, _) = filter(&prod(a, a), w, h);
    let (bb, _, _) = filter(&prod(b, b), w, h);
    let (ab, _, _) = filter(&prod(a, b), w, h);
    let mut sum = 0.0;
    for i in 0..ow * oh {
        let (ma, mb) = (mu_a[i], mu_b[i]);
        let va = aa[i] - ma * ma;
        let vb = bb[i] - mb * mb;
        let cov = ab[i] - ma * mb;
        sum +=
            ((2.0 * ma * mb + c1) * (2.0 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
    }
    sum / (ow * oh) as f64
}

/// Read a PNG (or any format the `image` crate reads) as display-encoded RGB.
pub fn load(path: &std::path::Path) -> anyhow::Result<Rgb> {
    use anyhow::Context;
    let img = image::open(path)
        .with_context(|| format!("{}: cannot read the image", path.display()))?
        .to_rgb32f();
    Ok(Rgb {
        width: img.width() as usize,
        height: img.height() as usize,
        pixels: img.pixels().map(|p| p.0).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pattern(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Rgb {
        let mut pixels = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let v = f(x, y);
                pixels.push([v, v, v]);
            }
        }
        Rgb {
            width: w,
            height: h,
            pixels,
        }
    }

    #[test]
    fn identical_images_are_perfect() {
        let a = pattern(32, 24, |x, y| ((x * 7 + y * 3) % 11) as f32 / 10.0);
        let e = compare(&a, &a).unwrap();
        assert_eq!(e.psnr, f64::INFINITY);
        assert!((e.ssim - 1.0).abs() < 1e-12);
        assert_eq!(e.max_error, 0.0);
    }

    #[test]
    fn psnr_and_max_error_of_a_constant_offset() {
        let a = pattern(20, 20, |_, _| 0.5);
        let b = pattern(20, 20, |_, _| 0.6);
        let e = compare(&b, &a).unwrap();
        assert!((e.max_error - 0.1).abs() < 1e-6);
        assert!((e.psnr - 20.0).abs() < 1e-4, "{}", e.psnr);
        // Flat images: SSIM is the luminance term alone.
        let (ma, mb) = (0.5f64, 0.6f64);
        let c1 = 1e-4;
        let want = (2.0 * ma * mb + c1) / (ma * ma + mb * mb + c1);
        assert!((e.ssim - want).abs() < 1e-5, "{} vs {want}", e.ssim);
    }

    #[test]
    fn ssim_falls_with_noise_and_with_structure_loss() {
        let a = pattern(
            48,
            48,
            |x, y| if (x / 6 + y / 6) % 2 == 0 { 0.2 } else { 0.8 },
        );
        let noisy = pattern(48, 48, |x, y| {
            let base = if (x / 6 + y / 6) % 2 == 0 { 0.2 } else { 0.8 };
            base + if (x * 31 + y * 17) % 5 == 0 {
                0.1
            } else {
                -0.02
            }
        });
        let flat = pattern(48, 48, |_, _| 0.5);
        let s_noisy = compare(&noisy, &a).unwrap().ssim;
        let s_flat = compare(&flat, &a).unwrap().ssim;
        assert!(s_noisy < 1.0 && s_noisy > 0.8, "{s_noisy}");
        assert!(s_flat < 0.1, "{s_flat}");
    }

    #[test]
    fn sizes_must_match() {
        let a = pattern(4, 4, |_, _| 0.0);
        let b = pattern(4, 5, |_, _| 0.0);
        assert!(compare(&a, &b).is_err());
    }
}
