//! stub
/// stub
#[derive(Debug)]
pub struct Summary;
