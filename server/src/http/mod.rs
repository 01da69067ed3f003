//! The HTTP side: one router over shared state, so tests drive it without a
//! socket. `/api/v1/robot/*` is the robot API (bearer tokens); the rest of
//! `/api/v1` is the caregiver API (session cookie + CSRF header), described
//! by the OpenAPI document at `/api/v1/openapi.json`.

pub mod accounts;
pub mod ack;
pub mod alert_settings;
pub mod analyses;
pub mod auth;
pub mod device;
pub mod export;
pub mod fleet;
pub mod forms;
pub mod gate;
pub mod guard;
pub mod json;
pub mod listen;
pub mod live;
pub mod observations;
pub mod openapi;
pub mod plans;
pub mod profiles;
pub mod records;
pub mod robot_api;
pub mod rooms;
pub mod routes;
pub mod site;
pub mod watches;

pub use routes::router;
pub use site::site;
