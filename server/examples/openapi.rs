//! Prints the OpenAPI document (`cargo run -p roadtruth-server --example openapi > openapi.json`).
#![allow(clippy::print_stdout, clippy::print_stderr)]

fn main() {
    match serde_json::to_string_pretty(&roadtruth_server::openapi_document()) {
        Ok(text) => println!("{text}"),
        Err(e) => eprintln!("error: {e}"),
    }
}
