//! The `tandem` CLI's library: every command's implementation, and [`App`],
//! every service of `tandem up` in one process, which `tandem up`, `tandem
//! reproduce` and the end-to-end tests start (real servers on port 0, their
//! addresses returned).

pub mod env;
mod machine;
pub mod platform;
pub mod reproduce;
pub mod train;

pub use platform::{App, AppConfig};
