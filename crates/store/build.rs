//! `sqlx::migrate!` embeds `migrations/` at compile time but does not tell cargo to look at the
//! folder: without this, a new migration file is missed until something else changes.
fn main() {
    println!("cargo:rerun-if-changed=../../migrations");
}
