//! Rebuilds the server when a migration is added: `sqlx::migrate!` (storage.rs) embeds the
//! files of `migrations/` at compile time but, on stable Rust, only tracks the ones that existed
//! when it last ran, so without this a new migration is missing from an incremental build.

fn main() {
    println!("cargo:rerun-if-changed=../migrations");
}
