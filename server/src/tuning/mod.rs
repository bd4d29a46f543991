//! Automatic tuning of a washout from logged maneuvers: search a cueing configuration's
//! parameters ([`parameters`]) to minimise the perceived-cue error of the fidelity report over
//! the maneuvers, within bounds on the share of rows the envelope limited and on the peak use of
//! any limit; then compare the start and the result on held-out maneuvers.
//!
//! - **Score** of a configuration: over the maneuvers, the mean of
//!   [`FidelityReport::perceived_score`] — the
//!   root mean square over the six channels of each channel's perceived RMS error (through the
//!   vestibular models, Machado & Góes eqs. 1–2) divided by its Table 1 threshold. Lower is
//!   better; 1 means an error at the threshold of perception on every channel.
//! - **Bounds**: a configuration is *feasible* when no maneuver has more of its rows limited by
//!   the envelope than the start has on it (or, given `max_limited_fraction`, than that share of
//!   its rows) and no coordinate's peak position, velocity or acceleration use exceeds
//!   `max_limit_use_percent`. The search minimises the score plus a penalty on the excess (so it
//!   can cross infeasible ground), but only a feasible configuration is ever returned: the best
//!   feasible one met, or an error when none was.
//! - **Search** ([`SearchMethod`]), on the parameters mapped to [0, 1] (log-scaled where the
//!   range spans decades), from the starting configuration's own values. By default CMA-ES
//!   (Hansen, "The CMA Evolution Strategy: A Tutorial", 2016; the `cmaes` crate) with a first
//!   step of 0.15 of each range, restarted with twice the population while evaluations remain
//!   (as in Auger & Hansen's IPOP, 2005, though from the best feasible point met rather than
//!   afresh): a global search that finds on the bundled maneuvers what a local one does not
//!   (docs/src/tuning.md). Or argmin's Nelder–Mead
//!   simplex, whose other vertices are steps of 0.1–0.2 of each range. Either draws from the
//!   seed. A point outside [0, 1] is evaluated at its projection plus a distance penalty. The
//!   budget counts evaluations.
//! - **Parallel, deterministic**: each evaluation replays the maneuvers through a
//!   [`SessionCore`] each (as `motion-server replay` does) on up to `threads` threads; the
//!   reports are combined in the maneuvers' order, so the result depends on the seed and the
//!   inputs only, never on the thread count or timing.

pub mod parameters;

use std::sync::atomic::{AtomicBool, Ordering};

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use motion_cueing::{CueingConfig, FidelityReport, PlatformConfig};
use motion_proto::v1::VehicleState;
use toml::Value;

use crate::session_core::{SessionCore, SessionParams};
use crate::wire::sample_from_wire;
pub use parameters::{Parameter, ParameterError};

/// Penalty per unit of bound excess (limited fraction, or limit use in hundreds of percent).
const INFEASIBLE_PENALTY: f64 = 100.0;

/// Penalty per unit of squared distance outside [0, 1] of the normalised parameters.
const OUTSIDE_PENALTY: f64 = 10.0;

/// Relative rounding allowed on a peak limit use (see [`Evaluation::feasible`]).
const LIMIT_USE_ROUNDING: f64 = 1e-9;

/// Cost of every point once the evaluation budget is spent.
const SPENT_COST: f64 = 1e9;

/// CMA-ES's first step size on the parameters' [0, 1] scale.
const CMA_ES_STEP: f64 = 0.15;

/// A CMA-ES run has converged (and the search restarts) once its best scores over recent
/// generations differ by less than this: a millionth of a perception threshold is no cue.
const CMA_ES_TOL_SCORE: f64 = 1e-6;

/// … or once its steps are below this share of every parameter's range.
const CMA_ES_TOL_STEP: f64 = 1e-4;

/// Cost of a configuration that does not validate or build.
const INVALID_COST: f64 = 1e6;

/// One maneuver: its name, its states and the session it is replayed in.
#[derive(Debug, Clone)]
pub struct Maneuver {
    /// Shown in tables (its file name).
    pub name: String,
    /// The vehicle states, in order.
    pub states: Vec<VehicleState>,
    /// Rate, engage time: the recorded session's, or the replay defaults for a CSV.
    pub params: SessionParams,
}

/// The bounds a tuned configuration must keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Largest share of any maneuver's accepted rows the envelope may limit, [0, 1]; `None`: no
    /// maneuver may have more rows limited than the start has on it.
    pub max_limited_fraction: Option<f64>,
    /// Largest peak use of any coordinate's position, velocity or acceleration limit, %.
    pub max_limit_use_percent: f64,
}

/// How the parameters are searched, both from the start's own values on [0, 1]ⁿ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SearchMethod {
    /// CMA-ES (Hansen's covariance matrix adaptation, the `cmaes` crate), restarted with a
    /// doubled population while evaluations remain (IPOP): a global search.
    #[default]
    CmaEs,
    /// argmin's Nelder–Mead simplex: a local search, cheap on few parameters.
    NelderMead,
}

impl SearchMethod {
    /// The name `--search` and the REST body use.
    pub fn name(self) -> &'static str {
        match self {
            Self::NelderMead => "nelder-mead",
            Self::CmaEs => "cma-es",
        }
    }

    /// The method of a name.
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::CmaEs, Self::NelderMead]
            .into_iter()
            .find(|m| m.name() == name)
    }
}

/// What to tune.
#[derive(Debug, Clone)]
pub struct TuneSpec {
    /// The starting configuration, TOML.
    pub cueing_toml: String,
    /// The platform.
    pub platform: PlatformConfig,
    /// The searched parameters (empty: the washout's [`parameters::defaults`]).
    pub parameters: Vec<Parameter>,
    /// The maneuvers the score is taken on.
    pub maneuvers: Vec<Maneuver>,
    /// The maneuvers the result is compared on, not used by the search.
    pub held_out: Vec<Maneuver>,
    /// The bounds.
    pub bounds: Bounds,
    /// Evaluations at most.
    pub evaluations: usize,
    /// How the parameters are searched.
    pub search: SearchMethod,
    /// The seed of the search's random draws (the first simplex, or CMA-ES's samples).
    pub seed: u64,
    /// Threads replaying at once.
    pub threads: usize,
}

/// A tuning that could not run or found nothing.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The starting configuration does not parse or validate.
    #[error("the starting configuration: {0}")]
    Start(#[from] motion_cueing::ConfigError),
    /// A parameter is wrong.
    #[error(transparent)]
    Parameter(#[from] ParameterError),
    /// The starting configuration's TOML is not a table.
    #[error("the starting configuration is not TOML: {0}")]
    Toml(String),
    /// Nothing to tune or nothing to tune on.
    #[error("{0}")]
    Empty(&'static str),
    /// The search failed.
    #[error("the search failed: {0}")]
    Search(String),
    /// No configuration met the bounds, the start included.
    #[error(
        "no configuration within the bounds was found ({}, limit use ≤ \
         {max_limit_use_percent} %); the start has a largest limited share of \
         {start_limited_fraction:.4} and a peak limit use of {start_limit_use_percent:.1} %",
        limited_bound(*.max_limited_fraction)
    )]
    NoneFeasible {
        /// The bound.
        max_limited_fraction: Option<f64>,
        /// The bound.
        max_limit_use_percent: f64,
        /// The start's.
        start_limited_fraction: f64,
        /// The start's.
        start_limit_use_percent: f64,
    },
    /// Stopped by the caller.
    #[error("stopped")]
    Stopped,
}

/// The limited-rows bound, in words.
fn limited_bound(max_limited_fraction: Option<f64>) -> String {
    max_limited_fraction.map_or_else(
        || "no maneuver limited on more rows than the start".to_owned(),
        |share| format!("limited share ≤ {share}"),
    )
}

/// How one configuration did over a set of maneuvers.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Mean [`FidelityReport::perceived_score`] over the maneuvers.
    pub score: f64,
    /// Per maneuver, its perceived score.
    pub per_maneuver: Vec<f64>,
    /// Per maneuver, its rows the envelope limited.
    pub limited_rows: Vec<u64>,
    /// Per maneuver, the share of its accepted rows the envelope limited.
    pub limited_fractions: Vec<f64>,
    /// The largest peak limit use of any coordinate on any maneuver, %.
    pub limit_use_percent: f64,
}

/// The bounds resolved against the start on the tuning maneuvers: per maneuver the largest
/// limited fraction allowed, and the largest limit use.
/// (A maneuver's accepted rows are the same whatever the washout, so a fraction no larger than
/// the start's is no more rows than the start's.)
struct Caps {
    max_limited_fractions: Vec<f64>,
    limit_use_percent: f64,
}

impl Caps {
    fn new(bounds: &Bounds, start: &Evaluation) -> Self {
        Self {
            max_limited_fractions: bounds.max_limited_fraction.map_or_else(
                || start.limited_fractions.clone(),
                |share| vec![share; start.limited_fractions.len()],
            ),
            // A coordinate the envelope holds at its limit reads 100 % to rounding, 1e-12 over:
            // the use is compared to the bound with a relative 1e-9.
            limit_use_percent: bounds.max_limit_use_percent * (1.0 + LIMIT_USE_ROUNDING),
        }
    }
}

impl Evaluation {
    /// The largest limited fraction of any maneuver.
    pub fn limited_fraction(&self) -> f64 {
        self.limited_fractions.iter().copied().fold(0.0, f64::max)
    }

    /// Within the bounds.
    fn feasible(&self, caps: &Caps) -> bool {
        self.limited_fractions
            .iter()
            .zip(&caps.max_limited_fractions)
            .all(|(share, cap)| share <= cap)
            && self.limit_use_percent <= caps.limit_use_percent
    }

    /// The score plus a penalty on the bounds' excess.
    fn cost(&self, caps: &Caps) -> f64 {
        let excess = self
            .limited_fractions
            .iter()
            .zip(&caps.max_limited_fractions)
            .map(|(share, cap)| (share - cap).max(0.0))
            .sum::<f64>()
            + (self.limit_use_percent - caps.limit_use_percent).max(0.0) / 100.0;
        self.score + INFEASIBLE_PENALTY * excess
    }
}

/// What a tuning found.
#[derive(Debug, Clone)]
pub struct Tuned {
    /// The tuned configuration, TOML (validated).
    pub cueing_toml: String,
    /// The parameters searched, with the start's and the result's values.
    pub values: Vec<(Parameter, f64, f64)>,
    /// The start on the tuning maneuvers.
    pub start: Evaluation,
    /// The result on the tuning maneuvers.
    pub result: Evaluation,
    /// The start and the result on the held-out maneuvers (absent without any).
    pub held_out: Option<(Evaluation, Evaluation)>,
    /// Evaluations made.
    pub evaluations: usize,
}

/// The largest peak use of any limit in a report, %.
fn peak_limit_use(report: &FidelityReport) -> f64 {
    report
        .limits
        .iter()
        .flat_map(|l| {
            [
                l.peak_position_percent,
                l.peak_velocity_percent,
                l.peak_acceleration_percent,
            ]
        })
        .fold(0.0, f64::max)
}

/// Replays one maneuver through a configuration, as `motion-server replay` does.
pub fn replay(
    cueing: &CueingConfig,
    platform: &PlatformConfig,
    maneuver: &Maneuver,
) -> Result<FidelityReport, motion_cueing::ConfigError> {
    let mut session = SessionCore::new(cueing, platform, maneuver.params)?;
    for state in &maneuver.states {
        if session.on_sample(sample_from_wire(state)).is_none() {
            break;
        }
    }
    Ok(session.report())
}

/// Scores a configuration on `maneuvers`, replaying them on up to `threads` threads.
pub fn evaluate(
    cueing: &CueingConfig,
    platform: &PlatformConfig,
    maneuvers: &[Maneuver],
    threads: usize,
) -> Result<Evaluation, motion_cueing::ConfigError> {
    let threads = threads.clamp(1, maneuvers.len().max(1));
    let mut reports: Vec<Option<Result<FidelityReport, motion_cueing::ConfigError>>> =
        (0..maneuvers.len()).map(|_| None).collect();
    let chunk = maneuvers.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        for (worker, slots) in reports.chunks_mut(chunk).enumerate() {
            let first = worker * chunk;
            scope.spawn(move || {
                for (k, slot) in slots.iter_mut().enumerate() {
                    *slot = Some(replay(cueing, platform, &maneuvers[first + k]));
                }
            });
        }
    });
    let mut per_maneuver = Vec::with_capacity(maneuvers.len());
    let mut limited_rows = Vec::with_capacity(maneuvers.len());
    let mut limited_fractions = Vec::with_capacity(maneuvers.len());
    let mut limit_use_percent: f64 = 0.0;
    for report in reports {
        let report = report.expect("every maneuver replayed")?;
        per_maneuver.push(report.perceived_score());
        limited_rows.push(report.limited);
        limited_fractions.push(report.limited_fraction);
        limit_use_percent = limit_use_percent.max(peak_limit_use(&report));
    }
    let score = per_maneuver.iter().sum::<f64>() / per_maneuver.len().max(1) as f64;
    Ok(Evaluation {
        score,
        per_maneuver,
        limited_rows,
        limited_fractions,
        limit_use_percent,
    })
}

/// A deterministic generator for the first simplex (splitmix64).
struct SplitMix(u64);

impl SplitMix {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The search's cost function: a point of [0, 1]ⁿ → a configuration → its cost.
struct Search<'a> {
    spec: &'a TuneSpec,
    parameters: &'a [Parameter],
    /// Which parameters take integers only.
    integer: &'a [bool],
    tree: &'a Value,
    /// The bounds, resolved against the start.
    caps: &'a Caps,
    /// Evaluations so far, and the best feasible one.
    state: &'a std::sync::Mutex<SearchState>,
    progress: &'a (dyn Fn(usize, usize, f64) + Sync),
    stop: &'a AtomicBool,
}

struct SearchState {
    evaluations: usize,
    best: Option<(Vec<f64>, Evaluation)>,
}

/// The configuration at `point` of the parameters' ranges (each coordinate clamped to [0, 1]),
/// with its TOML.
fn config_at(
    tree: &Value,
    parameters: &[Parameter],
    integer: &[bool],
    point: &[f64],
) -> Result<(CueingConfig, String), TuneError> {
    let mut tree = tree.clone();
    for ((p, &u), &integer) in parameters.iter().zip(point).zip(integer) {
        let mut value = p.value_at(u);
        // An integer key rounds to the nearest integer inside its range (when it holds one).
        if integer && p.lo.ceil() <= p.hi.floor() {
            value = value.round().clamp(p.lo.ceil(), p.hi.floor());
        }
        parameters::set(&mut tree, &p.key, value, integer)?;
    }
    let text = toml::to_string(&tree).map_err(|e| TuneError::Toml(e.to_string()))?;
    Ok((CueingConfig::from_toml(&text)?, text))
}

impl CostFunction for Search<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, point: &Self::Param) -> Result<f64, argmin::core::Error> {
        {
            // Past the budget (or once stopped) every point costs the same and nothing is
            // replayed, so the simplex runs out its iterations, or the CMA-ES run its function
            // evaluations, at once. Never an error: argmin's Nelder–Mead unwraps the cost of a
            // shrink step.
            let state = self.state.lock().expect("search state");
            if state.evaluations >= self.spec.evaluations || self.stop.load(Ordering::Relaxed) {
                return Ok(SPENT_COST);
            }
        }
        let outside: f64 = point.iter().map(|&u| (u - u.clamp(0.0, 1.0)).powi(2)).sum();
        let evaluation = config_at(self.tree, self.parameters, self.integer, point)
            .ok()
            .and_then(|(config, _)| {
                evaluate(
                    &config,
                    &self.spec.platform,
                    &self.spec.maneuvers,
                    self.spec.threads,
                )
                .ok()
            });
        let cost = evaluation
            .as_ref()
            .map_or(INVALID_COST, |e| e.cost(self.caps))
            + OUTSIDE_PENALTY * outside;
        let mut state = self.state.lock().expect("search state");
        state.evaluations += 1;
        if let Some(evaluation) = evaluation
            && evaluation.feasible(self.caps)
            && state
                .best
                .as_ref()
                .is_none_or(|(_, best)| evaluation.score < best.score)
        {
            let clamped: Vec<f64> = point.iter().map(|u| u.clamp(0.0, 1.0)).collect();
            state.best = Some((clamped, evaluation));
        }
        let best = state.best.as_ref().map_or(f64::NAN, |(_, e)| e.score);
        (self.progress)(state.evaluations, self.spec.evaluations, best);
        Ok(cost)
    }
}

/// Nelder–Mead from the start; the other vertices step 0.1–0.2 of each range, drawn from the
/// seed.
fn nelder_mead(search: Search<'_>, start_point: &[f64], spec: &TuneSpec) -> Result<(), String> {
    let mut random = SplitMix(spec.seed);
    let mut simplex = vec![start_point.to_vec()];
    for i in 0..start_point.len() {
        let mut vertex = start_point.to_vec();
        let step = 0.1 + 0.1 * random.unit();
        vertex[i] = if vertex[i] + step <= 1.0 {
            vertex[i] + step
        } else {
            vertex[i] - step
        };
        simplex.push(vertex);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-6)
        .map_err(|e| e.to_string())?;
    Executor::new(search, solver)
        .configure(|state| state.max_iters(spec.evaluations as u64))
        .run()
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// CMA-ES on the search's cost (see [`cma_es_restarts`]).
fn cma_es(search: &Search<'_>, start_point: &[f64], spec: &TuneSpec) -> Result<(), String> {
    let spent = || {
        if search.stop.load(Ordering::Relaxed) {
            spec.evaluations
        } else {
            search.state.lock().expect("search state").evaluations
        }
    };
    let best = || {
        let state = search.state.lock().expect("search state");
        state.best.as_ref().map(|(point, _)| point.clone())
    };
    let cost = |point: &[f64]| search.cost(&point.to_vec()).unwrap_or(SPENT_COST);
    cma_es_restarts(
        &cost,
        &spent,
        &best,
        start_point,
        spec.evaluations,
        spec.seed,
    )
    .map(|_| ())
}

/// CMA-ES on `cost` from `start` with a step of [`CMA_ES_STEP`]; when a run converges with
/// evaluations left (`spent()` below `budget`), it restarts from `best()` (the best feasible
/// point so far, or where it started) with twice the population and the next seed, until the
/// budget is spent. Returns the number of runs.
fn cma_es_restarts(
    cost: &dyn Fn(&[f64]) -> f64,
    spent: &dyn Fn() -> usize,
    best: &dyn Fn() -> Option<Vec<f64>>,
    start: &[f64],
    budget: usize,
    seed: u64,
) -> Result<u64, String> {
    let mut population = 4 + (3.0 * (start.len() as f64).ln()).floor() as usize;
    let mut mean = start.to_vec();
    let mut runs = 0;
    loop {
        let spent = spent();
        if spent >= budget {
            return Ok(runs);
        }
        let mut cma = cmaes::CMAESOptions::new(mean.clone(), CMA_ES_STEP)
            .population_size(population)
            .seed(seed.wrapping_add(runs))
            .max_function_evals(budget - spent)
            .tol_fun(CMA_ES_TOL_SCORE)
            .tol_x(CMA_ES_TOL_STEP)
            .build(|x: &cmaes::DVector<f64>| cost(x.as_slice()))
            .map_err(|e| format!("{e:?}"))?;
        cma.run();
        runs += 1;
        if let Some(point) = best() {
            mean = point;
        }
        population *= 2;
    }
}

/// Runs a tuning. `progress(done, total, best_score)` is called after every evaluation;
/// setting `stop` ends the search at the next one (the result is then [`TuneError::Stopped`]).
pub fn tune(
    spec: &TuneSpec,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
    stop: &AtomicBool,
) -> Result<Tuned, TuneError> {
    if spec.maneuvers.is_empty() {
        return Err(TuneError::Empty("no maneuver to tune on"));
    }
    let start_config = CueingConfig::from_toml(&spec.cueing_toml)?;
    let tree: Value =
        toml::from_str(&spec.cueing_toml).map_err(|e| TuneError::Toml(e.to_string()))?;
    let algorithm = tree
        .get("algorithm")
        .and_then(Value::as_str)
        .unwrap_or_default()
        .to_owned();
    let parameters = if spec.parameters.is_empty() {
        parameters::defaults(&algorithm, &tree)
    } else {
        spec.parameters.clone()
    };
    if parameters.is_empty() {
        return Err(TuneError::Empty(
            "no parameter to search: give them with --parameter KEY=LO..HI",
        ));
    }
    let mut start_point = Vec::with_capacity(parameters.len());
    for p in &parameters {
        p.check()?;
        let value = parameters::get(&tree, &p.key)
            .ok_or_else(|| ParameterError::NoSuchKey { key: p.key.clone() })?;
        start_point.push(p.position_of(value));
    }
    let start = evaluate(&start_config, &spec.platform, &spec.maneuvers, spec.threads)?;
    let caps = Caps::new(&spec.bounds, &start);
    let integer: Vec<bool> = parameters
        .iter()
        .map(|p| {
            parameters::is_integer(&tree, &p.key, |t| {
                toml::to_string(t).is_ok_and(|text| CueingConfig::from_toml(&text).is_ok())
            })
        })
        .collect();

    let state = std::sync::Mutex::new(SearchState {
        evaluations: 0,
        best: None,
    });
    let search = Search {
        spec,
        parameters: &parameters,
        integer: &integer,
        tree: &tree,
        caps: &caps,
        state: &state,
        progress,
        stop,
    };
    let outcome = match spec.search {
        SearchMethod::NelderMead => nelder_mead(search, &start_point, spec),
        SearchMethod::CmaEs => cma_es(&search, &start_point, spec),
    };
    if stop.load(Ordering::Relaxed) {
        return Err(TuneError::Stopped);
    }
    let state = state.into_inner().expect("search state");
    if let Err(e) = &outcome {
        return Err(TuneError::Search(e.clone()));
    }
    let evaluations = state.evaluations;
    // The start competes too: a search that found nothing better, or nothing feasible, returns
    // the start as it was given when it is feasible.
    let (tuned_config, cueing_toml, point, result) = match state.best {
        Some((point, result)) if !(start.feasible(&caps) && start.score <= result.score) => {
            let (config, text) = config_at(&tree, &parameters, &integer, &point)?;
            (config, text, point, result)
        }
        _ if start.feasible(&caps) => (
            start_config.clone(),
            spec.cueing_toml.clone(),
            start_point.clone(),
            start.clone(),
        ),
        _ => {
            return Err(TuneError::NoneFeasible {
                max_limited_fraction: spec.bounds.max_limited_fraction,
                max_limit_use_percent: spec.bounds.max_limit_use_percent,
                start_limited_fraction: start.limited_fraction(),
                start_limit_use_percent: start.limit_use_percent,
            });
        }
    };
    let held_out = if spec.held_out.is_empty() {
        None
    } else {
        Some((
            evaluate(&start_config, &spec.platform, &spec.held_out, spec.threads)?,
            evaluate(&tuned_config, &spec.platform, &spec.held_out, spec.threads)?,
        ))
    };
    let tuned_tree: Value =
        toml::from_str(&cueing_toml).map_err(|e| TuneError::Toml(e.to_string()))?;
    let values = parameters
        .iter()
        .zip(&point)
        .map(|(p, &to)| {
            let from = parameters::get(&tree, &p.key).unwrap_or(f64::NAN);
            let to = parameters::get(&tuned_tree, &p.key).unwrap_or_else(|| p.value_at(to));
            (p.clone(), from, to)
        })
        .collect();
    Ok(Tuned {
        cueing_toml,
        values,
        start,
        result,
        held_out,
        evaluations,
    })
}

/// A maneuver file that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ManeuverError {
    /// The file could not be opened or read.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        error: std::io::Error,
    },
    /// The CSV is not a vehicle-state file.
    #[error("{path}: {error}")]
    Csv {
        /// The file.
        path: String,
        /// What is wrong, with the line and column.
        error: motion_proto::csv::CsvError,
    },
    /// The recording could not be read, or lacks its session's setup.
    #[error("{path}: {error}")]
    Recording {
        /// The file.
        path: String,
        /// What is wrong.
        error: String,
    },
    /// The file holds no state.
    #[error("{path}: no vehicle state")]
    Empty {
        /// The file.
        path: String,
    },
}

impl Maneuver {
    /// Reads a maneuver: a session's recording (`.mcap`, replayed with its recorded session's
    /// rate and engage time) or a vehicle-state CSV (with the replay defaults).
    pub fn from_file(path: &std::path::Path) -> Result<Self, ManeuverError> {
        let shown = path.display().to_string();
        let name = path
            .file_name()
            .map_or_else(|| shown.clone(), |n| n.to_string_lossy().into_owned());
        let is_recording = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
        let (states, params) = if is_recording {
            let recording = crate::recording::read(path).map_err(|e| ManeuverError::Recording {
                path: shown.clone(),
                error: e.to_string(),
            })?;
            let setup = crate::replay::RecordedSetup::of(&recording).map_err(|e| {
                ManeuverError::Recording {
                    path: shown.clone(),
                    error: e.to_string(),
                }
            })?;
            let params = SessionParams {
                max_consecutive_rejections: u32::MAX,
                ..setup.params
            };
            (recording.states, params)
        } else {
            let file = std::fs::File::open(path).map_err(|error| ManeuverError::Io {
                path: shown.clone(),
                error,
            })?;
            let states = motion_proto::csv::CsvStates::read_all(std::io::BufReader::new(file))
                .map_err(|error| ManeuverError::Csv {
                    path: shown.clone(),
                    error,
                })?;
            (states, SessionParams::replay())
        };
        if states.is_empty() {
            return Err(ManeuverError::Empty { path: shown });
        }
        Ok(Self {
            name,
            states,
            params,
        })
    }
}

/// The tuned configuration's TOML with a header saying where it came from, and its
/// `description` saying it was tuned.
pub fn annotated(tuned: &Tuned, spec: &TuneSpec, start_name: &str) -> String {
    let names: Vec<&str> = spec.maneuvers.iter().map(|m| m.name.as_str()).collect();
    let change = 100.0 * (tuned.result.score / tuned.start.score - 1.0);
    let mut header = format!(
        "# Tuned by `motion-server tune` from {start_name} (seed {}, {}, {} evaluations) on {}.\n\
         # Perceived-error score {:.4} -> {:.4} ({change:+.1} %); largest limited share {:.4}, \
         peak limit use {:.1} %.\n",
        spec.seed,
        spec.search.name(),
        tuned.evaluations,
        names.join(", "),
        tuned.start.score,
        tuned.result.score,
        tuned.result.limited_fraction(),
        tuned.result.limit_use_percent,
    );
    if let Some((start, result)) = &tuned.held_out {
        header += &format!(
            "# Held out ({}): {:.4} -> {:.4} ({:+.1} %).\n",
            spec.held_out
                .iter()
                .map(|m| m.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            start.score,
            result.score,
            100.0 * (result.score / start.score - 1.0)
        );
    }
    let body = match toml::from_str::<Value>(&tuned.cueing_toml) {
        Ok(mut tree) => {
            if let Some(table) = tree.as_table_mut() {
                let old = table
                    .get("description")
                    .and_then(Value::as_str)
                    .unwrap_or(start_name)
                    .to_owned();
                table.insert(
                    "description".into(),
                    Value::String(format!(
                        "{start_name} tuned by motion-server tune (seed {}, {}); the start: {old}",
                        spec.seed,
                        spec.search.name()
                    )),
                );
            }
            toml::to_string(&tree).unwrap_or_else(|_| tuned.cueing_toml.clone())
        }
        Err(_) => tuned.cueing_toml.clone(),
    };
    header + &body
}

/// The comparison of the start and the result, per maneuver (tuning and held-out) and in all,
/// as an aligned table.
pub fn table(tuned: &Tuned, spec: &TuneSpec) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<32}{:>12}{:>12}{:>10}{:>16}",
        "maneuver", "start", "tuned", "change", "rows limited"
    );
    let mut rows =
        |label: &str, maneuvers: &[Maneuver], start: &Evaluation, result: &Evaluation| {
            for (k, m) in maneuvers.iter().enumerate() {
                let (a, b) = (start.per_maneuver[k], result.per_maneuver[k]);
                let _ = writeln!(
                    s,
                    "{:<32}{a:>12.4}{b:>12.4}{:>9.1}%{:>16}",
                    format!("{label}{}", m.name),
                    100.0 * (b / a - 1.0),
                    format!("{} -> {}", start.limited_rows[k], result.limited_rows[k])
                );
            }
            let _ = writeln!(
                s,
                "{:<32}{:>12.4}{:>12.4}{:>9.1}%",
                format!("{label}mean"),
                start.score,
                result.score,
                100.0 * (result.score / start.score - 1.0)
            );
            let _ = writeln!(
                s,
                "{:<32}{:>12.4}{:>12.4}",
                format!("{label}largest limited share"),
                start.limited_fraction(),
                result.limited_fraction()
            );
            let _ = writeln!(
                s,
                "{:<32}{:>12}{:>12}",
                format!("{label}rows limited"),
                start.limited_rows.iter().sum::<u64>(),
                result.limited_rows.iter().sum::<u64>()
            );
        };
    rows("", &spec.maneuvers, &tuned.start, &tuned.result);
    if let Some((start, result)) = &tuned.held_out {
        rows("held out: ", &spec.held_out, start, result);
    }
    s
}

fn evaluation_json(maneuvers: &[Maneuver], e: &Evaluation) -> serde_json::Value {
    serde_json::json!({
        "score": e.score,
        "per_maneuver": maneuvers
            .iter()
            .zip(e.per_maneuver.iter().zip(&e.limited_rows))
            .map(|(m, (s, rows))| {
                serde_json::json!({"maneuver": m.name, "score": s, "limited_rows": rows})
            })
            .collect::<Vec<_>>(),
        "largest_limited_fraction": e.limited_fraction(),
        "peak_limit_use_percent": e.limit_use_percent,
    })
}

/// The comparison as JSON: the parameters' start and tuned values, and the start's and the
/// result's scores on the tuning and held-out maneuvers.
pub fn report_json(tuned: &Tuned, spec: &TuneSpec) -> serde_json::Value {
    serde_json::json!({
        "evaluations": tuned.evaluations,
        "search": spec.search.name(),
        "seed": spec.seed,
        "parameters": tuned
            .values
            .iter()
            .map(|(p, from, to)| serde_json::json!({
                "key": p.key, "lo": p.lo, "hi": p.hi, "log": p.log, "start": from, "tuned": to,
            }))
            .collect::<Vec<_>>(),
        "start": evaluation_json(&spec.maneuvers, &tuned.start),
        "tuned": evaluation_json(&spec.maneuvers, &tuned.result),
        "held_out": tuned.held_out.as_ref().map(|(start, result)| serde_json::json!({
            "start": evaluation_json(&spec.held_out, start),
            "tuned": evaluation_json(&spec.held_out, result),
        })),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a bowl a CMA-ES run converges long before 3000 evaluations: the search restarts with
    /// what is left, and ends at the bowl's bottom.
    #[test]
    fn cma_es_restarts_until_its_budget_is_spent() {
        const BUDGET: usize = 3000;
        let bottom = [0.3, 0.7, 0.5];
        let record = std::sync::Mutex::new((0usize, None::<(Vec<f64>, f64)>));
        let cost = |x: &[f64]| {
            let mut record = record.lock().expect("record");
            if record.0 >= BUDGET {
                return SPENT_COST;
            }
            record.0 += 1;
            let f: f64 = x.iter().zip(&bottom).map(|(a, b)| (a - b).powi(2)).sum();
            if record.1.as_ref().is_none_or(|(_, best)| f < *best) {
                record.1 = Some((x.to_vec(), f));
            }
            f
        };
        let spent = || record.lock().expect("record").0;
        let best = || {
            record
                .lock()
                .expect("record")
                .1
                .as_ref()
                .map(|(x, _)| x.clone())
        };
        let runs = cma_es_restarts(&cost, &spent, &best, &[0.5; 3], BUDGET, 1).expect("runs");
        assert!(runs >= 2, "{runs} run(s)");
        let found = best().expect("a best point");
        for (x, b) in found.iter().zip(&bottom) {
            assert!((x - b).abs() < 1e-3, "{found:?}");
        }
    }
}
