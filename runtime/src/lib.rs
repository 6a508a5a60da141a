//! robovln-runtime: the processes that run the agent and the `robovln` command line.
//!
//! Its roles (sim, reasoner, controller, recorder) talk over the IPC messages of [`msg`]; the
//! controller's fixed-rate loop keeps to a [`schedule::Schedule`] on the one [`clock`]. It also
//! holds the command line, the benchmarks, and the dataset build, which needs both the world
//! and the expert controller and so lives where both are in reach (`DESIGN.md` §5).

pub mod alloc_count;
pub mod bench;
pub mod cli;
pub mod clock;
pub mod dataset;
pub mod demos;
pub mod eval;
pub mod ipc;
pub mod latency;
pub mod msg;
pub mod plot;
pub mod progress;
pub mod replay;
pub mod roles;
pub mod rt_setup;
pub mod run;
pub mod schedule;
pub mod signals;
#[cfg(feature = "model")]
pub mod train;
