//! robovln-runtime: the processes that run the agent and the `robovln` command line.
//!
//! Its roles (sim, reasoner, controller, recorder), the IPC messages, the clock and the
//! fixed-rate loop arrive with the runtime issue (`DESIGN.md` §5); today it holds the command
//! line, the benchmarks, and the dataset build, which needs both the world and the expert
//! controller and so lives where both are in reach.

pub mod alloc_count;
pub mod bench;
pub mod cli;
pub mod clock;
pub mod dataset;
pub mod ipc;
pub mod latency;
pub mod msg;
pub mod plot;
pub mod replay;
pub mod roles;
pub mod run;
