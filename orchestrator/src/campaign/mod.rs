//! Campaigns: Monte Carlo and grid studies over any scenario field.
//!
//! A campaign file names a base scenario, a seed, a number of runs (or a full grid) and any
//! number of `[[vary]]` entries, each over any `--set` key. Run `i`'s resolved scenario is a pure
//! function of (campaign file, `i`): its `--set` values are drawn from counter-based streams
//! of the campaign seed ([`crate::random`]), so the same index gives the same scenario, and so
//! the same trace digest, on any machine and in any order. [`Campaign::run`] gives them;
//! [`Campaign::scenario`] resolves them exactly as `quadbench run <scenario> --set …` would, which
//! is the command that reproduces a run.
//!
//! Where the runs are carried out (one process, a pool of workers, Slurm array tasks,
//! Kubernetes indexed jobs) is not this module's business: [`store`] is the folder layout they
//! all share, with atomic writes, so that a killed worker never leaves a half-written result.

mod file;
pub mod store;

use crate::random::Stream;
use crate::scenario::{self, Loaded, ScenarioError};

pub use file::{BUILTIN, builtin_names};

/// How a varied value is drawn for each run.
#[derive(Clone, Debug, PartialEq)]
pub enum Draw {
    /// One of these (a grid axis, or a uniform choice in a Monte Carlo campaign).
    Values(Vec<toml::Value>),
    /// Uniform on `[lo, hi]`.
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// `exp` of a uniform on `[ln lo, ln hi]`.
    LogUniform {
        /// Lower bound (> 0).
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Normal, truncated to `[lo, hi]` (redrawn until inside).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        std: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A fresh seed per run (an integer in `0..2³¹`).
    Seeds,
}

/// One `[[vary]]` entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Vary {
    /// The key as written (`plant.mass_kg`, `initial.pos_world_m[0]`).
    pub key: String,
    /// The scenario key that is set (the key without an element index).
    pub set_key: String,
    /// The element of an array the key names, if it names one.
    pub element: Option<usize>,
    /// How the value is drawn.
    pub draw: Draw,
    /// The drawn number multiplies the base scenario's value (every element of an array).
    pub relative: bool,
    /// The base scenario's value at `set_key`.
    base: toml::Value,
}

/// How many runs, and how indices map to values.
#[derive(Clone, Debug, PartialEq)]
pub enum Mode {
    /// `runs` independent draws.
    MonteCarlo {
        /// How many.
        runs: u64,
    },
    /// Every combination of the `values` entries (the first varies slowest), `repeat` times each.
    Grid {
        /// Runs per grid point (with fresh draws for the other entries).
        repeat: u64,
    },
}

/// A loaded, checked campaign.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// Its name.
    pub name: String,
    /// What it studies.
    pub description: String,
    /// `builtin:<name>` or the file path.
    pub origin: String,
    /// The campaign file's text.
    pub source: String,
    /// The base scenario as `quadbench run` takes it: a built-in name, or an absolute path.
    pub scenario_ref: String,
    /// The base scenario, with the fixed `sets` applied.
    pub base: Loaded,
    /// Seed of every draw.
    pub seed: u64,
    /// Runs or grid.
    pub mode: Mode,
    /// Overrides every run gets.
    pub sets: Vec<String>,
    /// The varied keys.
    pub vary: Vec<Vary>,
}

/// One run of a campaign: its index and its `--set` values.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// The index, `0..len`.
    pub index: u64,
    /// Per `[[vary]]` entry: its key as written and the value it gets (TOML).
    pub values: Vec<(String, String)>,
    /// Every `--set` of the run: the campaign's fixed ones, then the varied ones.
    pub sets: Vec<String>,
}

/// Where each entry's draws come from: one stream per entry, so adding an entry does not
/// change the others' values.
const STREAM_BASE: u64 = 0x4341_4d50_0000_0000;
/// Largest per-run seed (TOML integers are signed; small ones read well).
const MAX_SEED: u64 = (1 << 31) - 1;
/// A truncated normal redraws at most this often, then takes the nearest bound.
const NORMAL_TRIES: u64 = 64;

impl Campaign {
    /// How many runs it has.
    pub fn len(&self) -> u64 {
        match self.mode {
            Mode::MonteCarlo { runs } => runs,
            Mode::Grid { repeat } => self.grid_points() * repeat,
        }
    }

    /// Whether it has no runs (never, once loaded).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn grid_points(&self) -> u64 {
        self.vary
            .iter()
            .filter_map(|v| match &v.draw {
                Draw::Values(values) => Some(values.len() as u64),
                _ => None,
            })
            .product()
    }

    /// Run `index`'s values (`index < len`).
    pub fn run(&self, index: u64) -> RunSpec {
        // A grid point in mixed radix over the `values` entries, the first slowest.
        let mut point = match self.mode {
            Mode::Grid { repeat } => Some(index / repeat.max(1)),
            Mode::MonteCarlo { .. } => None,
        };
        let sizes: Vec<u64> = self
            .vary
            .iter()
            .filter_map(|v| if let Draw::Values(x) = &v.draw { Some(x.len() as u64) } else { None })
            .collect();
        let mut radix: Vec<u64> = Vec::with_capacity(sizes.len());
        if let Some(p) = point.as_mut() {
            let mut rest = *p;
            for (i, _) in sizes.iter().enumerate() {
                let below: u64 = sizes[i + 1..].iter().product();
                radix.push(rest / below.max(1));
                rest %= below.max(1);
            }
        }
        let mut values = Vec::with_capacity(self.vary.len());
        let mut axis = 0;
        for (e, v) in self.vary.iter().enumerate() {
            let stream = Stream::new(self.seed, STREAM_BASE + e as u64);
            let drawn = match &v.draw {
                Draw::Values(x) => {
                    let pick = match point {
                        Some(_) => radix[axis],
                        None => stream.below_or_equal(index, 0, x.len() as u64 - 1),
                    };
                    axis += 1;
                    Drawn::Value(x[pick as usize].clone())
                }
                Draw::Uniform { lo, hi } => Drawn::Number(lo + stream.uniform(index, 0) * (hi - lo)),
                Draw::LogUniform { lo, hi } => {
                    Drawn::Number((lo.ln() + stream.uniform(index, 0) * (hi.ln() - lo.ln())).exp())
                }
                Draw::Normal { mean, std, lo, hi } => {
                    let inside = (0..NORMAL_TRIES)
                        .map(|lane| mean + std * stream.normal(index, lane))
                        .find(|x| (*lo..=*hi).contains(x));
                    Drawn::Number(inside.unwrap_or_else(|| mean.clamp(*lo, *hi)))
                }
                Draw::Seeds => Drawn::Value(toml::Value::Integer(stream.below_or_equal(index, 0, MAX_SEED) as i64)),
            };
            values.push((v.key.clone(), v.value_of(drawn).to_string()));
        }
        let mut sets = self.sets.clone();
        for (v, (_, value)) in self.vary.iter().zip(&values) {
            sets.push(format!("{}={value}", v.set_key));
        }
        RunSpec { index, values, sets }
    }

    /// Run `index`'s scenario, resolved as `quadbench run` resolves it from
    /// [`Campaign::command`]'s arguments.
    pub fn scenario(&self, index: u64) -> Result<Loaded, ScenarioError> {
        scenario::load(&self.scenario_ref, &self.run(index).sets)
    }

    /// The command line that flies run `index` on its own (same digest), shell-quoted.
    pub fn command(&self, index: u64) -> String {
        let mut cmd = format!("quadbench run {} --inprocess", shell_quote(&self.scenario_ref));
        for set in self.run(index).sets {
            cmd.push_str(" --set ");
            cmd.push_str(&shell_quote(&set));
        }
        cmd
    }
}

/// A drawn number, or a value taken as it is.
enum Drawn {
    Number(f64),
    Value(toml::Value),
}

impl Vary {
    /// The key as a number axis: an array set whole is drawn by its first element.
    pub fn axis(&self) -> String {
        match (&self.base, self.element) {
            (toml::Value::Array(_), None) => format!("{}[0]", self.key),
            _ => self.key.clone(),
        }
    }

    /// The TOML value the run sets `set_key` to.
    fn value_of(&self, drawn: Drawn) -> toml::Value {
        let scale = |base: &toml::Value, x: f64| match base.as_float().or_else(|| base.as_integer().map(|i| i as f64)) {
            Some(b) if self.relative => toml::Value::Float(b * x),
            _ => toml::Value::Float(x),
        };
        let whole = |base: &toml::Value, d: &Drawn| match d {
            Drawn::Value(v) => v.clone(),
            Drawn::Number(x) => match base {
                toml::Value::Array(items) if self.relative => {
                    toml::Value::Array(items.iter().map(|b| scale(b, *x)).collect())
                }
                _ => scale(base, *x),
            },
        };
        match (self.element, &self.base) {
            (Some(i), toml::Value::Array(items)) => {
                let mut items = items.clone();
                if let Some(slot) = items.get_mut(i) {
                    *slot = whole(slot, &drawn);
                }
                toml::Value::Array(items)
            }
            _ => whole(&self.base, &drawn),
        }
    }
}

/// `s` as one shell word.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./:=+,@".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Loads a built-in campaign by name, or a campaign file by path, and checks it: every key,
/// bound and value, against the base scenario, before anything runs.
pub fn load(name_or_path: &str) -> Result<Campaign, ScenarioError> {
    file::load(name_or_path)
}

/// Parses and checks campaign TOML; `origin` names it in errors and locates relative paths.
pub fn parse(origin: &str, source: &str) -> Result<Campaign, ScenarioError> {
    file::parse(origin, source)
}

#[cfg(test)]
mod tests;
