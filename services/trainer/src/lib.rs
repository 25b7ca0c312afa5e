//! Tandem's trainer: PPO on the fused engine and the cVAE on tch, organised
//! as the paper's four stages (DESIGN §5).

pub mod cvae;
pub mod eval;
pub mod failure;
pub mod humans;
pub mod jobs;
pub mod pipeline;
pub mod ppo;
pub mod pretrain;
pub mod record;
pub mod report;
pub mod shaping;
pub mod shared;
pub mod stats;
pub mod tch_ref;
