//! Which rays a frame casts and how they become pixels (paper §3.1 Z_Buffer_Irrelevant,
//! §3.4 anti-aliasing): one ray per pixel, jittered ray casting (stratified Monte Carlo),
//! adaptive oversampling, discrete subsampling, interleaved scanning with interpolation,
//! and pixels under an opaque logo insert that are never traced.
//!
//! Every decision reads only ray results at positions fixed by the pixel (and a seed),
//! never by the tiling: adaptive oversampling and interleaving look at neighbours, so a
//! region is scanned with an apron around it ([`traced_region`]) and every region of
//! every tiling makes the same decisions as the whole image.

use crate::stats::FrameStats;
use crate::{Frame, Region, RenderError};
use brewster_math::{hash::uniform, Ray, Vec3, View};
use brewster_scene::{Antialias, Interleave, Logo, Settings};
use rayon::prelude::*;

/// Where a scan's rays start inside their pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Pattern {
    /// The pixel centre.
    Centre,
    /// The centres of an `n × n` grid of sub-pixels.
    Grid(u32),
    /// One hashed position in each stratum of a `gx × gy` grid.
    Jitter { gx: u32, gy: u32, seed: u64 },
}

impl Pattern {
    /// Stratified jitter with `samples` rays: the most nearly square grid of strata.
    pub fn jittered(samples: u32, seed: u64) -> Pattern {
        let n = samples.max(1);
        let gx = (1..=n)
            .filter(|d| n.is_multiple_of(*d) && d * d <= n)
            .max()
            .unwrap_or(1);
        Pattern::Jitter {
            gx,
            gy: n / gx,
            seed,
        }
    }

    /// Rays per pixel.
    #[inline]
    pub fn count(&self) -> usize {
        match *self {
            Pattern::Centre => 1,
            Pattern::Grid(n) => (n * n) as usize,
            Pattern::Jitter { gx, gy, .. } => (gx * gy) as usize,
        }
    }

    /// Position of ray `k` of pixel `(x, y)` inside the pixel, in `[0, 1)²`.
    #[inline]
    pub fn offset(&self, x: u32, y: u32, k: usize) -> (f32, f32) {
        match *self {
            Pattern::Centre => (0.5, 0.5),
            Pattern::Grid(n) => {
                let (i, j) = (k as u32 % n, k as u32 / n);
                ((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32)
            }
            Pattern::Jitter { gx, gy, seed } => {
                let (i, j) = (k as u32 % gx, k as u32 / gx);
                let u = uniform(seed, x as u64, y as u64, k as u64, 0);
                let v = uniform(seed, x as u64, y as u64, k as u64, 1);
                ((i as f32 + u) / gx as f32, (j as f32 + v) / gy as f32)
            }
        }
    }

    /// Ray `k` of pixel `(x, y)`.
    #[inline]
    pub fn ray(&self, view: &View, x: u32, y: u32, k: usize) -> Ray {
        let (ox, oy) = self.offset(x, y, k);
        view.ray(x as f32 + ox, y as f32 + oy)
    }

    /// Ray `k` of pixel `(x, y)` as the trace takes it, and where along it the scene
    /// begins: with jittered sampling (`jitter`: its seed, `step` apart) the ray starts a
    /// hashed fraction `o` of a step behind its origin, so that its samples at
    /// `t = k · step` fall at `(k − o) · step` from the origin, and nothing before
    /// `t = o · step` is seen; otherwise the ray itself, from 0.
    #[inline]
    pub fn primary(
        &self,
        view: &View,
        x: u32,
        y: u32,
        k: usize,
        jitter: Option<u64>,
        step: f32,
    ) -> (Ray, f32) {
        let ray = self.ray(view, x, y, k);
        match jitter {
            None => (ray, 0.0),
            Some(seed) => {
                // (Stream 2 of the hash: the anti-aliasing positions use 0 and 1.)
                let back = uniform(seed, x as u64, y as u64, k as u64, 2) * step;
                (Ray::new(ray.origin - ray.dir * back, ray.dir), back)
            }
        }
    }
}

/// One pass of Scan_Data over `region`: the pixels `mask` marks (full-image, row-major;
/// `None`: all), each with the rays of `pattern`.
pub(crate) struct Scan<'a> {
    pub region: Region,
    pub pattern: Pattern,
    pub mask: Option<&'a [bool]>,
}

/// A pixel that a scan did not trace.
const UNTRACED: u32 = u32::MAX;

/// What a scan produced: per traced pixel its rays' colours (over the background),
/// coverages and depths, and the pixel's cost; in probe mode the depth bins.
pub(crate) struct Samples {
    pub region: Region,
    pub per: usize,
    /// Per pixel of `region` (row-major): its index among the traced pixels.
    pub slot: Vec<u32>,
    pub color: Vec<Vec3>,
    pub alpha: Vec<f32>,
    pub depth: Vec<f32>,
    pub cost: Vec<u32>,
    /// Probe mode: per traced pixel, where its compressed transmittance starts in
    /// `deep_knots` (one more entry than traced pixels).
    pub deep_offsets: Vec<u32>,
    pub deep_knots: Vec<crate::shadow::Knot>,
}

/// A pixel's estimate: mean colour and coverage, nearest depth, cost.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pixel {
    color: Vec3,
    alpha: f32,
    depth: f32,
    cost: u32,
}

impl Samples {
    pub fn new(region: Region, per: usize, probe: bool) -> Samples {
        Samples {
            region,
            per,
            slot: vec![UNTRACED; region.pixels() as usize],
            color: Vec::new(),
            alpha: Vec::new(),
            depth: Vec::new(),
            cost: Vec::new(),
            deep_offsets: if probe { vec![0] } else { Vec::new() },
            deep_knots: Vec::new(),
        }
    }

    /// Room for `rays` more rays' results (a pass's), so that appending its rows does
    /// not grow the vectors step by step.
    pub fn reserve(&mut self, rays: usize) {
        self.color.reserve(rays);
        self.alpha.reserve(rays);
        self.depth.reserve(rays);
        self.cost.reserve(rays / self.per.max(1));
    }

    /// The traced-pixel index of image pixel `(x, y)`, if the scan traced it.
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> Option<usize> {
        let r = &self.region;
        if x < r.x0 || x >= r.x1 || y < r.y0 || y >= r.y1 {
            return None;
        }
        self.slot_of(((y - r.y0) * r.width() + (x - r.x0)) as usize)
    }

    /// The traced-pixel index of the region's pixel `p` (row-major), if the scan
    /// traced it: [`Self::index`] for a pixel already numbered in the region.
    #[inline]
    pub fn slot_of(&self, p: usize) -> Option<usize> {
        let s = self.slot[p];
        (s != UNTRACED).then_some(s as usize)
    }

    /// The mean of pixel `i`'s rays and, per channel, how far apart they are.
    fn pixel(&self, i: usize) -> (Pixel, f32) {
        let (mut lo, mut hi) = (
            Vec3::splat(f32::INFINITY).extend(f32::INFINITY),
            Vec3::splat(f32::NEG_INFINITY).extend(f32::NEG_INFINITY),
        );
        for k in i * self.per..(i + 1) * self.per {
            let v = self.color[k].extend(self.alpha[k]);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        (self.mean(i), (hi - lo).max_element())
    }

    /// The mean of pixel `i`'s rays (colour and coverage; the nearest depth).
    #[inline]
    fn mean(&self, i: usize) -> Pixel {
        let (mut c, mut a, mut d) = (Vec3::ZERO, 0.0f32, f32::INFINITY);
        for k in i * self.per..(i + 1) * self.per {
            c += self.color[k];
            a += self.alpha[k];
            d = d.min(self.depth[k]);
        }
        let inv = 1.0 / self.per as f32;
        Pixel {
            color: c * inv,
            alpha: a * inv,
            depth: d,
            cost: self.cost[i],
        }
    }

    /// The compressed transmittance of traced pixel `i` (probe mode).
    pub fn deep_of(&self, i: usize) -> &[crate::shadow::Knot] {
        &self.deep_knots[self.deep_offsets[i] as usize..self.deep_offsets[i + 1] as usize]
    }
}

/// Largest channel difference of colour and coverage.
fn differ(a: &Pixel, b: &Pixel) -> f32 {
    (a.color - b.color)
        .abs()
        .max_element()
        .max((a.alpha - b.alpha).abs())
}

/// `r` grown by `by` pixels on every side, within the `w × h` image.
fn expand(r: Region, by: u32, w: u32, h: u32) -> Region {
    Region {
        x0: r.x0.saturating_sub(by),
        y0: r.y0.saturating_sub(by),
        x1: (r.x1 + by).min(w),
        y1: (r.y1 + by).min(h),
    }
}

/// The pixels a render of `region` traces: the region and the apron its decisions read
/// (adaptive oversampling: the neighbours; interleaving: the lattice around it).
pub(crate) fn traced_region(s: &Settings, region: Region) -> Region {
    let (w, h) = (s.width, s.height);
    match (&s.interleave, s.antialias) {
        (Some(i), _) => expand(region, i.every, w, h),
        (None, Antialias::Adaptive { .. }) => expand(region, 1, w, h),
        _ => region,
    }
}

/// Z_Buffer_Irrelevant for a logo insert: the full-image mask of pixels to trace
/// (`false` under fully opaque texels), or `None` when nothing is covered.
pub(crate) fn logo_mask(logo: Option<&Logo>, w: u32, h: u32) -> Option<Vec<bool>> {
    let logo = logo?;
    let p = &logo.picture;
    let mut mask = vec![true; (w * h) as usize];
    let mut any = false;
    for ty in 0..p.height {
        for tx in 0..p.width {
            let (x, y) = (logo.x as i64 + tx as i64, logo.y as i64 + ty as i64);
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                continue;
            }
            if p.texels[(ty * p.width + tx) as usize][3] >= 1.0 {
                mask[(y as u32 * w + x as u32) as usize] = false;
                any = true;
            }
        }
    }
    any.then_some(mask)
}

/// A scan run by the pipeline.
pub(crate) type ScanFn<'a> = dyn FnMut(&Scan, &mut FrameStats) -> Result<Samples, RenderError> + 'a;

/// The frame's pixels for `region` from the scans its settings call for, with the logo
/// composited on top.
pub(crate) fn sample_frame(
    settings: &Settings,
    view: &View,
    region: Region,
    logo: Option<&[bool]>,
    scan: &mut ScanFn,
    stats: &mut FrameStats,
) -> Result<Frame, RenderError> {
    let background = Pixel {
        color: settings.background,
        alpha: 0.0,
        depth: f32::INFINITY,
        cost: 0,
    };
    let n = region.pixels() as usize;
    let sampling = match (&settings.interleave, settings.antialias) {
        (Some(il), _) => Sampling::Interleaved(il),
        (None, Antialias::Adaptive { threshold, levels }) => Sampling::Adaptive(threshold, levels),
        (None, Antialias::Jittered { samples }) => {
            Sampling::Once(Pattern::jittered(samples, settings.seed))
        }
        (None, Antialias::Subsample { n }) => Sampling::Once(Pattern::Grid(n)),
        (None, _) => Sampling::Once(Pattern::Centre),
    };
    let mut once = |pattern, stats: &mut FrameStats| {
        scan(
            &Scan {
                region,
                pattern,
                mask: logo,
            },
            stats,
        )
    };
    let planes = match sampling {
        // One pattern of rays everywhere and no logo over it: the frame's planes straight
        // from the scan's samples, in parallel (no estimate per pixel between).
        Sampling::Once(pattern) if settings.logo.is_none() => {
            let s = once(pattern, stats)?;
            Planes::from_pixels(n, |p| s.slot_of(p).map_or(background, |i| s.mean(i)))
        }
        sampling => {
            // (Filled in parallel: 24 bytes a pixel, a serial stretch of every frame
            // otherwise.)
            let mut est = Vec::with_capacity(n);
            est.par_extend(rayon::iter::repeat_n(background, n));
            match sampling {
                Sampling::Interleaved(il) => {
                    interleaved(il, view, region, logo, scan, &mut est, stats)?
                }
                Sampling::Adaptive(threshold, levels) => {
                    adaptive(threshold, levels, view, region, logo, scan, &mut est, stats)?
                }
                Sampling::Once(pattern) => {
                    let s = once(pattern, stats)?;
                    fill(&s, region, &mut est, |_| true);
                }
            }
            if let Some(l) = &settings.logo {
                composite_logo(l, region, &mut est, stats);
            }
            Planes::from_pixels(n, |p| est[p])
        }
    };
    Ok(Frame {
        width: region.width(),
        height: region.height(),
        region,
        color: planes.color,
        alpha: planes.alpha,
        depth: planes.depth,
        cost: planes.cost,
        stats: FrameStats::new("", 0, 0),
    })
}

/// How a frame's rays are placed: by its settings' interleaving or antialiasing.
enum Sampling<'a> {
    /// Interleaved sampling, as the settings give it.
    Interleaved(&'a Interleave),
    /// Adaptive oversampling: its threshold and levels.
    Adaptive(f32, u32),
    /// One pattern of rays in every pixel.
    Once(Pattern),
}

/// A frame's four planes.
struct Planes {
    color: Vec<Vec3>,
    alpha: Vec<f32>,
    depth: Vec<f32>,
    cost: Vec<u32>,
}

impl Planes {
    /// The planes of `n` pixels, pixel `p` being `pixel(p)`: two planes at a time,
    /// each pair written in place in parallel (a pixel is cheap to work out twice; an
    /// unzip into four vectors went through lists of pieces and serial copies).
    fn from_pixels(n: usize, pixel: impl Fn(usize) -> Pixel + Sync) -> Planes {
        let (mut color, mut alpha, mut depth, mut cost) = (vec![], vec![], vec![], vec![]);
        rayon::join(
            || {
                (0..n)
                    .into_par_iter()
                    .map(|p| {
                        let px = pixel(p);
                        (px.color, px.alpha)
                    })
                    .unzip_into_vecs(&mut color, &mut alpha)
            },
            || {
                (0..n)
                    .into_par_iter()
                    .map(|p| {
                        let px = pixel(p);
                        (px.depth, px.cost)
                    })
                    .unzip_into_vecs(&mut depth, &mut cost)
            },
        );
        Planes {
            color,
            alpha,
            depth,
            cost,
        }
    }
}

/// Copy the estimates of the traced pixels of `s` inside `region` for which `keep`
/// holds (it gets the pixel's index in `region`).
fn fill(s: &Samples, region: Region, est: &mut [Pixel], keep: impl Fn(usize) -> bool + Sync) {
    let w = region.width() as usize;
    // Rows in parallel (each pixel is its own).
    est.par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(r, row)| {
            let y = region.y0 + r as u32;
            for (c, e) in row.iter_mut().enumerate() {
                let p = r * w + c;
                if let Some(i) = s.index(region.x0 + c as u32, y) {
                    if keep(p) {
                        *e = s.mean(i);
                    }
                }
            }
        });
}

/// Adaptive oversampling: a centre ray per pixel (and its neighbours); a pixel that
/// differs from a neighbour by more than `threshold` gets a 2×2 grid, and while its rays
/// still differ by more than that, 4×4, … up to `levels`.
#[allow(clippy::too_many_arguments)]
fn adaptive(
    threshold: f32,
    levels: u32,
    view: &View,
    region: Region,
    logo: Option<&[bool]>,
    scan: &mut ScanFn,
    est: &mut [Pixel],
    stats: &mut FrameStats,
) -> Result<(), RenderError> {
    let (w, h) = (view.width, view.height);
    let apron = expand(region, 1, w, h);
    let s0 = scan(
        &Scan {
            region: apron,
            pattern: Pattern::Centre,
            mask: logo,
        },
        stats,
    )?;
    fill(&s0, region, est, |_| true);
    let mut refine = vec![false; (w * h) as usize];
    let mut any = false;
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let Some(i) = s0.index(x, y) else { continue };
            let c = s0.pixel(i).0;
            let near = [
                (x.wrapping_sub(1), y),
                (x + 1, y),
                (x, y.wrapping_sub(1)),
                (x, y + 1),
            ];
            let edge = near.iter().any(|&(nx, ny)| {
                s0.index(nx, ny)
                    .is_some_and(|j| differ(&c, &s0.pixel(j).0) > threshold)
            });
            if edge {
                refine[(y * w + x) as usize] = true;
                any = true;
                stats.refined_pixels += 1;
            }
        }
    }
    for level in 1..=levels {
        if !any {
            break;
        }
        let s = scan(
            &Scan {
                region,
                pattern: Pattern::Grid(1 << level),
                mask: Some(&refine),
            },
            stats,
        )?;
        any = false;
        for y in region.y0..region.y1 {
            for x in region.x0..region.x1 {
                let m = (y * w + x) as usize;
                let Some(i) = s.index(x, y).filter(|_| refine[m]) else {
                    refine[m] = false;
                    continue;
                };
                let p = ((y - region.y0) * region.width() + (x - region.x0)) as usize;
                let (px, spread) = s.pixel(i);
                est[p] = Pixel {
                    cost: est[p].cost.saturating_add(px.cost),
                    depth: est[p].depth.min(px.depth),
                    ..px
                };
                refine[m] = spread > threshold;
                any |= refine[m];
            }
        }
    }
    Ok(())
}

/// Interleaved scanning with interpolation: trace the lattice of every `every`-th pixel
/// (and the last row and column); a lattice cell whose corners differ by more than the
/// threshold, or lie under the logo, is traced in full; the rest is interpolated.
fn interleaved(
    il: &Interleave,
    view: &View,
    region: Region,
    logo: Option<&[bool]>,
    scan: &mut ScanFn,
    est: &mut [Pixel],
    stats: &mut FrameStats,
) -> Result<(), RenderError> {
    let (w, h, k) = (view.width, view.height, il.every);
    let on_x = |x: u32| x.is_multiple_of(k) || x == w - 1;
    let on_y = |y: u32| y.is_multiple_of(k) || y == h - 1;
    let traced = |x: u32, y: u32| logo.is_none_or(|m| m[(y * w + x) as usize]);
    let apron = expand(region, k, w, h);
    let mut lattice = vec![false; (w * h) as usize];
    for y in apron.y0..apron.y1 {
        for x in apron.x0..apron.x1 {
            lattice[(y * w + x) as usize] = on_x(x) && on_y(y) && traced(x, y);
        }
    }
    let s0 = scan(
        &Scan {
            region: apron,
            pattern: Pattern::Centre,
            mask: Some(&lattice),
        },
        stats,
    )?;
    // The lattice cell of a coordinate: its lower and upper lattice lines.
    let cell = |x: u32, n: u32| -> (u32, u32) {
        if x.is_multiple_of(k) || x == n - 1 {
            (x, x)
        } else {
            let a = x - x % k;
            (a, (a + k).min(n - 1))
        }
    };
    let mut refine = vec![false; (w * h) as usize];
    let mut any = false;
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let p = ((y - region.y0) * region.width() + (x - region.x0)) as usize;
            if !traced(x, y) {
                continue;
            }
            let ((xa, xb), (ya, yb)) = (cell(x, w), cell(y, h));
            let corners = [(xa, ya), (xb, ya), (xa, yb), (xb, yb)]
                .map(|(cx, cy)| s0.index(cx, cy).map(|i| s0.pixel(i).0));
            let known: Option<Vec<Pixel>> = corners.iter().copied().collect();
            let smooth = known.as_ref().is_some_and(|c| {
                c.iter()
                    .all(|a| c.iter().all(|b| differ(a, b) <= il.threshold))
            });
            match known {
                Some(c) if smooth => {
                    let fx = if xb > xa {
                        (x - xa) as f32 / (xb - xa) as f32
                    } else {
                        0.0
                    };
                    let fy = if yb > ya {
                        (y - ya) as f32 / (yb - ya) as f32
                    } else {
                        0.0
                    };
                    let lerp = |a: f32, b: f32, f: f32| a + (b - a) * f;
                    let top_c = c[0].color + (c[1].color - c[0].color) * fx;
                    let bot_c = c[2].color + (c[3].color - c[2].color) * fx;
                    let top_a = lerp(c[0].alpha, c[1].alpha, fx);
                    let bot_a = lerp(c[2].alpha, c[3].alpha, fx);
                    let nearest = c[usize::from(fx >= 0.5) + 2 * usize::from(fy >= 0.5)];
                    let lattice_pixel = xa == x && ya == y;
                    est[p] = Pixel {
                        color: top_c + (bot_c - top_c) * fy,
                        alpha: lerp(top_a, bot_a, fy),
                        depth: nearest.depth,
                        cost: if lattice_pixel { c[0].cost } else { 0 },
                    };
                    if !lattice_pixel {
                        stats.pixels_interpolated += 1;
                    }
                }
                _ => {
                    refine[(y * w + x) as usize] = !(on_x(x) && on_y(y));
                    any |= refine[(y * w + x) as usize];
                    if let Some(i) = s0.index(x, y) {
                        est[p] = s0.pixel(i).0;
                    }
                }
            }
        }
    }
    if any {
        let s1 = scan(
            &Scan {
                region,
                pattern: Pattern::Centre,
                mask: Some(&refine),
            },
            stats,
        )?;
        fill(&s1, region, est, |_| true);
    }
    Ok(())
}

/// Composite the logo over the finished pixels (straight alpha, linear colour).
fn composite_logo(logo: &Logo, region: Region, est: &mut [Pixel], stats: &mut FrameStats) {
    let p = &logo.picture;
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let (tx, ty) = (x as i64 - logo.x as i64, y as i64 - logo.y as i64);
            if tx < 0 || ty < 0 || tx >= p.width as i64 || ty >= p.height as i64 {
                continue;
            }
            let t = p.texels[(ty as u32 * p.width + tx as u32) as usize];
            let a = t[3].clamp(0.0, 1.0);
            if a <= 0.0 {
                continue;
            }
            let e = &mut est[((y - region.y0) * region.width() + (x - region.x0)) as usize];
            e.color = Vec3::new(t[0], t[1], t[2]) * a + e.color * (1.0 - a);
            e.alpha = a + e.alpha * (1.0 - a);
            if a >= 1.0 {
                stats.logo_pixels += 1;
            }
        }
    }
}
