//! `motion-cli session show ID`.

use anyhow::Context as _;
use motion_client::{Client, v1};

/// Prints a session's summary.
pub async fn show(server: &str, id: &str) -> anyhow::Result<()> {
    let mut client = Client::connect(server).await?;
    let info = client
        .get(id)
        .await
        .with_context(|| format!("session {id}"))?;
    print!("{}", super::report::session(&info));
    Ok(())
}

/// The phase's name.
pub fn phase_name(phase: i32) -> &'static str {
    v1::Phase::try_from(phase).map_or("UNKNOWN", |p| p.as_str_name().trim_start_matches("PHASE_"))
}
