//! `motion-server tune`: search a washout's parameters on recordings or CSV maneuvers
//! ([`motion_server::tuning`]), write the tuned configuration as TOML and print the comparison
//! with the start, on held-out maneuvers too.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::{Context as _, bail};
use motion_server::config_source;
use motion_server::tuning::{self, Bounds, Maneuver, Parameter, SearchMethod, TuneSpec};

/// `tune`'s options.
#[derive(clap::Args)]
pub struct TuneArgs {
    /// A maneuver to tune on: a session's recording (`.mcap`) or a vehicle-state CSV
    /// (repeatable).
    #[arg(long, required = true)]
    input: Vec<PathBuf>,
    /// A maneuver to compare the start and the result on, not used by the search (repeatable).
    #[arg(long)]
    held_out: Vec<PathBuf>,
    /// The starting washout: a preset name or a TOML file.
    #[arg(long)]
    cueing: String,
    /// The platform: a preset name or a TOML file.
    #[arg(long, default_value = "stewart-utias")]
    platform: String,
    /// A parameter to search, `KEY=LO..HI` or `KEY=LO..HI:log` (repeatable) [default: the
    /// washout's own set, listed in docs/src/tuning.md].
    #[arg(long)]
    parameter: Vec<String>,
    /// Evaluations at most (each replays every --input).
    #[arg(long, default_value_t = 200)]
    evaluations: usize,
    /// How to search: `cma-es` (global, restarted while evaluations remain) or `nelder-mead`
    /// (local, from the start).
    #[arg(long, default_value = SearchMethod::default().name())]
    search: String,
    /// The seed of the search's random draws: the same seed and inputs give the same result.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Threads replaying at once [default: the machine's cores].
    #[arg(long)]
    threads: Option<usize>,
    /// Largest share of any maneuver's rows the envelope may limit [default: on each maneuver,
    /// no more rows than the start has limited on it].
    #[arg(long)]
    max_limited_share: Option<f64>,
    /// Largest peak use of any position, velocity or acceleration limit, %.
    #[arg(long, default_value_t = 100.0)]
    max_limit_use: f64,
    /// Where to write the tuned configuration (TOML).
    #[arg(long)]
    out: PathBuf,
    /// Also write the comparison as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
}

/// Runs the search with a progress bar and writes the result.
pub fn run(args: &TuneArgs) -> anyhow::Result<()> {
    let Some(search) = SearchMethod::from_name(&args.search) else {
        bail!("--search {}: must be cma-es or nelder-mead", args.search);
    };
    let (_, cueing_toml) = config_source::cueing_and_text(&args.cueing)?;
    let platform = config_source::platform(&args.platform)?;
    let read = |paths: &[PathBuf]| -> anyhow::Result<Vec<Maneuver>> {
        paths
            .iter()
            .map(|p| Maneuver::from_file(p).map_err(anyhow::Error::from))
            .collect()
    };
    let maneuvers = read(&args.input)?;
    let held_out = read(&args.held_out)?;
    let parameters = args
        .parameter
        .iter()
        .map(|p| Parameter::parse(p))
        .collect::<Result<Vec<_>, _>>()?;
    if args.evaluations == 0 {
        bail!("--evaluations 0: give at least 1");
    }
    if !(args.max_limit_use > 0.0 && args.max_limit_use.is_finite()) {
        bail!(
            "--max-limit-use {} is out of range: must be > 0 %",
            args.max_limit_use
        );
    }
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let max_limited_fraction = match args.max_limited_share {
        Some(share) if (0.0..=1.0).contains(&share) => Some(share),
        Some(share) => bail!("--max-limited-share {share} is out of range: must be in [0, 1]"),
        None => None,
    };
    let spec = TuneSpec {
        cueing_toml,
        platform,
        parameters,
        maneuvers,
        held_out,
        bounds: Bounds {
            max_limited_fraction,
            max_limit_use_percent: args.max_limit_use,
        },
        evaluations: args.evaluations,
        search,
        seed: args.seed,
        threads: threads.max(1),
    };
    let bar = indicatif::ProgressBar::new(args.evaluations as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} evaluations, {elapsed} (best {msg})",
        )
        .context("progress style")?,
    );
    let progress = |done: usize, _total: usize, best: f64| {
        bar.set_position(done as u64);
        bar.set_message(format!("{best:.4}"));
    };
    let stop = AtomicBool::new(false);
    let tuned = tuning::tune(&spec, &progress, &stop);
    bar.finish_and_clear();
    let tuned = tuned?;
    let text = tuning::annotated(&tuned, &spec, &args.cueing);
    std::fs::write(&args.out, &text).with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&tuning::report_json(&tuned, &spec))?;
        std::fs::write(path, json + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    for (p, from, to) in &tuned.values {
        println!("{:<32}{from:>12.5} -> {to:.5}", p.key);
    }
    print!("{}", tuning::table(&tuned, &spec));
    println!("wrote {}", args.out.display());
    Ok(())
}
