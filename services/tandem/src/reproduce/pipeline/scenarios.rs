//! The reproduction's budgets and its Stage III scenarios: what each
//! trains, on which humans, with which encoder, from which start.

use tandem_env::human::Preset;
use tandem_env::{AssistConfig, R1Scale};
use tandem_trainer::shared::{Init, Z1Mode};

/// The humans of the paper's Stage IV tables (and of the held-out scoring).
pub const STAGE_FOUR_HUMANS: [Preset; 4] = [
    Preset::Expert,
    Preset::LeastNoisy,
    Preset::Medium,
    Preset::Random,
];

/// Seed of the held-out layouts (the one `tandem eval` uses by default).
pub const HELD_OUT_SEED: u64 = 7;

/// How much of everything a run does.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Budget {
    /// Stage I environment steps.
    pub pretrain_steps: u64,
    /// Stage II recorded trials per human (each of the four presets).
    pub trials_per_human: usize,
    /// Stage II epochs.
    pub cvae_epochs: usize,
    /// Stage III environment steps per run (the paper's N).
    pub shared_steps: u64,
    /// Stage IV tests per human on the fixed start layout (the paper's 10).
    pub tests: usize,
    /// Held-out layouts every model is scored on, per human.
    pub held_out: usize,
    /// Stage III checkpoints: environment steps between two, and the
    /// held-out layouts each is played on (with every training preset).
    pub checkpoint_every: u64,
    /// See `checkpoint_every`.
    pub checkpoint_layouts: usize,
    /// Stage IV test trials per human run on the orchestrator by the
    /// trainer's eval job.
    pub platform_tests: usize,
}

impl Budget {
    /// The paper's budgets (N = 5·10⁵ per Stage III run) and the shipped
    /// models' recipe for Stages I and II.
    pub const FULL: Budget = Budget {
        pretrain_steps: 1_000_000,
        trials_per_human: 40,
        cvae_epochs: 20,
        shared_steps: 500_000,
        tests: 10,
        held_out: 200,
        checkpoint_every: 50_000,
        checkpoint_layouts: 50,
        platform_tests: 20,
    };

    /// The whole chain in a few minutes: every stage, tiny budgets.
    pub const QUICK: Budget = Budget {
        pretrain_steps: 30_720,
        trials_per_human: 10,
        cvae_epochs: 3,
        shared_steps: 8_192,
        tests: 3,
        held_out: 10,
        checkpoint_every: 4_096,
        checkpoint_layouts: 3,
        platform_tests: 2,
    };
}

/// Which Stage II encoder a Stage III run reads `z1` from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoder {
    /// Trained on trials of all four presets.
    Mixed,
    /// Trained on the expert's trials only (the paper's "fine-tuned to the
    /// expert human"; mismatched for a noisy human).
    Expert,
}

/// A Stage III run of the report.
#[derive(Debug)]
pub struct Scenario {
    /// Stable key (CSV, file names).
    pub key: &'static str,
    /// For people.
    pub title: &'static str,
    /// The training humans, drawn per episode.
    pub humans: &'static [Preset],
    /// What the policy reads as z1.
    pub z1: Z1Mode,
    /// Warm start from Stage I or from scratch.
    pub init: Init,
    /// The encoder.
    pub encoder: Encoder,
    /// `c2` (`c1` is 10).
    pub c2: f64,
    /// The override probability, if any.
    pub override_p: Option<f64>,
    /// The R1 scale.
    pub r1_scale: R1Scale,
    /// The human it is scored with on held-out layouts.
    pub eval_human: Preset,
    /// Planner-guided PPO ([`SharedConfig::guided`]) instead of the paper's.
    pub guided: bool,
}

impl Scenario {
    /// Its `c`, override and scale.
    pub fn assist(&self) -> AssistConfig {
        AssistConfig {
            c1: 10.0,
            c2: self.c2,
            override_p: self.override_p,
            r1_scale: self.r1_scale,
        }
    }
}

const EXPERT: &[Preset] = &[Preset::Expert];
const NOISY: &[Preset] = &[Preset::Medium];
const ALL_PRESETS: &[Preset] = &Preset::ALL;

/// Scenario 1 (expert, c = [10, 10], z1 on), from which the others differ.
const S1: Scenario = Scenario {
    key: "s1_z1",
    title: "Scenario 1: expert, c = [10, 10], z1 on",
    humans: EXPERT,
    z1: Z1Mode::On,
    init: Init::Warm,
    encoder: Encoder::Expert,
    c2: 10.0,
    override_p: None,
    r1_scale: R1Scale::Literal,
    eval_human: Preset::Expert,
    guided: false,
};

/// Scenario 2: a noisy (medium) human with the expert-tuned encoder.
const S2: Scenario = Scenario {
    key: "s2_mismatched",
    title: "Scenario 2: noisy (medium), expert-tuned (mismatched) z1",
    humans: NOISY,
    eval_human: Preset::Medium,
    ..S1
};

/// The four presets mixed, with the encoder trained on mixed trials.
const MIX: Scenario = Scenario {
    key: "mix_literal",
    title: "Four presets, literal R1, z1 on (the paper's PPO)",
    humans: ALL_PRESETS,
    encoder: Encoder::Mixed,
    ..S2
};

/// The shipped recipe: four presets, literal R1, planner-guided.
const GUIDED: Scenario = Scenario {
    key: "guided",
    title: "Four presets, literal R1, planner-guided PPO (the shipped recipe, at N = 5·10⁵)",
    guided: true,
    ..MIX
};

/// The four presets from scratch, z1 on.
const SCRATCH: Scenario = Scenario {
    key: "scratch_z1",
    title: "Four presets from scratch, z1 on",
    init: Init::Scratch,
    ..MIX
};

/// Scenario 2 at the normalised R1 scale, where c2 can change what is optimal.
const S2_NORMALISED: Scenario = Scenario {
    key: "s2_normalised",
    title: "Scenario 2 at the normalised R1 scale, c = [10, 10]",
    r1_scale: R1Scale::Normalised,
    ..S2
};

/// Every Stage III run, per seed: the paper's three scenarios with their
/// ablations; the four presets mixed per episode (where who proposes
/// matters) with z1 on, zeroed, shuffled and an oracle one-hot of the
/// human, warm-started and from scratch; the four-preset recipe at both R1
/// scales; Scenario 2's c2 ablation at the normalised scale; and the
/// shipped recipe (four presets, planner-guided) with the same four z1 arms.
pub const SCENARIOS: [Scenario; 21] = [
    S1,
    Scenario {
        key: "s1_no_z1",
        title: "Scenario 1: expert, c = [10, 10], z1 zeroed",
        z1: Z1Mode::Zeroed,
        ..S1
    },
    S2,
    Scenario {
        key: "s2_no_z1",
        title: "Scenario 2: noisy (medium), z1 zeroed",
        z1: Z1Mode::Zeroed,
        ..S2
    },
    Scenario {
        key: "s2_c5",
        title: "Scenario 2: noisy (medium), mismatched z1, c = [10, 5]",
        c2: 5.0,
        ..S2
    },
    S2_NORMALISED,
    Scenario {
        key: "s2_normalised_c5",
        title: "Scenario 2 at the normalised R1 scale, c = [10, 5]",
        c2: 5.0,
        ..S2_NORMALISED
    },
    Scenario {
        key: "s3_override",
        title: "Scenario 3: expert with an 80 % override",
        override_p: Some(0.8),
        ..S1
    },
    MIX,
    Scenario {
        key: "mix_zeroed",
        title: "Four presets, z1 zeroed",
        z1: Z1Mode::Zeroed,
        ..MIX
    },
    Scenario {
        key: "mix_shuffled",
        title: "Four presets, z1 of another episode (shuffled)",
        z1: Z1Mode::Shuffled,
        ..MIX
    },
    Scenario {
        key: "mix_oracle",
        title: "Four presets, an oracle one-hot of the human as z1",
        z1: Z1Mode::Oracle,
        ..MIX
    },
    SCRATCH,
    Scenario {
        key: "scratch_zeroed",
        title: "Four presets from scratch, z1 zeroed",
        z1: Z1Mode::Zeroed,
        ..SCRATCH
    },
    Scenario {
        key: "scratch_shuffled",
        title: "Four presets from scratch, z1 shuffled",
        z1: Z1Mode::Shuffled,
        ..SCRATCH
    },
    Scenario {
        key: "scratch_oracle",
        title: "Four presets from scratch, oracle z1",
        z1: Z1Mode::Oracle,
        ..SCRATCH
    },
    Scenario {
        key: "mix_normalised",
        title: "Four presets, normalised R1 (R1/20; the paper's PPO)",
        r1_scale: R1Scale::Normalised,
        ..MIX
    },
    GUIDED,
    Scenario {
        key: "guided_no_z1",
        title: "The shipped recipe with z1 zeroed",
        z1: Z1Mode::Zeroed,
        ..GUIDED
    },
    Scenario {
        key: "guided_shuffled",
        title: "The shipped recipe with z1 shuffled",
        z1: Z1Mode::Shuffled,
        ..GUIDED
    },
    Scenario {
        key: "guided_oracle",
        title: "The shipped recipe with an oracle z1",
        z1: Z1Mode::Oracle,
        ..GUIDED
    },
];

/// The key of the policy Stage IV's tables are about (the shipped recipe).
pub const MAIN: &str = "guided";
/// The four-preset recipe with the paper's PPO (the reward-scale section).
pub const LITERAL: &str = "mix_literal";
/// Its normalised twin.
pub const NORMALISED: &str = "mix_normalised";
