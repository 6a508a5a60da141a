//! Allocation-free kernels, the low-level policy, the feedback controller and the safety stage.
//! This module must never depend on candle.
