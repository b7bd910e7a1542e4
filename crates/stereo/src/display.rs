//! Display methods (paper §5): two rendered fields combined into one picture. Inputs and
//! outputs are linear RGB; the output crate encodes them.

use brewster_math::{Mat3, Vec3};

/// A picture: linear RGB, row by row.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB pixels.
    pub color: Vec<Vec3>,
}

/// Luminance of linear RGB by the CIE 1931 / Rec. 709 weights (0.2126, 0.7152, 0.0722).
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Which glasses a grey anaglyph is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Glasses {
    /// Red left, green right (the paper's).
    RedGreen,
    /// Red left, cyan (green + blue) right.
    RedCyan,
}

fn zip(l: &Picture, r: &Picture, f: impl Fn(Vec3, Vec3) -> Vec3) -> Picture {
    assert_eq!(
        (l.width, l.height),
        (r.width, r.height),
        "fields differ in size"
    );
    Picture {
        width: l.width,
        height: l.height,
        color: l
            .color
            .iter()
            .zip(&r.color)
            .map(|(&a, &b)| f(a, b))
            .collect(),
    }
}

/// Grey anaglyph: both fields to luminance, left in red, right in green (or cyan).
pub fn anaglyph_gray(l: &Picture, r: &Picture, glasses: Glasses) -> Picture {
    zip(l, r, |a, b| {
        let (ya, yb) = (luminance(a), luminance(b));
        match glasses {
            Glasses::RedGreen => Vec3::new(ya, yb, 0.0),
            Glasses::RedCyan => Vec3::new(ya, yb, yb),
        }
    })
}

/// Colour anaglyph: red from the left field, green and blue from the right.
pub fn anaglyph_color(l: &Picture, r: &Picture) -> Picture {
    zip(l, r, |a, b| Vec3::new(a.x, b.y, b.z))
}

/// Dubois' least-squares red–cyan anaglyph matrices (Dubois 2001), rows applied to RGB.
const DUBOIS_LEFT: [[f32; 3]; 3] = [
    [0.456, 0.500, 0.176],
    [-0.040, -0.038, -0.016],
    [-0.015, -0.021, -0.005],
];
const DUBOIS_RIGHT: [[f32; 3]; 3] = [
    [-0.043, -0.088, -0.002],
    [0.378, 0.734, -0.018],
    [-0.072, -0.113, 1.226],
];

fn mat(rows: [[f32; 3]; 3]) -> Mat3 {
    Mat3::from_cols_array_2d(&rows).transpose()
}

/// Optimised (Dubois) red–cyan anaglyph: less retinal rivalry than the colour anaglyph.
pub fn anaglyph_dubois(l: &Picture, r: &Picture) -> Picture {
    let (ml, mr) = (mat(DUBOIS_LEFT), mat(DUBOIS_RIGHT));
    zip(l, r, |a, b| (ml * a + mr * b).clamp(Vec3::ZERO, Vec3::ONE))
}

/// Two pictures next to each other with `gap` pixels of `gap_color` between them.
pub fn beside(first: &Picture, second: &Picture, gap: u32, gap_color: Vec3) -> Picture {
    assert_eq!(first.height, second.height, "fields differ in height");
    let w = first.width + gap + second.width;
    let mut color = Vec::with_capacity((w * first.height) as usize);
    for y in 0..first.height as usize {
        color.extend_from_slice(
            &first.color[y * first.width as usize..(y + 1) * first.width as usize],
        );
        color.extend(std::iter::repeat_n(gap_color, gap as usize));
        color.extend_from_slice(
            &second.color[y * second.width as usize..(y + 1) * second.width as usize],
        );
    }
    Picture {
        width: w,
        height: first.height,
        color,
    }
}

/// Wide-eyed (parallel) pair: the left field on the left.
pub fn wide_eyed(l: &Picture, r: &Picture, gap: u32) -> Picture {
    beside(l, r, gap, Vec3::ZERO)
}

/// Cross-eyed pair: the right field on the left.
pub fn cross_eyed(l: &Picture, r: &Picture, gap: u32) -> Picture {
    beside(r, l, gap, Vec3::ZERO)
}

/// Full side-by-side format for 3-D displays and headsets (left | right, no gap).
pub fn side_by_side(l: &Picture, r: &Picture) -> Picture {
    beside(l, r, 0, Vec3::ZERO)
}

/// Top-bottom format (left above right).
pub fn top_bottom(l: &Picture, r: &Picture) -> Picture {
    assert_eq!(l.width, r.width, "fields differ in width");
    let mut color = l.color.clone();
    color.extend_from_slice(&r.color);
    Picture {
        width: l.width,
        height: l.height + r.height,
        color,
    }
}
