//! robovln-policy: the agent, in two layers kept apart on purpose.
//!
//! - [`rt`] runs inside the control loop: fixed sizes, no allocation after construction, no
//!   candle. It is all a robot computer needs.
//! - `model` (feature `model`, on by default) holds the learned models and their training in
//!   candle, and exports weights `rt` loads.
//!
//! Both arrive with the issues that build them (`DESIGN.md` §4).

pub mod feature_maps;
pub mod rt;

#[cfg(feature = "model")]
pub mod model;
