//! The lab: measurements of the product that are not part of it. `compare`
//! runs the same inputs through the built-in and model risk agents; `eval`
//! scores photo analyses against hand labels. Both go through the analysis
//! service of `mars-server`, as the product's own analyses do. `rank`
//! holds the statistics that rank systems per photo and measure how far two
//! judges agree; `judge` scores one answer on the four dimensions by
//! rules; `levels` splits a set into simple and complex photos at its
//! median; `cartoon` draws photos in a seeded stylised look; `paper`
//! puts them together as `eval-paper`, the paper's ranking tables, with
//! `direct` (the direct-plan baseline: one model call from the scene to a
//! plan) and `model_judge` (a language model ranking the answers, and its
//! agreement with the rule judge).

pub mod cartoon;
pub mod cli;
pub mod compare;
pub mod direct;
pub mod eval;
pub mod judge;
pub mod levels;
pub mod model_judge;
pub mod paper;
pub mod rank;
