//! `tandem train cvae`: Stage II from recorded trials.

use std::io::BufRead;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, ensure};
use clap::Args;
use serde::Serialize;
use tandem_models::{InputLayout, Policy};
use tandem_trainer::cvae::{CvaeConfig, CvaeTrained, Objective, ProbeReport, Windows};
use tandem_trainer::pipeline::{self, CvaeStage};
use tandem_trainer::record::StepRecord;
use tandem_trainer::report::{BLUE, Panel, RED, plot, write_loss_csv};

use crate::env::ConfigArg;

/// Arguments of `tandem train cvae`.
#[derive(Debug, Args)]
pub struct CvaeArgs {
    /// Recorded trials (JSONL, one step per line); repeat for several files.
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    /// The Stage I policy: the surrogate optimum for the human's error.
    #[arg(long, value_name = "DIR")]
    surrogate: PathBuf,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Training epochs.
    #[arg(long, default_value_t = 20)]
    epochs: usize,
    /// Seed of the split, shuffles and noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where libtorch trains: cpu, cuda or auto.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Steps of history per window, `n_h` (1 to 64; the paper's is 2;
    /// default: Stage II's, 16).
    #[arg(long)]
    history: Option<usize>,
    /// Train on windows as they come instead of as many of every human.
    #[arg(long)]
    unbalanced: bool,
    /// What the decoder produces from z1: `reconstruct` (the paper's: the
    /// window's own errors and actions) or `predict` (the trial's next n_h
    /// steps'; the default).
    #[arg(long)]
    objective: Option<Objective>,
    /// Weight of the KL term (the paper's is 1; default 0.01).
    #[arg(long)]
    kl_weight: Option<f64>,
    /// Standard deviation of the training noise on the grid features (the
    /// paper's is the classes', 0.05; default 1).
    #[arg(long)]
    state_noise_std: Option<f64>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    config: ConfigArg,
}

/// Reads a JSONL file of step records, naming the line of any bad one.
pub fn read_records(path: &Path) -> Result<Vec<StepRecord>> {
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        let record: StepRecord = serde_json::from_str(&line)
            .with_context(|| format!("{} line {}: not a step record", path.display(), i + 1))?;
        out.push(record);
    }
    Ok(out)
}

#[derive(Serialize)]
struct Summary {
    trials: usize,
    windows: usize,
    history: usize,
    initial_val_loss: f64,
    final_val_loss: f64,
    /// The humans the probe tells apart.
    classes: Vec<String>,
    held_out_windows: usize,
    /// Balanced accuracy on held-out trials: the trained z1 and its references.
    probe_trained: Option<f64>,
    probe_untrained: Option<f64>,
    probe_raw_window: Option<f64>,
    probe_likelihood_ratio: Option<f64>,
    out: String,
}

/// Trains the cVAE and saves it.
pub fn run(args: &CvaeArgs) -> Result<()> {
    let grid = args.config.load()?;
    let mut records = Vec::new();
    for path in &args.data {
        records.extend(read_records(path)?);
    }
    ensure!(!records.is_empty(), "no records in {:?}", args.data);
    let mut surrogate = Policy::load(&args.surrogate)
        .with_context(|| format!("loading surrogate {}", args.surrogate.display()))?;
    surrogate.manifest().check(&grid, InputLayout::Grid)?;
    let defaults = CvaeConfig::default();
    let config = CvaeConfig {
        epochs: args.epochs,
        seed: args.seed,
        device: args.device.clone(),
        balance: !args.unbalanced,
        history: args.history.unwrap_or(defaults.history),
        objective: args.objective.unwrap_or(defaults.objective),
        kl_weight: args.kl_weight.unwrap_or(defaults.kl_weight),
        state_noise_std: args.state_noise_std.unwrap_or(defaults.state_noise_std),
        ..defaults
    };
    let source = ("data", serde_json::json!(args.data));
    let stage = pipeline::cvae(
        &grid,
        &records,
        &mut surrogate,
        &config,
        (&args.out, source),
        |epoch, train, val| {
            tracing::info!(epoch, train, val, "cvae epoch");
        },
    )
    .with_context(|| format!("training and saving to {}", args.out.display()))?;
    let CvaeStage {
        windows,
        trained,
        probes,
        ..
    } = stage;
    curves(&args.out, &trained)?;
    report(args, &windows, &trained, &probes)
}

/// The loss curves of `trained`, as `metrics.csv` and `curves.png` in `out`.
fn curves(out: &Path, trained: &CvaeTrained) -> Result<()> {
    write_loss_csv(
        &out.join("metrics.csv"),
        &trained.train_loss,
        &trained.val_loss,
    )?;
    let by_epoch = |losses: &[f64]| -> Vec<(f64, f64)> {
        losses
            .iter()
            .enumerate()
            .map(|(e, &l)| ((e + 1) as f64, l))
            .collect()
    };
    let mut validation = vec![(0.0, trained.initial_val_loss)];
    validation.extend(by_epoch(&trained.val_loss));
    let panels = [
        Panel {
            title: "training loss".to_owned(),
            points: by_epoch(&trained.train_loss),
            color: RED,
        },
        Panel {
            title: "validation loss (epoch 0: before training)".to_owned(),
            points: validation,
            color: BLUE,
        },
    ];
    plot(&out.join("curves.png"), "Stage II cVAE", "epoch", &panels)?;
    Ok(())
}

/// Prints the summary: JSON, or lines for people.
fn report(
    args: &CvaeArgs,
    windows: &Windows,
    trained: &CvaeTrained,
    probes: &ProbeReport,
) -> Result<()> {
    let summary = Summary {
        trials: windows.trials.len(),
        windows: windows.len(),
        history: windows.history,
        initial_val_loss: trained.initial_val_loss,
        final_val_loss: trained.val_loss.last().copied().unwrap_or(f64::NAN),
        classes: probes.classes.clone(),
        held_out_windows: probes.held_out_windows,
        probe_trained: probes.trained,
        probe_untrained: probes.untrained,
        probe_raw_window: probes.raw_window,
        probe_likelihood_ratio: probes.likelihood_ratio,
        out: args.out.display().to_string(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        let show = |p: Option<f64>| p.map_or("n/a".to_owned(), |p| format!("{p:.3}"));
        println!(
            "Stage II: {} windows of {} steps from {} trials; validation loss {:.3} -> {:.3}; saved to {}",
            summary.windows,
            summary.history,
            summary.trials,
            summary.initial_val_loss,
            summary.final_val_loss,
            summary.out
        );
        println!(
            "who the human is ({}), balanced accuracy on {} held-out windows: z1 {}, untrained encoder {}, raw window {}, likelihood ratio {}",
            summary.classes.join(" / "),
            summary.held_out_windows,
            show(probes.trained),
            show(probes.untrained),
            show(probes.raw_window),
            show(probes.likelihood_ratio),
        );
    }
    Ok(())
}
