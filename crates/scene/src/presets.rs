//! Volume-rendering presets after 3D Slicer's (`presets.xml` of its VolumeRendering
//! module): a piecewise-linear opacity and colour over the scalar value with Phong
//! coefficients. CT presets are in Hounsfield units (the loaders apply rescale slope and
//! intercept); MR presets, whose values have no fixed unit, are stretched so that their
//! reference range covers the volume's 1st to 99th percentile.

use crate::{Material, MaterialDb, Shading};
use brewster_math::Vec3;
use brewster_volume::{Classification, Transfer};

/// A named transfer function, or the automatic choice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Preset {
    /// Three-class Otsu thresholds of the histogram (a translucent tissue, a dense one).
    #[default]
    Auto,
    /// Slicer's CT-Bone.
    CtBone,
    /// Slicer's CT-Soft-Tissue.
    CtSoftTissue,
    /// Slicer's CT-Lung.
    CtLung,
    /// Contrast-filled vessels: Slicer's CT-AAA.
    CtAngio,
    /// Slicer's MR-Default.
    MrDefault,
    /// Slicer's MR-T2-Brain.
    MrBrain,
}

/// Which values a preset's points are in.
enum Scale {
    /// Hounsfield units, as they are.
    Hounsfield,
    /// A reference range stretched onto the volume's 1st–99th percentile.
    Percentiles(f32, f32),
}

/// A preset's numbers, as Slicer lists them.
struct Table {
    opacity: &'static [(f32, f32)],
    /// sRGB display colours (converted to linear here).
    color: &'static [(f32, [f32; 3])],
    ambient: f32,
    diffuse: f32,
    specular: f32,
    power: f32,
    shade: bool,
    scale: Scale,
}

impl Preset {
    fn table(self) -> Option<Table> {
        Some(match self {
            Preset::Auto => return None,
            Preset::CtBone => Table {
                opacity: &[
                    (-3024.0, 0.0),
                    (-16.4458, 0.0),
                    (641.385, 0.715686),
                    (3071.0, 0.705882),
                ],
                color: &[
                    (-3024.0, [0.0, 0.0, 0.0]),
                    (-16.4458, [0.729412, 0.254902, 0.301961]),
                    (641.385, [0.905882, 0.815686, 0.552941]),
                    (3071.0, [1.0, 1.0, 1.0]),
                ],
                ambient: 0.1,
                diffuse: 0.9,
                specular: 0.2,
                power: 10.0,
                shade: true,
                scale: Scale::Hounsfield,
            },
            Preset::CtSoftTissue => Table {
                opacity: &[
                    (-2048.0, 0.0),
                    (-167.01, 0.0),
                    (-160.0, 1.0),
                    (240.0, 1.0),
                    (3661.0, 1.0),
                ],
                color: &[
                    (-2048.0, [0.0, 0.0, 0.0]),
                    (-167.01, [0.0, 0.0, 0.0]),
                    (-160.0, [0.0556356, 0.0556356, 0.0556356]),
                    (240.0, [1.0, 1.0, 1.0]),
                    (3661.0, [1.0, 1.0, 1.0]),
                ],
                ambient: 0.2,
                diffuse: 1.0,
                specular: 0.0,
                power: 1.0,
                shade: false,
                scale: Scale::Hounsfield,
            },
            Preset::CtLung => Table {
                opacity: &[
                    (-1000.0, 0.0),
                    (-600.0, 0.0),
                    (-599.0, 0.15),
                    (-400.0, 0.15),
                    (-399.0, 0.0),
                    (2952.0, 0.0),
                ],
                color: &[
                    (-1000.0, [0.3, 0.3, 1.0]),
                    (-600.0, [0.0, 0.0, 1.0]),
                    (-530.0, [0.134704, 0.781726, 0.0724558]),
                    (-460.0, [0.929244, 1.0, 0.109473]),
                    (-400.0, [0.888889, 0.254949, 0.0240258]),
                    (2952.0, [1.0, 0.3, 0.3]),
                ],
                ambient: 0.2,
                diffuse: 1.0,
                specular: 0.0,
                power: 1.0,
                shade: true,
                scale: Scale::Hounsfield,
            },
            Preset::CtAngio => Table {
                opacity: &[
                    (-3024.0, 0.0),
                    (143.556, 0.0),
                    (166.222, 0.686275),
                    (214.389, 0.696078),
                    (419.736, 0.833333),
                    (3071.0, 0.803922),
                ],
                color: &[
                    (-3024.0, [0.0, 0.0, 0.0]),
                    (143.556, [0.615686, 0.356863, 0.184314]),
                    (166.222, [0.882353, 0.603922, 0.290196]),
                    (214.389, [1.0, 1.0, 1.0]),
                    (419.736, [1.0, 0.937033, 0.954531]),
                    (3071.0, [0.827451, 0.658824, 1.0]),
                ],
                ambient: 0.1,
                diffuse: 0.9,
                specular: 0.2,
                power: 10.0,
                shade: true,
                scale: Scale::Hounsfield,
            },
            Preset::MrDefault => Table {
                opacity: &[
                    (0.0, 0.0),
                    (20.0, 0.0),
                    (40.0, 0.15),
                    (120.0, 0.3),
                    (220.0, 0.375),
                    (1024.0, 0.5),
                ],
                color: &[
                    (0.0, [0.0, 0.0, 0.0]),
                    (20.0, [0.168627, 0.0, 0.0]),
                    (40.0, [0.403922, 0.145098, 0.0784314]),
                    (120.0, [0.780392, 0.607843, 0.380392]),
                    (220.0, [0.847059, 0.835294, 0.788235]),
                    (1024.0, [1.0, 1.0, 1.0]),
                ],
                ambient: 0.2,
                diffuse: 1.0,
                specular: 0.0,
                power: 1.0,
                shade: true,
                scale: Scale::Percentiles(0.0, 255.0),
            },
            Preset::MrBrain => Table {
                opacity: &[
                    (0.0, 0.0),
                    (36.05, 0.0),
                    (218.302, 0.171429),
                    (412.406, 1.0),
                    (641.0, 1.0),
                ],
                color: &[
                    (0.0, [0.0, 0.0, 0.0]),
                    (98.7223, [0.956863, 0.839216, 0.192157]),
                    (412.406, [0.0, 0.592157, 0.807843]),
                    (641.0, [1.0, 1.0, 1.0]),
                ],
                ambient: 0.3,
                diffuse: 0.6,
                specular: 0.5,
                power: 40.0,
                shade: true,
                scale: Scale::Percentiles(0.0, 641.0),
            },
        })
    }

    /// The preset's classification of a volume whose smallest voxel spacing is
    /// `spacing` and whose 1st and 99th percentiles are `percentiles` (what MR presets
    /// are stretched to); its Phong coefficients become a material in `materials`.
    /// `None` for [`Preset::Auto`].
    pub fn classification(
        self,
        materials: &mut MaterialDb,
        spacing: f32,
        percentiles: (f32, f32),
    ) -> Option<Classification> {
        let t = self.table()?;
        let map = |x: f32| match t.scale {
            Scale::Hounsfield => x,
            Scale::Percentiles(lo, hi) => {
                let (p1, p99) = percentiles;
                let span = if p99 > p1 { p99 - p1 } else { 1.0 };
                p1 + (x - lo) / (hi - lo) * span
            }
        };
        let linear = |c: f32| {
            if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }
        };
        let opacity = t.opacity.iter().map(|&(x, a)| (map(x), a)).collect();
        let color = t
            .color
            .iter()
            .map(|&(x, c)| (map(x), c.map(linear)))
            .collect();
        let tf = Transfer::new(opacity, color, spacing).expect("the presets are valid");
        let mut m = Material::new(self.name(), Vec3::ONE, 1.0);
        m.ambient = t.ambient;
        m.diffuse = t.diffuse;
        m.specular = t.specular;
        m.shininess = t.power;
        m.unit_distance = spacing;
        if !t.shade {
            m.shading = Shading::None;
        }
        let id = materials.add(m);
        Some(Classification::transfer(tf, id))
    }
}

brewster_math::names!(Preset, "preset", [
    Preset::Auto => "auto",
    Preset::CtBone => "ct-bone",
    Preset::CtSoftTissue => "ct-soft-tissue",
    Preset::CtLung => "ct-lung",
    Preset::CtAngio => "ct-angio",
    Preset::MrDefault => "mr-default",
    Preset::MrBrain => "mr-brain",
]);

/// The values below which `fraction` of the voxels lie, for each fraction (from a
/// histogram of `counts` over `[lo, hi)`).
pub fn percentiles(counts: &[u64], lo: f32, hi: f32, fractions: &[f64]) -> Vec<f32> {
    let total: u64 = counts.iter().sum();
    let width = (hi - lo) / counts.len().max(1) as f32;
    fractions
        .iter()
        .map(|&f| {
            let want = (f * total as f64).ceil() as u64;
            let mut seen = 0u64;
            for (i, &c) in counts.iter().enumerate() {
                seen += c;
                if seen >= want.max(1) {
                    return lo + (i as f32 + 0.5) * width;
                }
            }
            hi
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ct_presets_are_in_hounsfield_units_and_mr_presets_follow_the_histogram() {
        let mut db = MaterialDb::default();
        let c = Preset::CtBone
            .classification(&mut db, 0.7, (0.0, 1.0))
            .unwrap();
        let tf = c.transfer_function().unwrap();
        assert_eq!(tf.opacity[2], (641.385, 0.715686));
        assert_eq!(tf.unit_distance, 0.7);
        let m = Preset::MrDefault
            .classification(&mut db, 1.0, (100.0, 610.0))
            .unwrap();
        let tf = m.transfer_function().unwrap();
        // 0 ↦ the 1st percentile, 255 ↦ the 99th.
        assert_eq!(tf.opacity[0].0, 100.0);
        assert!((tf.opacity[3].0 - (100.0 + 120.0 / 255.0 * 510.0)).abs() < 1e-3);
        assert!(Preset::Auto
            .classification(&mut db, 1.0, (0.0, 1.0))
            .is_none());
        for n in Preset::NAMES {
            assert_eq!(n.parse::<Preset>().unwrap().to_string(), *n);
        }
        assert!("bone".parse::<Preset>().unwrap_err().contains("ct-bone"));
        let p = percentiles(&[0, 10, 80, 10], 0.0, 4.0, &[0.01, 0.5, 0.99]);
        assert_eq!(p, vec![1.5, 2.5, 3.5]);
    }
}
