//! One module per `lhgd` subcommand.

pub mod assets;
pub mod show_scene;
