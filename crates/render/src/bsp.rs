//! The BSP tree of a block (paper §3.5): a 2-D subdivision of the block's slab into
//! regions that are *empty* (every value the block can reconstruct there falls into one
//! invisible classification cell) and regions that hold data. The occupancy of the
//! block's slices is combined (the paper's binary OR of the two slices), the tree splits
//! the rectangle at its centre, alternately vertically and horizontally, until a region
//! is empty, the maximum depth is reached or the region is too small. Rays skip the
//! voxel reads of samples in empty regions; their cell is known without reading.

use crate::prepare::PreparedVolume;
use crate::window::Window;
use brewster_math::Vec4;
use rayon::prelude::*;

/// Deepest split.
const MAX_DEPTH: u32 = 16;
/// Regions of at most this many cells per side are not split further.
const MIN_SIZE: u32 = 4;

/// A node's rectangle of 2-D cells `[x0, x1) × [y0, y1)`; cell `(i, j)` is the column
/// between voxel columns `i, i+1` and `j, j+1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

#[derive(Clone, Copy, Debug)]
enum Node {
    /// A region: `Some(cell)` when every value in it classifies to that invisible cell;
    /// `list` numbers the leaf for the object lists of [`Bsp::attach`].
    Leaf {
        rect: Rect,
        empty: Option<u32>,
        list: u32,
    },
    /// Children `left` (the lower or left half) and `right`, split on `axis` (0 = x) at
    /// `at`.
    Split {
        axis: u8,
        at: u32,
        left: u32,
        right: u32,
    },
}

/// One block's tree.
#[derive(Debug)]
pub(crate) struct Bsp {
    nodes: Vec<Node>,
    /// Cells per axis.
    cells: [u32; 2],
    /// Number of leaves.
    leaves: u32,
    /// Per 2-D cell: the invisible classification cell of its leaf if the leaf is empty,
    /// or `u32::MAX`. The per-sample question "is this sample in empty space?" is one
    /// read here; the leaves give the rectangles that samples are skipped across. (A
    /// uniform cell inside a leaf that holds data is not empty space here: such cells lie
    /// scattered along tissue edges, where a skip would cover one or two samples at
    /// several times the cost of reading them.)
    uniform: Vec<u32>,
    /// One bit per 2-D cell (as `uniform` is indexed), set where `uniform` names a cell:
    /// the lean loop asks this of every sample it gathers, and 5 KB for a 181 × 217
    /// block stay in the L1 cache where `uniform`'s 157 KB do not.
    empty_bits: Vec<u64>,
    /// Per 2-D cell: the node index of the leaf holding it (a point's leaf is one read,
    /// not a descent, each time a ray starts skipping).
    leaf_of: Vec<u32>,
    /// Per invisible value cell: which of the block's lower corners have all eight
    /// voxels in it ([`CornerMask`]), for the cells that have such corners.
    invisible: Vec<(u32, CornerMask)>,
    /// Per 2-D cell, the least and greatest value any sample in it can reconstruct
    /// (widened by a few ulps), for projections' skipping; empty unless asked for.
    ranges: Vec<[f32; 2]>,
}

/// One bit per lower corner `(i, j, k)` of a block's samples (rows of x, `k` from the
/// block's first slice): set where all eight voxels around the corner fall into one
/// invisible value cell, widened as the tree's cells are, so every trilinear value
/// there does too. In such a cell the lean loop knows a sample's cell without reading
/// its voxels. Finer than the tree's leaves, which are columns through the whole block:
/// inside a head, most samples of invisible tissue lie beside visible voxels in some
/// slice of the block but not around their own corner.
#[derive(Debug)]
pub(crate) struct CornerMask {
    /// Words per row (a row of x corners starts at a word).
    row: usize,
    /// Rows per slice.
    rows: usize,
    bits: Vec<u64>,
}

impl CornerMask {
    /// Whether lower corner `(i, j, k)` (`k` absolute, in the block from `z0`) is marked.
    #[inline(always)]
    pub fn has(&self, i: u32, j: u32, k: usize, z0: usize) -> bool {
        let at = (j as usize + self.rows * (k - z0)) * self.row + (i as usize >> 6);
        self.bits.get(at).is_some_and(|w| w >> (i & 63) & 1 != 0)
    }

    /// The corners of slices `z0 .. z1` (those the block's samples use) whose voxels in
    /// `w` all fall into cell `[lo, hi)` after widening; `None` when no corner does.
    ///
    /// `big` bounds the magnitude of the block's values (NaN aside).
    fn build(
        w: &Window,
        dims: [usize; 3],
        (z0, z1): (usize, usize),
        (lo, hi): (Option<f32>, Option<f32>),
        big: f32,
    ) -> Option<CornerMask> {
        let [nx, ny, _] = dims;
        let row = nx.div_ceil(64);
        let slice = |z: usize| &w.data[(z - w.z0) * nx * ny..(z - w.z0 + 1) * nx * ny];
        // Widened by a millionth of the largest magnitude in the block: more than the few
        // ulps of its corners' largest by which a trilinear blend's rounding can leave
        // their range. A voxel is in if its value widened both ways passes `cell`'s test
        // (`lo <= v`, not `hi <= v`), so a NaN is in exactly where `cell` puts a NaN
        // blend; a corner is marked if its eight voxels are in.
        //
        // Four voxels at a time, an unbounded end as an infinite edge: the same answers
        // but for a NaN below an unbounded cell, which is then out (a corner left
        // unmarked is only read).
        let d = big * 1e-6 + 1e-30;
        let (lo4, hi4) = (
            Vec4::splat(lo.unwrap_or(f32::NEG_INFINITY)),
            Vec4::splat(hi.unwrap_or(f32::INFINITY)),
        );
        let d4 = Vec4::splat(d);
        let bits = |r: &[f32]| -> u64 {
            let mut b = 0u64;
            let mut quads = r.chunks_exact(4);
            for (q, v) in quads.by_ref().enumerate() {
                let v = Vec4::from_slice(v);
                let m = lo4.cmple(v - d4) & !hi4.cmple(v + d4);
                b |= (m.bitmask() as u64) << (4 * q);
            }
            let at = r.len() - quads.remainder().len();
            for (x, &v) in quads.remainder().iter().enumerate() {
                let m = lo4.x <= v - d && above(hi4.x, v + d);
                b |= (m as u64) << (at + x);
            }
            b
        };
        // Voxel rows as bits, then per corner row the AND of its four voxel rows and of
        // each bit with the next (x and x + 1); bits past a row's end stay clear.
        let plane = ny * row;
        let mut voxels = vec![0u64; (z1 - z0 + 1) * plane];
        voxels
            .par_chunks_mut(plane)
            .enumerate()
            .for_each(|(z, out)| {
                for (words, r) in out.chunks_mut(row).zip(slice(z0 + z).chunks(nx)) {
                    for (m, o) in words.iter_mut().enumerate() {
                        *o = bits(&r[64 * m..r.len().min(64 * m + 64)]);
                    }
                }
            });
        let rows = ny - 1;
        let mut corners = vec![0u64; (z1 - z0) * rows * row];
        corners
            .par_chunks_mut(rows * row)
            .enumerate()
            .for_each(|(k, out)| {
                let (a, b) = (
                    &voxels[k * plane..(k + 1) * plane],
                    &voxels[(k + 1) * plane..(k + 2) * plane],
                );
                for (j, words) in out.chunks_mut(row).enumerate() {
                    let (p, q) = (j * row, (j + 1) * row);
                    let all = |m: usize| a[p + m] & a[q + m] & b[p + m] & b[q + m];
                    for (m, o) in words.iter_mut().enumerate() {
                        let next = if m + 1 < row { all(m + 1) << 63 } else { 0 };
                        *o = all(m) & (all(m) >> 1 | next);
                    }
                }
            });
        corners.iter().any(|&b| b != 0).then_some(CornerMask {
            row,
            rows,
            bits: corners,
        })
    }
}

/// The geometric objects attached to a block's BSP leaves (the paper's object lists,
/// split with the tree): per leaf, the ids of the objects whose bounds overlap its region,
/// plus the objects reaching outside the volume's cross-section. Ids are the caller's
/// (surfaces as they are, cutting objects with [`CUT_ID`] set). Rebuilt per frame, since
/// objects move while the volume and its tree stay.
#[derive(Debug, Default)]
pub(crate) struct LeafLists {
    leaves: Vec<Vec<u32>>,
    pub outside: Vec<u32>,
}

/// Marks a cutting object's id in a [`LeafLists`] entry.
pub(crate) const CUT_ID: u32 = 1 << 31;

/// `!(e <= v)`: `e` above `v`, or either NaN (`cell`'s count leaves such an edge out).
#[inline]
fn above(e: f32, v: f32) -> bool {
    matches!(e.partial_cmp(&v), Some(std::cmp::Ordering::Greater) | None)
}

/// The column cell of index-space coordinate `x` along an axis of `n` voxels.
#[inline]
pub(crate) fn cell_of(x: f32, n: usize) -> u32 {
    // Below 0 (and NaN) is cell 0; the last cell is n − 2.
    let top = (n as i32 - 2).max(0);
    let x = x.max(0.0).min(top as f32);
    // SAFETY: `x` is finite and in [0, top]: the conversion is exact (without `as`'s
    // checks for NaN and overflow; this runs twice per sample).
    unsafe { x.to_int_unchecked::<i32>() as u32 }
}

impl Bsp {
    /// Build the tree for slices `z0 ..= z1` (the block), reading them from `w`.
    ///
    /// With `corners` (a block whose samples the lean loop takes: trilinear values of
    /// plain value cells), also the [`CornerMask`] of each invisible value cell.
    pub fn build(
        vol: &PreparedVolume,
        w: &Window,
        (z0, z1): (usize, usize),
        corners: bool,
        ranges: bool,
    ) -> Bsp {
        let [nx, ny, nz] = vol.info.dims;
        let (cx, cy) = ((nx.max(2) - 1) as u32, (ny.max(2) - 1) as u32);
        // Per voxel column: min and max over the block's slices (values or labels; the
        // values too, for projections, where the labels are what classify).
        let n = nx * ny;
        let columns = |src: &[f32]| {
            // Rows of voxel columns in parallel (each row is independent; the result does
            // not depend on the split).
            let mut lo = vec![f32::INFINITY; n];
            let mut hi = vec![f32::NEG_INFINITY; n];
            lo.par_chunks_mut(nx)
                .zip(hi.par_chunks_mut(nx))
                .enumerate()
                .for_each(|(j, (lo, hi))| {
                    for z in z0..=z1 {
                        let s = &src[(z - w.z0) * n + j * nx..(z - w.z0) * n + (j + 1) * nx];
                        for i in 0..nx {
                            lo[i] = lo[i].min(s[i]);
                            hi[i] = hi[i].max(s[i]);
                        }
                    }
                });
            (lo, hi)
        };
        let (lo, hi) = columns(w.labels.as_ref().unwrap_or(&w.data));
        let values = match (&w.labels, ranges) {
            (Some(_), true) => Some(columns(&w.data)),
            _ => None,
        };
        let (vlo, vhi) = values.as_ref().map_or((&lo, &hi), |(a, b)| (a, b));
        // Per 2-D cell: the single invisible cell all its values fall into, if any, and
        // the range of its values where projections want it.
        let plain = !vol.class.is_labels() && w.labels.is_none();
        let mut uniform = vec![u32::MAX; (cx * cy) as usize];
        let mut range = vec![[0.0f32; 2]; uniform.len()];
        uniform
            .par_chunks_mut(cx as usize)
            .zip(range.par_chunks_mut(cx as usize))
            .enumerate()
            .for_each(|(j, (row, range_row))| {
                for (i, slot) in row.iter_mut().enumerate() {
                    let cols = [
                        (i, j),
                        ((i + 1).min(nx - 1), j),
                        (i, (j + 1).min(ny - 1)),
                        ((i + 1).min(nx - 1), (j + 1).min(ny - 1)),
                    ];
                    let (mut a, mut b) = (f32::INFINITY, f32::NEG_INFINITY);
                    for (x, y) in cols {
                        a = a.min(lo[x + nx * y]);
                        b = b.max(hi[x + nx * y]);
                    }
                    let (ca, same) = if vol.class.is_labels() || vol.has_labels {
                        // Nearest labels: the region is uniform only if every label is equal.
                        (vol.class.cell(a), a == b)
                    } else {
                        // Widen by a few ulps: a trilinear blend may round just outside its
                        // corners.
                        let (a, b) = (a - a.abs() * 1e-6 - 1e-30, b + b.abs() * 1e-6 + 1e-30);
                        let ca = vol.class.cell(a);
                        (ca, ca == vol.class.cell(b))
                    };
                    if same && vol.cell(ca).sigma <= 0.0 {
                        *slot = ca;
                    }
                    let (mut va, mut vb) = (f32::INFINITY, f32::NEG_INFINITY);
                    for (x, y) in cols {
                        va = va.min(vlo[x + nx * y]);
                        vb = vb.max(vhi[x + nx * y]);
                    }
                    // (Relative widening only: a blend of equal values is that value, and
                    // a blend of zeros zero.)
                    range_row[i] = [va - va.abs() * 1e-6, vb + vb.abs() * 1e-6];
                }
            });
        let mut t = Bsp {
            nodes: Vec::new(),
            cells: [cx, cy],
            leaves: 0,
            uniform: Vec::new(),
            empty_bits: Vec::new(),
            leaf_of: Vec::new(),
            invisible: Vec::new(),
            ranges: if ranges { range } else { Vec::new() },
        };
        t.split(
            &uniform,
            Rect {
                x0: 0,
                y0: 0,
                x1: cx,
                y1: cy,
            },
            0,
        );
        t.uniform = uniform;
        let mut leaf_of = vec![0u32; t.uniform.len()];
        for (i, n) in t.nodes.iter().enumerate() {
            if let Node::Leaf { rect, .. } = n {
                for y in rect.y0..rect.y1 {
                    let row = (y * cx) as usize;
                    leaf_of[row + rect.x0 as usize..row + rect.x1 as usize].fill(i as u32);
                }
            }
        }
        let mut empty_bits = vec![0u64; t.uniform.len().div_ceil(64)];
        for (i, (u, &leaf)) in t.uniform.iter_mut().zip(&leaf_of).enumerate() {
            if let Node::Leaf { empty: None, .. } = t.nodes[leaf as usize] {
                *u = u32::MAX;
            }
            if *u != u32::MAX {
                empty_bits[i / 64] |= 1 << (i % 64);
            }
        }
        t.leaf_of = leaf_of;
        t.empty_bits = empty_bits;
        // (The columns' least and greatest values bound the block's magnitudes.)
        let big = lo.iter().chain(&hi).fold(0.0f32, |m, v| m.max(v.abs()));
        if corners && plain && nx >= 2 && ny >= 2 && nz >= 2 && z1 > z0 {
            // (Bounds exist for every value cell but the one past the last edge.)
            t.invisible = (0..=vol.class.edges().len() as u32)
                .filter(|&c| vol.cell(c).sigma <= 0.0)
                .filter_map(|c| {
                    let b = vol.class.bounds(c)?;
                    Some((c, CornerMask::build(w, vol.info.dims, (z0, z1), b, big)?))
                })
                .collect();
        }
        t
    }

    /// Whether the block has any [`CornerMask`] (only plain value cells get them: no
    /// label table, no label volume).
    #[inline]
    pub fn has_corner_masks(&self) -> bool {
        !self.invisible.is_empty()
    }

    /// The invisible value cell whose [`CornerMask`] marks lower corner `(i, j, k)` (`k`
    /// absolute, in the block from `z0`), if one does.
    #[inline]
    pub fn invisible_at(&self, i: u32, j: u32, k: usize, z0: usize) -> Option<u32> {
        self.invisible
            .iter()
            .find(|(_, m)| m.has(i, j, k, z0))
            .map(|(c, _)| *c)
    }

    /// The corners of the block whose voxels all fall into invisible value cell `cell`,
    /// if the tree was built with them and any do.
    #[inline]
    pub fn invisible_corners(&self, cell: u32) -> Option<&CornerMask> {
        self.invisible
            .iter()
            .find(|(c, _)| *c == cell)
            .map(|(_, m)| m)
    }

    /// The least and greatest value a sample around `(qx, qy)` can have, where the tree
    /// was built with ranges.
    #[inline]
    pub fn range_at(&self, qx: f32, qy: f32, dims: [usize; 3]) -> Option<[f32; 2]> {
        let (x, y) = (cell_of(qx, dims[0]), cell_of(qy, dims[1]));
        self.ranges.get((x + y * self.cells[0]) as usize).copied()
    }

    /// The invisible cell every value around `(qx, qy)` falls into, if its leaf is empty.
    #[inline]
    pub fn empty_at(&self, qx: f32, qy: f32, dims: [usize; 3]) -> Option<u32> {
        let (x, y) = (cell_of(qx, dims[0]), cell_of(qy, dims[1]));
        let e = self.uniform[(x + y * self.cells[0]) as usize];
        (e != u32::MAX).then_some(e)
    }

    /// Whether the 2-D cell of lower corner `(i, j)` — a sample's lattice corner, which
    /// is exactly the cell [`Self::empty_at`] finds for it — lies in an empty leaf.
    #[inline(always)]
    pub fn empty_corner(&self, i: u32, j: u32) -> bool {
        let c = (i + j * self.cells[0]) as usize;
        self.empty_bits[c / 64] & (1 << (c % 64)) != 0
    }

    /// [`Self::empty_corner`] for eight lower corners (`i[l]`, `j[l]`, each in its
    /// axis's range), as bits: lane `l` in bit `l`.
    #[inline(always)]
    pub fn empty_corners8(&self, i: &[u32; 8], j: &[u32; 8]) -> u32 {
        let mut bits = 0;
        for l in 0..8 {
            bits |= u32::from(self.empty_corner(i[l], j[l])) << l;
        }
        bits
    }

    /// The rectangle of 2-D cells around `(qx, qy)` in which every cell is the empty
    /// `cell` (where [`Self::empty_at`] answers `cell`): its leaf's.
    pub fn empty_rect(&self, qx: f32, qy: f32, dims: [usize; 3], cell: u32) -> Rect {
        let (rect, empty) = self.leaf(qx, qy, dims);
        debug_assert_eq!(empty, Some(cell), "empty_rect outside an empty leaf");
        rect
    }

    /// Build the subtree for `r`, returning its node index.
    fn split(&mut self, uniform: &[u32], r: Rect, depth: u32) -> u32 {
        let cx = self.cells[0];
        let first = uniform[(r.x0 + r.y0 * cx) as usize];
        let all_same = first != u32::MAX
            && (r.y0..r.y1).all(|y| (r.x0..r.x1).all(|x| uniform[(x + y * cx) as usize] == first));
        let me = self.nodes.len() as u32;
        let (w, h) = (r.x1 - r.x0, r.y1 - r.y0);
        if all_same || depth >= MAX_DEPTH || (w <= MIN_SIZE && h <= MIN_SIZE) {
            self.nodes.push(Node::Leaf {
                rect: r,
                empty: all_same.then_some(first),
                list: self.leaves,
            });
            self.leaves += 1;
            return me;
        }
        // Alternate the split direction; fall back to the other axis when one is too thin.
        let axis = if (depth.is_multiple_of(2) && w > MIN_SIZE) || h <= MIN_SIZE {
            0u8
        } else {
            1u8
        };
        let at = if axis == 0 {
            r.x0 + w / 2
        } else {
            r.y0 + h / 2
        };
        self.nodes.push(Node::Split {
            axis,
            at,
            left: 0,
            right: 0,
        });
        let (a, b) = if axis == 0 {
            (Rect { x1: at, ..r }, Rect { x0: at, ..r })
        } else {
            (Rect { y1: at, ..r }, Rect { y0: at, ..r })
        };
        let left = self.split(uniform, a, depth + 1);
        let right = self.split(uniform, b, depth + 1);
        self.nodes[me as usize] = Node::Split {
            axis,
            at,
            left,
            right,
        };
        me
    }

    /// The leaf holding index-space point `(qx, qy)`: its rectangle and, if empty, its
    /// cell.
    #[inline]
    pub fn leaf(&self, qx: f32, qy: f32, dims: [usize; 3]) -> (Rect, Option<u32>) {
        let (x, y) = (cell_of(qx, dims[0]), cell_of(qy, dims[1]));
        match self.nodes[self.leaf_of[(x + y * self.cells[0]) as usize] as usize] {
            Node::Leaf { rect, empty, .. } => (rect, empty),
            Node::Split { .. } => unreachable!("leaf_of names leaves only"),
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Attach objects to the leaves their index-space cross-section `[x0, x1] × [y0, y1]`
    /// overlaps; `inside` says the object lies wholly within the volume box (the others
    /// are always candidates: a ray may meet them where the tree does not reach).
    pub fn attach(&self, objects: &[(u32, [f32; 4], bool)], dims: [usize; 3]) -> LeafLists {
        let mut l = LeafLists {
            leaves: vec![Vec::new(); self.leaves as usize],
            outside: Vec::new(),
        };
        for &(id, [x0, y0, x1, y1], inside) in objects {
            if !inside {
                l.outside.push(id);
                continue;
            }
            let (c0, c1) = (
                [cell_of(x0, dims[0]), cell_of(y0, dims[1])],
                [cell_of(x1, dims[0]), cell_of(y1, dims[1])],
            );
            let mut stack = vec![0u32];
            while let Some(i) = stack.pop() {
                match self.nodes[i as usize] {
                    Node::Leaf { list, .. } => l.leaves[list as usize].push(id),
                    Node::Split {
                        axis,
                        at,
                        left,
                        right,
                    } => {
                        let a = axis as usize;
                        if c0[a] < at {
                            stack.push(left);
                        }
                        if c1[a] >= at {
                            stack.push(right);
                        }
                    }
                }
            }
        }
        l
    }

    /// The ids of the objects attached to every leaf the ray `q0 + dq·t` crosses for `t`
    /// in `[t0, t1]` (index space), front to back, plus those outside; unsorted, may repeat.
    pub fn objects_along(
        &self,
        lists: &LeafLists,
        q0: [f32; 2],
        dq: [f32; 2],
        t0: f32,
        t1: f32,
        out: &mut Vec<u32>,
    ) {
        out.extend_from_slice(&lists.outside);
        let mut stack = vec![(0u32, t0, t1)];
        while let Some((i, a, b)) = stack.pop() {
            match self.nodes[i as usize] {
                Node::Leaf { list, .. } => out.extend_from_slice(&lists.leaves[list as usize]),
                Node::Split {
                    axis,
                    at,
                    left,
                    right,
                } => {
                    let ax = axis as usize;
                    let (o, d, c) = (q0[ax], dq[ax], at as f32);
                    let side = |t: f32| if o + d * t < c { left } else { right };
                    let tc = if d != 0.0 { (c - o) / d } else { f32::NAN };
                    if tc > a && tc < b {
                        // Overlap the halves a little: rounding near the split line must
                        // not lose the leaf on either side.
                        let pad = 1e-4 * (tc.abs() + 1.0);
                        stack.push((side(b), (tc - pad).max(a), b));
                        stack.push((side(a), a, (tc + pad).min(b)));
                    } else {
                        // Both ends on one side (or on the plane): visit both when unsure.
                        let (sa, sb) = (side(a), side(b));
                        stack.push((sa, a, b));
                        if sb != sa {
                            stack.push((sb, a, b));
                        }
                    }
                }
            }
        }
    }

    /// Memory held by the tree.
    pub fn bytes(&self) -> u64 {
        let masks: usize = self.invisible.iter().map(|(_, m)| m.bits.len() * 8).sum();
        (self.nodes.len() * std::mem::size_of::<Node>()
            + self.uniform.len() * 8
            + self.empty_bits.len() * 8
            + self.ranges.len() * 8
            + masks) as u64
    }
}

impl Rect {
    /// The ray parameter at which index-space `q0 + dq · t` leaves this rectangle's cells
    /// (∞ if never; the outermost cells reach to infinity, as [`cell_of`] clamps).
    #[inline]
    pub fn exit(&self, q0: [f32; 2], dq: [f32; 2], dims: [usize; 3]) -> f32 {
        let axis = |c0: u32, c1: u32, n: usize, q0: f32, dq: f32| {
            let last = (n as i32 - 1).max(1) as u32;
            let lo = if c0 == 0 {
                f32::NEG_INFINITY
            } else {
                c0 as f32
            };
            let hi = if c1 >= last { f32::INFINITY } else { c1 as f32 };
            crate::lattice::exit_1d(lo, hi, q0, dq)
        };
        axis(self.x0, self.x1, dims[0], q0[0], dq[0])
            .min(axis(self.y0, self.y1, dims[1], q0[1], dq[1]))
    }

    /// True when index-space `(qx, qy)` falls into this rectangle's cells.
    #[inline]
    pub fn contains(&self, qx: f32, qy: f32, dims: [usize; 3]) -> bool {
        let (x, y) = (cell_of(qx, dims[0]), cell_of(qy, dims[1]));
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use brewster_math::Vec3;
    use proptest::prelude::*;

    /// A volume of `dims` with blobs of low values among high ones (plus noise of
    /// amplitude `noise`), classified as invisible below 30 and visible above, and all
    /// its slices.
    fn volume(dims: [usize; 3], seed: u32, noise: f32) -> (PreparedVolume, Window) {
        let [nx, ny, _] = dims;
        let n = dims.iter().product::<usize>();
        let data: Vec<f32> = (0..n)
            .map(|i| {
                let (x, y, z) = (
                    (i % nx) as f32,
                    ((i / nx) % ny) as f32,
                    (i / (nx * ny)) as f32,
                );
                let r = brewster_math::hash::uniform(seed as u64, 0, i as u64, 7, 0);
                50.0 + 45.0 * (0.5 * x + seed as f32).sin() * (0.4 * y).cos() * (0.3 * z).sin()
                    + noise * (r - 0.5)
            })
            .collect();
        crate::sample::tests::prepared(dims, Vec3::ONE, data)
    }

    proptest! {
        /// The bit the lean loop asks of each sample says what the per-cell table says:
        /// a corner's 2-D cell is empty exactly where [`Bsp::empty_at`] finds an empty
        /// leaf's cell for a point in it.
        #[test]
        fn the_empty_bits_match_the_empty_leaves(
            nx in 2usize..80, ny in 2usize..12, nz in 2usize..6, seed in 0u32..1000,
            noise in prop::sample::select(vec![0.0f32, 4.0, 30.0]),
        ) {
            let (v, w) = volume([nx, ny, nz], seed, noise);
            let tree = Bsp::build(&v, &w, (0, nz - 1), false, false);
            let mut empty = 0;
            // (Lower corners, one per 2-D cell: 0 ..= n − 2 on each axis.)
            for j in 0..ny as u32 - 1 {
                for i in 0..nx as u32 - 1 {
                    let leaf = tree.empty_at(i as f32 + 0.25, j as f32 + 0.75, [nx, ny, nz]);
                    prop_assert_eq!(tree.empty_corner(i, j), leaf.is_some(), "cell {:?}", (i, j));
                    empty += usize::from(leaf.is_some());
                }
            }
            prop_assert_eq!(tree.empty_bits.iter().map(|b| b.count_ones() as usize).sum::<usize>(), empty);
            // Eight at a time, the same answers.
            let corners: Vec<(u32, u32)> =
                (0..ny as u32 - 1).flat_map(|j| (0..nx as u32 - 1).map(move |i| (i, j))).collect();
            for eight in corners.chunks(8).filter(|c| c.len() == 8) {
                let i: [u32; 8] = std::array::from_fn(|l| eight[l].0);
                let j: [u32; 8] = std::array::from_fn(|l| eight[l].1);
                let one_by_one = (0..8).fold(0, |b, l| b | u32::from(tree.empty_corner(i[l], j[l])) << l);
                prop_assert_eq!(tree.empty_corners8(&i, &j), one_by_one);
            }
        }
    }

    proptest! {
        /// A block's corner mask marks a corner exactly when its eight voxels, widened,
        /// fall into the invisible cell, and every trilinear value around a marked
        /// corner does fall into it (what lets the lean loop skip the read).
        #[test]
        fn a_marked_corner_holds_only_values_of_its_cell(
            nx in 2usize..40, ny in 2usize..12, nz in 2usize..12, seed in 0u32..1000,
            noise in prop::sample::select(vec![0.0f32, 4.0, 30.0]),
            z0 in 0usize..6, thick in 1usize..8,
        ) {
            let (v, w) = volume([nx, ny, nz], seed, noise);
            let z0 = z0.min(nz - 2);
            let z1 = (z0 + thick).min(nz - 1);
            let tree = Bsp::build(&v, &w, (z0, z1), true, false);
            let cell = v.class.cell(0.0);
            prop_assert!(v.cell(cell).sigma <= 0.0, "the low cell is invisible");
            let (lo, hi) = v.class.bounds(cell).expect("a value cell");
            let mask = tree.invisible_corners(cell);
            let at = |x: usize, y: usize, z: usize| w.data[x + nx * (y + ny * z)];
            let big = w.data[z0 * nx * ny..(z1 + 1) * nx * ny]
                .iter()
                .fold(0.0f32, |m, v| m.max(v.abs()));
            let d = big * 1e-6 + 1e-30;
            let mut marked = 0;
            for k in z0..z1 {
                for j in 0..ny - 1 {
                    for i in 0..nx - 1 {
                        let vs = (0..8).map(|c| at(i + (c & 1), j + (c >> 1 & 1), k + (c >> 2)));
                        let (a, b) = vs.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
                            (a.min(v), b.max(v))
                        });
                        let inside = lo.is_none_or(|e| e <= a - d) && hi.is_none_or(|e| above(e, b + d));
                        let has = mask.is_some_and(|m| m.has(i as u32, j as u32, k, z0));
                        prop_assert_eq!(has, inside, "corner {:?}", (i, j, k));
                        if !has {
                            continue;
                        }
                        marked += 1;
                        for f in [0.0f32, 0.5, 1.0, 0.123, 0.999] {
                            let q = Vec3::new(i as f32 + f, j as f32 + 1.0 - f, k as f32 + f * f);
                            let value = v.trilinear(&w.data, 0, q);
                            prop_assert_eq!(v.class.cell(value), cell, "at {:?}: {}", q, value);
                        }
                    }
                }
            }
            prop_assert_eq!(mask.is_some(), marked > 0);
        }
    }
}
