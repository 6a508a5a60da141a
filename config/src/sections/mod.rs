//! One module per `[section]` of the config file.

pub mod agent;
pub mod controller;
pub mod dataset;
pub mod eval;
pub mod ipc;
pub mod record;
pub mod robot;
pub mod run;
pub mod scene;
pub mod sensor;
pub mod timing;
pub mod train;
