//! Which kernels the sample loop runs: the x86-64-v3 copy (AVX2, FMA and F16C: eight
//! lanes at once, half-precision voxels) where the processor has those extensions, the
//! portable copy elsewhere. Both give the same bits; the choice is made once, at the
//! first frame, from the processor (`is_x86_feature_detected!`) and the environment
//! (`BREWSTER_ISA=portable` forces the portable copy, for tests and comparisons).

use std::sync::OnceLock;

/// Whether the x86-64-v3 kernels run on this processor (and are not switched off).
#[inline]
pub fn fast() -> bool {
    static FAST: OnceLock<bool> = OnceLock::new();
    *FAST.get_or_init(|| {
        let wanted = std::env::var("BREWSTER_ISA").map_or(true, |v| v != "portable");
        wanted && detected()
    })
}

/// The extensions of x86-64-v3 that the kernels are compiled with: each kernel's
/// `#[target_feature(enable = …)]` names exactly these (a test reads them), so that the
/// copy is the code an x86-64-v3 build made (`tzcnt`, `roundss`, three-operand AVX forms),
/// not only its 8-wide parts.
pub const FEATURES: &str =
    "avx,avx2,bmi1,bmi2,f16c,fma,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2";

/// Whether the processor has every one of [`FEATURES`].
fn detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        has!("avx")
            && has!("avx2")
            && has!("bmi1")
            && has!("bmi2")
            && has!("f16c")
            && has!("fma")
            && has!("lzcnt")
            && has!("movbe")
            && has!("popcnt")
            && has!("sse3")
            && has!("ssse3")
            && has!("sse4.1")
            && has!("sse4.2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The name of the kernels in use (`x86-64-v3` or `portable`), for logs and stats.
pub fn name() -> &'static str {
    if fast() {
        "x86-64-v3"
    } else {
        "portable"
    }
}

#[cfg(test)]
mod tests {
    use super::FEATURES;

    /// Every kernel is compiled for [`FEATURES`], the extensions `detected` checks: a
    /// kernel that asked for one more would run where the processor may lack it.
    #[test]
    fn every_kernel_asks_for_the_checked_features() {
        let mut files = vec![std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/src"
        ))];
        let mut kernels = 0;
        while let Some(f) = files.pop() {
            if f.is_dir() {
                files.extend(std::fs::read_dir(&f).unwrap().map(|e| e.unwrap().path()));
                continue;
            }
            if f.extension().is_none_or(|e| e != "rs") || f.ends_with("isa.rs") {
                continue;
            }
            let text = std::fs::read_to_string(&f).unwrap();
            // (rustfmt may break the attribute over lines.)
            for (at, _) in text.match_indices("#[target_feature(") {
                let rest = &text[at..];
                let rest = &rest[rest.find("enable = \"").expect("an enable list") + 10..];
                let named = &rest[..rest.find('"').expect("a closing quote")];
                let file = f.display();
                assert_eq!(
                    named, FEATURES,
                    "{file}: a kernel compiled for other features"
                );
                kernels += 1;
            }
        }
        assert!(kernels >= 7, "found only {kernels} kernels");
    }

    /// `detected` names each of [`FEATURES`] (and nothing else).
    #[test]
    fn detection_checks_every_feature() {
        let text = include_str!("isa.rs");
        let body =
            &text[text.find("fn detected()").unwrap()..text.find("/// The name of").unwrap()];
        let checked: Vec<&str> = body
            .split("has!(\"")
            .skip(1)
            .map(|s| &s[..s.find('"').unwrap()])
            .collect();
        assert_eq!(checked.join(","), FEATURES);
    }
}
