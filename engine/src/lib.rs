//! lhgd-engine: everything goal-pose inference needs, and no I/O policy.
//!
//! - [`geometry`]: the one math alias module (f32, glam via parry) and SO(3)/SE(3) maps.
//! - [`scene`]: procedural mugs and racks, their files, solids, voxels, the success test.

pub mod completion;
pub mod estimate;
pub mod gdc;
pub mod geometry;
pub mod igso3;
pub mod language;
pub mod model;
pub mod pipeline;
pub mod scene;
pub mod schedule;
