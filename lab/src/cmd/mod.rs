//! One module per `lhgd` subcommand.

pub mod assets;
pub mod dataset;
pub mod demo;
pub mod eval;
pub mod plan;
pub mod show_scene;
