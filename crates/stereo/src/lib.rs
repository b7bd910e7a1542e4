//! Stereoscopic visualisation (paper §4 and §5; DESIGN §4).
//!
//! [`StereoSystem`] holds the physical viewing measures (eye distance, viewing distance,
//! screen width, object distance, in any one unit) and turns a mono [`View`] into the two
//! field cameras of eqs. 8–18: eyes shifted symmetrically along screen x, the scene moved
//! by the depth offset, a shared screen plane — parallel axes and asymmetric frusta,
//! never toed-in. `display.rs` combines two rendered fields into the display formats.
//! Everything here is a pure function of its inputs.

pub mod display;
mod rig;

pub use brewster_math::View;
pub use rig::{Field, Limit, StereoError, StereoSystem};
