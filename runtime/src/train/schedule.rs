//! The learning rate over a run (`train.decay_epochs`): it holds, then falls in a straight line
//! to 0 over the last epochs. Planned in epochs, not optimiser steps, because an epoch's step
//! count is only known once its lanes are packed; the share of the epoch's demonstration steps
//! trained so far stands in for it.

/// The rate for a step of `epoch` (counted from 1) taken when `done` (0 to 1) of that epoch's
/// steps are trained, for a run of `max_epochs` whose last `decay_epochs` fall to 0.
pub fn learning_rate(base: f64, max_epochs: u32, decay_epochs: u32, epoch: u32, done: f64) -> f64 {
    if decay_epochs == 0 {
        return base;
    }
    let elapsed = f64::from(epoch.saturating_sub(1)) + done.clamp(0.0, 1.0);
    let left = f64::from(max_epochs) - elapsed;
    base * (left / f64::from(decay_epochs)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::learning_rate;

    #[test]
    fn no_decay_holds_the_rate_to_the_end() {
        for (epoch, done) in [(1, 0.0), (5, 0.5), (9, 1.0)] {
            assert_eq!(learning_rate(5e-4, 9, 0, epoch, done), 5e-4);
        }
    }

    #[test]
    fn the_rate_holds_before_the_last_epochs_then_falls_in_a_line_to_zero() {
        let rate = |epoch, done| learning_rate(1.0, 9, 3, epoch, done);
        // Epochs 1 to 6 hold; the fall begins as epoch 7 does.
        assert_eq!(rate(1, 0.0), 1.0);
        assert_eq!(rate(6, 1.0), 1.0);
        assert_eq!(rate(7, 0.0), 1.0);
        assert!((rate(7, 0.5) - 5.0 / 6.0).abs() < 1e-12);
        assert!((rate(8, 0.5) - 0.5).abs() < 1e-12);
        assert!((rate(9, 0.75) - 1.0 / 12.0).abs() < 1e-12);
        assert_eq!(rate(9, 1.0), 0.0);
    }

    #[test]
    fn an_anneal_over_the_whole_run_starts_at_the_rate() {
        let rate = |epoch, done| learning_rate(2e-4, 4, 4, epoch, done);
        assert_eq!(rate(1, 0.0), 2e-4);
        assert!((rate(3, 0.0) - 1e-4).abs() < 1e-18);
        // A share past the end of the epoch (an older manifest's steps are estimated) is the end.
        assert_eq!(rate(4, 1.3), 0.0);
    }
}
