//! The window of resident slices (Block_and_Bucket_Management's memory): the slices a
//! block's samples and gradients read, as floats, and what loading them cost.

use crate::RenderError;
use brewster_scene::SliceSource;

/// Resident slices `z0 ..= z1` of the volume (and label volume), as floats.
#[derive(Clone, Debug, Default)]
pub(crate) struct Window {
    pub z0: usize,
    pub z1: usize,
    pub data: Vec<f32>,
    pub labels: Option<Vec<f32>>,
}

impl Window {
    /// Number of resident slices.
    pub fn slices(&self) -> usize {
        if self.data.is_empty() {
            0
        } else {
            self.z1 - self.z0 + 1
        }
    }
}

/// Keeps the window of resident slices and counts what was loaded.
#[derive(Debug, Default)]
pub(crate) struct Resident {
    pub window: Window,
    pub slices_read: u64,
    pub peak_slices: usize,
}

impl Resident {
    /// Make slices `z0 ..= z1` resident, keeping those already held.
    pub fn load(
        &mut self,
        source: &dyn SliceSource,
        labels: Option<&dyn SliceSource>,
        z0: usize,
        z1: usize,
    ) -> Result<(), RenderError> {
        let w = &self.window;
        if !w.data.is_empty() && w.z0 == z0 && w.z1 == z1 {
            return Ok(());
        }
        let n = source.info().slice_len();
        let read = |src: &dyn SliceSource,
                    old: Option<&Vec<f32>>,
                    count: &mut u64|
         -> Result<Vec<f32>, RenderError> {
            let mut out = Vec::with_capacity(n * (z1 - z0 + 1));
            for k in z0..=z1 {
                match old {
                    Some(o) if !o.is_empty() && k >= w.z0 && k <= w.z1 => {
                        let at = (k - w.z0) * n;
                        out.extend_from_slice(&o[at..at + n]);
                    }
                    _ => {
                        src.read_slice(k, &mut out)?;
                        *count += 1;
                    }
                }
            }
            Ok(out)
        };
        let mut count = 0;
        let data = read(source, Some(&w.data), &mut count)?;
        let lab = match labels {
            Some(l) => Some(read(l, w.labels.as_ref(), &mut count)?),
            None => None,
        };
        // Free the old window before counting the new one as resident.
        self.window = Window {
            z0,
            z1,
            data,
            labels: lab,
        };
        self.slices_read += count;
        self.peak_slices = self.peak_slices.max(self.window.slices());
        Ok(())
    }
}
