//! robovln-runtime: the processes that run the agent and the `robovln` command line.
//!
//! Its roles (sim, reasoner, controller, recorder), the IPC messages, the clock and the
//! fixed-rate loop arrive with the runtime issue (`DESIGN.md` §5); today it holds the command
//! line and the configuration commands every later role loads its settings through.

pub mod bench;
pub mod cli;
pub mod dataset;
