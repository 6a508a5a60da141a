//! The learned models in candle: the HCM high level, the trained low level, the flat baselines.
