//! One module per subcommand.

pub mod inspect;
pub mod model;
pub mod simulate;
