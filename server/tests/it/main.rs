//! The server's integration tests in one binary (each binary links the whole
//! stack, leptos included, so one link instead of eight): the caregiver and
//! robot APIs in-process on SQLite and PostgreSQL, the dashboard's pages and
//! forms, the `mars` command line, depth files, the language-model agents
//! against an in-process OpenAI-compatible server (`tests/llm_live.rs`, opt-in,
//! against a live one),
//! and `mars serve` as a real process.

#[path = "../../../tests/support/skip.rs"]
mod skip;

mod access;
mod accounts;
mod alerts;
mod backlog;
mod caregiver_api;
mod cli;
mod common;
mod connections;
mod dashboard;
mod depth;
mod doctor;
mod downloads;
mod eval_floor;
mod export;
mod fuzz;
mod live;
mod llm;
mod observations;
mod polls;
mod retention;
mod robot_api;
mod serve;
mod watches;
mod workers;
