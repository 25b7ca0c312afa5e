//! Studies in the web UI: the participant's page's API ([`participant`],
//! public: the link's code is the credential) and the research page's
//! ([`research`]).

pub mod participant;
pub mod research;
