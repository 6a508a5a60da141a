//! Allocation-free kernels, the low-level policy, the feedback controller and the safety stage.
//! This module must never depend on candle: it is all a robot computer needs.
//!
//! Static description and dynamic state are kept apart everywhere: weights and specs are built
//! once and shared immutably; each runner owns a state sized at construction, and a step
//! allocates nothing.

pub mod controller;
pub mod depth_scan;
pub mod kernels;
pub mod linear;
pub mod low_level;
pub mod lstm;
pub mod reference;
pub mod safety;
pub mod weights;
