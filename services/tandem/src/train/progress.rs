//! The training progress bar (stderr; hidden when stderr is not a terminal).

use indicatif::{ProgressBar, ProgressStyle};
use tandem_trainer::ppo::Progress;

/// A bar over environment steps showing reward and SPR.
pub fn bar(total: u64, stage: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    let style = ProgressStyle::with_template(
        "{prefix} [{bar:30}] {pos}/{len} steps {msg} ({elapsed} / ~{eta})",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(stage.to_owned());
    bar
}

/// Shows one update's progress.
pub fn show(bar: &ProgressBar, p: &Progress) {
    bar.set_position(p.steps.min(p.total_steps));
    bar.set_message(format!(
        "return {:.1}, success {:.2}, SPR {:.0}",
        p.mean_return, p.success_rate, p.spr
    ));
}
