//! `tandem train shared` (Stage III) and the Stage IV table it ends with.

use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use clap::Args;
use serde::Serialize;
use tandem_env::human::{Preset, Replay};
use tandem_env::{AssistConfig, GridConfig, GuardRule, R1Scale};
use tandem_trainer::eval::distinct_layouts;
use tandem_trainer::humans::HumanSource;
use tandem_trainer::pipeline::{self, Metrics, SharedInputs};
use tandem_trainer::record::replay_table;
use tandem_trainer::report::{plot_curves, write_csv, write_rows};
use tandem_trainer::shaping::{Comparison, ShapingRow, compare, test_episodes, validation_for};
use tandem_trainer::shared::{Checkpoint, Checkpoints, Init, SharedConfig, SharedTrained, Z1Mode};

use super::cvae::read_records;
use super::progress;
use crate::env::ConfigArg;

/// The humans every shared policy is scored with: the paper's Stage IV three
/// and the expert.
pub const STAGE_FOUR_HUMANS: [Preset; 4] = [
    Preset::Expert,
    Preset::LeastNoisy,
    Preset::Medium,
    Preset::Random,
];

/// Arguments of `tandem train shared`.
#[derive(Debug, Args)]
pub struct SharedArgs {
    /// The Stage I policy (surrogate optimum and initialisation).
    #[arg(long, value_name = "DIR")]
    pretrained: PathBuf,
    /// The Stage II cVAE whose encoder gives z1.
    #[arg(long, value_name = "DIR")]
    cvae: PathBuf,
    /// The training humans, comma-separated, one drawn for every episode:
    /// expert, least-noisy, medium, random, replay, noisy-replay:P.
    #[arg(
        long,
        default_value = "expert,least-noisy,medium,random",
        value_delimiter = ','
    )]
    humans: Vec<HumanSource>,
    /// Recorded trials (JSONL) the replay humans play from; given alone, the
    /// replay is the only training human.
    #[arg(long, value_name = "FILE")]
    replay: Option<PathBuf>,
    /// The unit of R1 in the shared reward: literal or normalised (R1 / 20).
    #[arg(long, default_value = "literal")]
    r1_scale: R1Scale,
    /// Start from the Stage I policy (warm) or from scratch.
    #[arg(long, default_value = "warm", value_parser = parse_init)]
    init: Init,
    /// The warm start's logits are divided by this.
    #[arg(long, default_value_t = 3.0)]
    init_temperature: f32,
    /// Learn from the reward plus the planner's potential-based shaping.
    #[arg(long)]
    potential_shaping: bool,
    /// Environment steps (the paper: 5e5).
    #[arg(long, default_value_t = 500_000)]
    steps: u64,
    /// Weight of the grid reward R1.
    #[arg(long, default_value_t = 10.0)]
    c1: f64,
    /// Weight of the agreement reward R2.
    #[arg(long, default_value_t = 10.0)]
    c2: f64,
    /// Let human actions override the agent's with this probability
    /// (`--override` alone: 0.8).
    #[arg(long = "override", num_args = 0..=1, default_missing_value = "0.8")]
    override_p: Option<f64>,
    /// PPO settings over Stage III's defaults, as JSON (e.g.
    /// `{"lr_schedule": "constant"}`); unknown fields are an error.
    #[arg(long, value_name = "JSON")]
    ppo: Option<String>,
    /// What the policy reads as z1: the encoder's (on), zeros (the
    /// paper's ablation), another episode's (shuffled), or a one-hot of
    /// who the human is (oracle).
    #[arg(long, default_value = "on")]
    z1: Z1Mode,
    /// The same as `--z1 zeroed`.
    #[arg(long, conflicts_with = "z1")]
    zero_z1: bool,
    /// Play the policy greedily on 50 held-out layouts with the training
    /// presets every this many steps (and after the last update); the
    /// curve goes to checkpoints.csv and the JSON summary.
    #[arg(long, value_name = "STEPS")]
    checkpoint_every: Option<u64>,
    /// Planner-guided PPO (the shipped recipe): a cross-entropy term
    /// towards the exact planner's advice for the human's proposal, at a
    /// supervised learning rate; `--ppo` still overrides.
    #[arg(long)]
    guided: bool,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Held-out layouts per human scored after training (shaping metrics
    /// beside the baselines).
    #[arg(long, default_value_t = 50)]
    tests: usize,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    config: ConfigArg,
}

/// Parses `warm` or `scratch`.
fn parse_init(s: &str) -> Result<Init, String> {
    match s {
        "warm" => Ok(Init::Warm),
        "scratch" => Ok(Init::Scratch),
        _ => Err(format!("expected warm or scratch, got {s:?}")),
    }
}

fn rate(r: Option<f64>) -> String {
    r.map_or_else(|| "—".to_owned(), |r| format!("{r:.3}"))
}

/// Prints shaping rows for people.
pub fn print_rows(rows: &[ShapingRow]) {
    println!(
        "{:<20} {:<12} {:>5} {:>8} {:>6} {:>8} {:>8} {:>9} {:>8} {:>8} {:>9} {:>9}  failures",
        "team",
        "human",
        "eps",
        "success",
        "steps",
        "f|opt",
        "f|¬opt",
        "ΣR1",
        "ΣR2",
        "return",
        "regret✓",
        "regret✗"
    );
    for r in rows {
        println!(
            "{:<20} {:<12} {:>5} {:>8.3} {:>6.1} {:>8} {:>8} {:>9.1} {:>8.2} {:>8.1} {:>9.2} {:>9.2}  {}",
            r.label,
            r.human.name(),
            r.episodes,
            r.success_rate,
            r.mean_steps,
            rate(r.follow_optimal),
            rate(r.follow_not_optimal),
            r.mean_r1,
            r.mean_r2,
            r.mean_return,
            r.regret_finished,
            r.regret_failed,
            r.failures.describe()
        );
    }
}

/// π_sh against each member, per human: the paired ΣR1 difference with its
/// interval, and for the expert the share of the exact optimum.
pub fn print_members(c: &Comparison) {
    println!(
        "\nπ_sh − member, mean ΣR1 per episode (paired over the same episodes, 95 % t interval; copilot α = {} from validation layouts; agents {}):",
        c.copilot_alpha,
        c.guard.name()
    );
    for m in &c.members {
        println!(
            "  {:<12} − {:<12} {:>+9.2} {:<24} {}",
            m.human.name(),
            m.member,
            m.effect.mean,
            m.effect.interval(),
            m.verdict
        );
    }
    for r in c.rows.iter().filter(|r| r.team == "shared") {
        println!(
            "  {:<12} π_sh ΣR1 / exact optimum {:.4}; per-episode means: follow | optimal {}, follow | not optimal {}",
            r.human.name(),
            r.mean_r1 / r.mean_optimum,
            rate(r.episode_follow_optimal),
            rate(r.episode_follow_not_optimal)
        );
    }
}

/// Manifest metrics of a comparison: the shared policy's and the baselines'
/// shaping figures per human.
pub fn comparison_metrics(c: &Comparison) -> Metrics {
    let mut m = Metrics::new();
    m.insert("copilot_alpha".to_owned(), c.copilot_alpha);
    for r in &c.rows {
        let team = r.team;
        let key = |what: &str| format!("{team}.{}.{what}", r.human.name());
        m.insert(key("success_rate"), r.success_rate);
        m.insert(key("mean_return"), r.mean_return);
        m.insert(key("mean_r1"), r.mean_r1);
        m.insert(key("mean_r2"), r.mean_r2);
        if let Some(f) = r.follow_optimal {
            m.insert(key("follow_optimal"), f);
        }
        if let Some(f) = r.follow_not_optimal {
            m.insert(key("follow_not_optimal"), f);
        }
    }
    m
}

#[derive(Serialize)]
struct Summary<'a> {
    steps: u64,
    wall_s: f64,
    spr: f64,
    checkpoints: &'a [Checkpoint],
    comparison: &'a Comparison,
    out: String,
}

/// The Stage III configuration `args` ask for on `grid`, checked: Stage
/// III's PPO defaults (guided or not) with `--ppo`'s changes over them.
fn config_of(args: &SharedArgs, grid: GridConfig) -> Result<SharedConfig> {
    let base = if args.guided {
        SharedConfig::default().guided()
    } else {
        SharedConfig::default()
    };
    let mut ppo = serde_json::to_value(base.ppo)?;
    if let Some(json) = &args.ppo {
        let changes: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(json).context("--ppo must be a JSON object")?;
        for (k, v) in changes {
            ppo[k] = v;
        }
    }
    let ppo: tandem_trainer::ppo::PpoConfig = serde_json::from_value(ppo).context("--ppo")?;
    ppo.validate()
        .map_err(anyhow::Error::msg)
        .context("--ppo")?;
    let mut config = SharedConfig {
        grid,
        assist: AssistConfig {
            c1: args.c1,
            c2: args.c2,
            override_p: args.override_p,
            r1_scale: args.r1_scale,
        },
        humans: args.humans.clone(),
        ppo,
        replay: None,
        z1: if args.zero_z1 {
            Z1Mode::Zeroed
        } else {
            args.z1
        },
        init: args.init,
        init_temperature: args.init_temperature,
        potential_shaping: args.potential_shaping,
        steps: args.steps,
        seed: args.seed,
        checkpoints: args.checkpoint_every.map(|every_steps| Checkpoints {
            every_steps,
            ..Checkpoints::default()
        }),
    };
    if let Some(path) = &args.replay {
        config.use_replay(path.display().to_string());
    }
    config.check()?;
    Ok(config)
}

/// The human actions `--replay`'s recorded trials give, if it names any.
fn replay_of(args: &SharedArgs) -> Result<Option<Replay>> {
    let Some(path) = &args.replay else {
        return Ok(None);
    };
    let table = replay_table(&read_records(path)?);
    ensure!(
        !table.is_empty(),
        "{} holds no human actions to replay",
        path.display()
    );
    Ok(Some(table))
}

/// The training curves and checkpoints of `trained`, into `--out`.
fn curves(args: &SharedArgs, trained: &SharedTrained) -> Result<()> {
    write_csv(&args.out.join("metrics.csv"), &trained.curve)?;
    plot_curves(&args.out.join("curves.png"), "Stage III", &trained.curve)?;
    if !trained.checkpoints.is_empty() {
        write_rows(&args.out.join("checkpoints.csv"), &trained.checkpoints)?;
    }
    Ok(())
}

/// Prints what training gave: the JSON summary, or the table for people.
fn report(args: &SharedArgs, trained: &SharedTrained, comparison: &Comparison) -> Result<()> {
    if args.json {
        let summary = Summary {
            steps: trained.progress.steps,
            wall_s: trained.progress.wall_s,
            spr: trained.progress.spr,
            checkpoints: &trained.checkpoints,
            comparison,
            out: args.out.display().to_string(),
        };
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "Stage III: {} steps in {:.1} s ({:.0} samples/s); saved to {}",
            trained.progress.steps,
            trained.progress.wall_s,
            trained.progress.spr,
            args.out.display()
        );
        print_rows(&comparison.rows);
    }
    Ok(())
}

/// Trains `π_sh`, scores it beside the baselines, saves.
pub fn run(args: &SharedArgs) -> Result<()> {
    ensure!(args.steps > 0, "--steps must be at least 1");
    ensure!(args.tests > 0, "--tests must be at least 1");
    let grid = args.config.load()?;
    let config = config_of(args, grid)?;
    let inputs =
        SharedInputs::load(&args.pretrained, &args.cvae, Some(&grid)).with_context(|| {
            format!(
                "loading the Stage I policy {} and the cVAE {}",
                args.pretrained.display(),
                args.cvae.display()
            )
        })?;
    let setup = inputs.setup(&config);
    let replay = replay_of(args)?;
    let bar = progress::bar(args.steps, "stage III");
    let trained = pipeline::shared(&config, &inputs, replay.as_ref(), |p, _| {
        progress::show(&bar, p);
        true
    })?;
    bar.finish_and_clear();
    // Held-out layouts: a stream the training never samples from.
    let layouts = distinct_layouts(&grid, args.tests, 1_000_000 + args.seed);
    let tests = test_episodes(&layouts, &STAGE_FOUR_HUMANS, args.seed + 1);
    let validation = validation_for(&grid, &tests, 2_000_000 + args.seed);
    let comparison = compare(
        &setup,
        &trained.net,
        &tests,
        &validation,
        GuardRule::default(),
    );
    pipeline::save_shared(
        &config,
        &trained,
        &args.out,
        comparison_metrics(&comparison),
    )
    .with_context(|| format!("saving to {}", args.out.display()))?;
    curves(args, &trained)?;
    report(args, &trained, &comparison)
}
