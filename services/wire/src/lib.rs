//! The wire in the platform's own terms, for every service and client: the
//! environment's types to and from their `tandem.v1` forms (at the crate's
//! root), the one way to ask for a trial ([`trial`]: `TrialRequest` over
//! typed human and agent sources), and a study definition's JSON form with
//! the part of a study a datum belongs to ([`study`]). No I/O; the generated
//! API itself is `tandem-proto`'s.

mod convert;
pub mod study;
pub mod trial;

pub use convert::*;
