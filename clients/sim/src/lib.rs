//! A simulated robot for demos and end-to-end tests ([`robot`]) and the
//! simulated home its camera sees ([`world`]). It speaks only the robot API
//! over HTTP, as a real robot would, so it shares no code with the server.

pub mod robot;
pub mod world;
