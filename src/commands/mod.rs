//! One module per subcommand.

pub mod add;
pub mod demo;
pub mod eval;
pub mod inspect;
pub mod labels;
pub mod migrate;
pub mod model;
pub mod serve;
pub mod service;
pub mod simulate;
pub mod token;
pub mod work;
