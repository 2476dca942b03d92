//! The `lhgd` lab: offline tooling around the engine — assets, scene views,
//! physics (rapier) and the dataset made with it.
//! rapier lives in this crate only (ARCHITECTURE.md).

pub mod awkward;
pub mod cmd;
pub mod dataset;
pub mod judge;
pub mod physics;
pub mod plot;
pub mod render;
pub mod table;
pub mod train;
