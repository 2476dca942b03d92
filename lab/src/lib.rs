//! The `lhgd` lab: offline tooling around the engine (assets, scene views;
//! later dataset synthesis with rapier, training, evaluation and plots).
//! rapier lives in this crate only (ARCHITECTURE.md).

pub mod cmd;
pub mod render;
pub mod table;
