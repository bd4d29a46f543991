//! The examples of the README and the book run as written: every fenced `sh` block marked with
//! `<!-- ci: run -->` on the line before it runs in `bash -euo pipefail`, in order (README first,
//! then the book's chapters in the order of `docs/src/SUMMARY.md`), against a real `motion-server`
//! started for them on free loopback ports, so an example cannot rot unseen. A block of any
//! language marked `<!-- ci: save FILE -->` (a Python snippet, say) is written to `FILE` for the
//! blocks after it to run.
//!
//! What the harness changes in a block, and only this: `cargo run --release --bin NAME --` is the
//! built `NAME` (both programs are on `PATH`); `curl -s` is `curl -sS --fail-with-body` (an HTTP
//! error fails the block, even when its body went to a file); the default addresses (`127.0.0.1:50051`,
//! `127.0.0.1:8080`, `tcp/127.0.0.1:7447`) are the test server's, which `motion-cli` also finds in
//! `MOTION_SERVER`, `MOTION_REST` and `MOTION_ZENOH_SERVER` (every other `MOTION_*` variable of
//! the caller is removed). Blocks run in a fresh directory holding the repository's `client/`,
//! `proto/` and `tests/` (links), with `HOME` there too, each for at most [`BLOCK_TIMEOUT_S`].
//!
//! A block fails when it exits non-zero, or when the server answered one of its requests with a
//! problem (RFC 9457: `"status":4xx` or `5xx` in what it printed). `motion-cli` must be built
//! beside `motion-server` (`cargo test --workspace` builds both).
//!
//! Not marked, and why (each is exercised elsewhere): the commands that serve until stopped or
//! run the tests themselves (the README's set-up: this harness starts the server, CI runs the
//! tests); `cargo install` (a release build of each program, minutes; the harness runs the same
//! programs built); the benches (minutes each; CI builds them with `--all-targets`); the tuning
//! chapter's two long searches (minutes each; `server/tests/tune.rs` checks what they wrote,
//! kept in `tests/tuned/`); the lab of
//! several servers on fixed ports (`tests/zenoh.rs` runs labs on free ones); and the FlightGear
//! and X-Plane bridges beside a running simulator (`client/tests/cli.rs` sends them the
//! simulators' packets, byte for byte). Besides, every
//! chapter must be in the summary and every relative link and anchor must resolve.
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "../../tests/support/process.rs"]
mod process;

use process::{KillOnDrop, free_port, isolated};

/// The marker of a block that runs in CI.
const MARKER: &str = "<!-- ci: run -->";

/// The marker of a block saved to a file, followed by the file's name and ` -->`.
const SAVE_MARKER: &str = "<!-- ci: save ";

/// Longest a block may run, s (a hung example fails instead of hanging CI).
const BLOCK_TIMEOUT_S: u32 = 300;

/// A marked block: where it is, its text, and the file it is saved to (`None`: it runs).
struct Block {
    at: String,
    text: String,
    save_as: Option<String>,
}

/// The marked blocks of `file`, in order.
fn marked_blocks(file: &Path, shown: &str) -> Vec<Block> {
    let text = std::fs::read_to_string(file).expect("reads the document");
    let lines: Vec<&str> = text.lines().collect();
    let mut blocks = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let marker = lines[i].trim();
        let save_as = marker
            .strip_prefix(SAVE_MARKER)
            .and_then(|rest| rest.strip_suffix("-->"))
            .map(|name| name.trim().to_owned());
        if marker == MARKER || save_as.is_some() {
            let fence = lines.get(i + 1).copied().unwrap_or_default();
            assert!(
                fence.starts_with("```") && (save_as.is_some() || fence.starts_with("```sh")),
                "{shown}:{}: the marker must be followed by a ```sh block (or any block, to \
                 save it), not `{fence}`",
                i + 1
            );
            if let Some(name) = &save_as {
                assert!(
                    !name.is_empty() && !name.contains('/') && !name.starts_with('.'),
                    "{shown}:{}: `{name}` must be a plain file name",
                    i + 1
                );
            }
            let start = i + 2;
            let end = (start..lines.len())
                .find(|&j| lines[j].starts_with("```"))
                .unwrap_or_else(|| panic!("{shown}:{}: the block is not closed", i + 2));
            blocks.push(Block {
                at: format!("{shown}:{}", i + 2),
                text: lines[start..end].join("\n"),
                save_as,
            });
            i = end;
        }
        i += 1;
    }
    blocks
}

/// The book's chapters in the order of its summary.
fn chapters(repo: &Path) -> Vec<PathBuf> {
    let summary =
        std::fs::read_to_string(repo.join("docs/src/SUMMARY.md")).expect("reads the summary");
    summary
        .lines()
        .filter_map(|l| {
            let start = l.find("](")? + 2;
            let end = l[start..].find(')')? + start;
            Some(repo.join("docs/src").join(&l[start..end]))
        })
        .collect()
}

fn wait_for(port: u16) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "the server did not listen on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[cfg(unix)]
#[test]
fn the_marked_examples_of_the_readme_and_the_book_run_as_written() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the repository")
        .to_path_buf();
    let server_bin = PathBuf::from(env!("CARGO_BIN_EXE_motion-server"));
    let bin_dir = server_bin.parent().expect("the binaries' directory");
    assert!(
        bin_dir.join("motion-cli").exists(),
        "the examples need motion-cli beside {}: run `cargo test --workspace`, which builds both",
        server_bin.display()
    );
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("docs-examples-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(work.join("home")).expect("work directory");
    for shared in ["client", "proto", "tests"] {
        std::os::unix::fs::symlink(repo.join(shared), work.join(shared)).expect("links");
    }

    let (grpc, http, zenoh) = (free_port(), free_port(), free_port());
    let (grpc_addr, http_addr) = (format!("127.0.0.1:{grpc}"), format!("127.0.0.1:{http}"));
    let zenoh_endpoint = format!("tcp/127.0.0.1:{zenoh}");
    let mut server = Command::new(&server_bin);
    isolated(&mut server);
    let _server = KillOnDrop(
        server
            .args(["--data-dir", "motion-data", "--grpc-addr", &grpc_addr])
            .args(["--http-addr", &http_addr, "--zenoh-listen", &zenoh_endpoint])
            .current_dir(&work)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("starts motion-server"),
    );
    wait_for(grpc);
    wait_for(http);

    let mut documents = vec![(repo.join("README.md"), "README.md".to_owned())];
    for chapter in chapters(&repo) {
        let shown = chapter
            .strip_prefix(&repo)
            .unwrap_or(&chapter)
            .display()
            .to_string();
        documents.push((chapter, shown));
    }
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut ran = 0;
    for (file, shown) in &documents {
        for block in marked_blocks(file, shown) {
            let script = block
                .text
                .replace("curl -s ", "curl -sS --fail-with-body ")
                .replace("cargo run --release --bin motion-cli --", "motion-cli")
                .replace(
                    "cargo run --release --bin motion-server --",
                    "motion-server",
                )
                .replace("tcp/127.0.0.1:7447", &zenoh_endpoint)
                .replace("127.0.0.1:50051", &grpc_addr)
                .replace("127.0.0.1:8080", &http_addr);
            if let Some(name) = &block.save_as {
                std::fs::write(work.join(name), format!("{script}\n")).expect("saves the block");
                continue;
            }
            let mut bash = Command::new("timeout");
            isolated(&mut bash);
            let o = bash
                .arg(BLOCK_TIMEOUT_S.to_string())
                .args(["bash", "-euo", "pipefail", "-c", &script])
                .current_dir(&work)
                .env("PATH", &path)
                .env("HOME", work.join("home"))
                .env("MOTION_SERVER", format!("http://{grpc_addr}"))
                .env("MOTION_REST", format!("http://{http_addr}"))
                .env("MOTION_ZENOH_SERVER", &zenoh_endpoint)
                .env_remove("RUST_BACKTRACE")
                .output()
                .expect("runs bash");
            assert!(
                o.status.code() != Some(124),
                "the example at {} did not end within {BLOCK_TIMEOUT_S} s:\n{}",
                block.at,
                block.text
            );
            assert!(
                o.status.success(),
                "the example at {} failed ({}):\n{}\n--- stdout\n{}\n--- stderr\n{}",
                block.at,
                o.status,
                block.text,
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            // A REST example that got a problem (RFC 9457) back did not work, whatever curl says.
            let stdout = String::from_utf8_lossy(&o.stdout);
            assert!(
                !stdout.contains("\"status\":4") && !stdout.contains("\"status\":5"),
                "the example at {} was answered with a problem:\n{}\n--- stdout\n{stdout}",
                block.at,
                block.text
            );
            ran += 1;
        }
    }
    // The markers are what make an example run: losing them all would pass silently.
    assert!(ran >= 16, "only {ran} marked examples were found");
    let _ = std::fs::remove_dir_all(&work);
}

/// The id mdBook gives a heading: its text lower-cased, spaces as `-`, only letters, digits, `-`
/// and `_` kept (code marks and link targets dropped first).
fn heading_id(heading: &str) -> String {
    let mut text = String::new();
    let mut rest = heading;
    // `[text](target)` reads as `text`.
    while let Some(open) = rest.find('[') {
        text.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        match after.find("](").zip(after.find(')')) {
            Some((close, end)) if close < end => {
                text.push_str(&after[..close]);
                rest = &after[end + 1..];
            }
            _ => {
                text.push('[');
                rest = after;
            }
        }
    }
    text.push_str(rest);
    text.chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '_' || c == '-' {
                Some(c.to_ascii_lowercase())
            } else if c.is_whitespace() {
                Some('-')
            } else {
                None
            }
        })
        .collect()
}

/// The ids of a document's headings (outside code blocks).
fn heading_ids(text: &str) -> Vec<String> {
    let mut ids = Vec::new();
    let mut in_code = false;
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
        } else if !in_code && line.starts_with('#') {
            ids.push(heading_id(line.trim_start_matches('#').trim()));
        }
    }
    ids
}

/// Every `](target)` of a document outside code blocks and code spans.
fn link_targets(text: &str) -> Vec<String> {
    let mut targets = Vec::new();
    let mut in_code = false;
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        // Code spans hold examples, not links.
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        let mut rest = prose.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let end = after.find(')').unwrap_or(after.len());
            targets.push(after[..end].to_owned());
            rest = &after[end..];
        }
    }
    targets
}

#[test]
fn every_chapter_is_in_the_summary_and_every_link_resolves() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the repository")
        .to_path_buf();
    let listed = chapters(&repo);
    for chapter in &listed {
        assert!(
            chapter.is_file(),
            "SUMMARY.md lists {}, which is not there",
            chapter.display()
        );
    }
    let book = repo.join("docs/src");
    for entry in std::fs::read_dir(&book).expect("reads docs/src") {
        let path = entry.expect("an entry").path();
        if path.extension().is_some_and(|e| e == "md") && !path.ends_with("SUMMARY.md") {
            assert!(
                listed.contains(&path),
                "{} is in no chapter of SUMMARY.md: a reader of the book never finds it",
                path.display()
            );
        }
    }
    let mut checked = 0;
    for document in std::iter::once(repo.join("README.md")).chain(listed) {
        let text = std::fs::read_to_string(&document).expect("reads the document");
        let dir = document.parent().expect("a directory");
        for target in link_targets(&text) {
            if target.starts_with("http://")
                || target.starts_with("https://")
                || target.starts_with("mailto:")
            {
                continue;
            }
            let (file, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let linked = if file.is_empty() {
                document.clone()
            } else {
                dir.join(file)
            };
            assert!(
                linked.exists(),
                "{}: the link `{target}` names {}, which is not there",
                document.display(),
                linked.display()
            );
            if !anchor.is_empty() {
                let ids = heading_ids(&std::fs::read_to_string(&linked).expect("reads the target"));
                assert!(
                    ids.iter().any(|id| id == anchor),
                    "{}: the link `{target}` names no heading of {} (its ids: {ids:?})",
                    document.display(),
                    linked.display()
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} links were found");
}

#[test]
fn heading_ids_are_mdbooks() {
    assert_eq!(
        heading_id("What the envelope guarantees"),
        "what-the-envelope-guarantees"
    );
    assert_eq!(
        heading_id("`motion-cli stream` options"),
        "motion-cli-stream-options"
    );
    assert_eq!(heading_id("Zenoh (peer, 1.x)"), "zenoh-peer-1x");
    assert_eq!(heading_id("See [Security](security.md)"), "see-security");
}
