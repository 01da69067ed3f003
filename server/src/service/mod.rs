//! The application layer between the adapters (the HTTP handlers, the
//! dashboard's forms, the command line) and storage: each function is one
//! thing a person or robot asks of MARS, with its rules (limits on what is
//! sent, which robots to wake, which changes to announce), over plain
//! storage calls. Handlers read as extractor, then service, then response.

pub mod access;
pub mod accounts;
pub mod agents;
pub mod alerts;
pub mod analysis;
pub mod export;
pub mod observations;
pub mod plans;
pub mod retention;
pub mod watches;
