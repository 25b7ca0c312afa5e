//! Tandem's trainer: PPO on the fused engine and the cVAE on tch, organised
//! as the paper's four stages (DESIGN §5).

pub mod eval;
pub mod ppo;
pub mod pretrain;
pub mod report;
