//! The progress bar of every long job (dataset build, collection, training), so they all look
//! and behave alike: a label, the elapsed time, the bar, the count of `unit`s, the rate and an
//! estimate of the time left.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `len` `unit`s (`episodes`, `steps`) labelled `label`.
pub fn bar(len: u64, unit: &str, label: &str) -> ProgressBar {
    let template = format!(
        "{{msg:>10}} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} {unit} ({{per_sec}}, eta \
         {{eta}})"
    );
    ProgressBar::new(len)
        .with_style(
            ProgressStyle::with_template(&template)
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        )
        .with_message(label.to_owned())
}
