//! Scenarios: everything a run needs, as TOML. Unknown fields are refused; every error names the
//! file, the line (where there is one) and the field.

use std::path::{Path, PathBuf};

use controller::ControllerParams;
use estimator::EstimatorParams;
use plant::{InitialState, PlantParams};
use serde::{Deserialize, Serialize};

use crate::faults::FaultConfig;
use crate::reference::ReferenceConfig;
use crate::wind::WindConfig;

/// The built-in scenarios, embedded in the binary: `(name, TOML)`.
pub const BUILTIN: &[(&str, &str)] = &[
    ("paper-calm", include_str!("../scenarios/paper-calm.toml")),
    ("paper-wind", include_str!("../scenarios/paper-wind.toml")),
    ("paper-wind-smc", include_str!("../scenarios/paper-wind-smc.toml")),
    ("gusty-dryden", include_str!("../scenarios/gusty-dryden.toml")),
    ("lossy-link", include_str!("../scenarios/lossy-link.toml")),
    ("controller-reboot", include_str!("../scenarios/controller-reboot.toml")),
    ("sensor-faults", include_str!("../scenarios/sensor-faults.toml")),
];

/// The scenario `quadbench run` runs with no argument: the paper's headline case.
pub const DEFAULT_SCENARIO: &str = "paper-wind-smc";

/// A complete run description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used for the output folder.
    pub name: String,
    /// One line on what the scenario shows.
    #[serde(default)]
    pub description: String,
    /// Simulated duration, s. Default 40.
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// Control rate (one tick per period), Hz. Default 1000.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Seed of every random process of the run (faults, noise). Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Start of the window over which the summary's errors are computed, s. Default 10 s, or
    /// half the run when it is shorter than 20 s (see [`Scenario::settle_window_s`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_s: Option<f64>,
    /// The vehicle.
    #[serde(default)]
    pub plant: PlantParams,
    /// Initial state of the vehicle (every filter starts at zero).
    #[serde(default)]
    pub initial: InitialState,
    /// Desired trajectory.
    #[serde(default)]
    pub reference: ReferenceConfig,
    /// Disturbance acting on the vehicle.
    #[serde(default)]
    pub wind: WindConfig,
    /// More disturbances, added to `wind` (`[[disturbances]]`, same kinds).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disturbances: Vec<WindConfig>,
    /// Faults to inject (`[[faults]]`), scheduled in simulated time from `seed`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultConfig>,
    /// The built-in estimator's parameters.
    #[serde(default)]
    pub estimator: EstimatorParams,
    /// The built-in controller's parameters.
    #[serde(default)]
    pub controller: ControllerParams,
    /// Which program plays each role.
    #[serde(default)]
    pub components: Components,
    /// Supervision settings.
    #[serde(default)]
    pub run: RunSettings,
}

fn default_duration() -> f64 {
    40.0
}
fn default_rate() -> f64 {
    1000.0
}

/// One role's program: the built-in, or any command line.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComponentSpec {
    /// The program and its arguments. A path containing `/` is relative to the scenario file's
    /// folder; a bare name is looked up in `PATH`. Absent: the built-in component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
    /// Parameters of a swapped-in component, merged on top of its role's section in the
    /// parameter table it is handed (`params/<role>.toml`, see [`Scenario::role_params`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<toml::Table>,
}

/// The program of each role.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Components {
    /// The plant.
    pub plant: ComponentSpec,
    /// The estimator.
    pub estimator: ComponentSpec,
    /// The controller.
    pub controller: ComponentSpec,
}

/// How the orchestrator supervises a multi-process run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSettings {
    /// A component that makes no progress for this long (wall time) is declared stalled, s.
    /// Default 5.
    pub watchdog_s: f64,
    /// How long the components may take to start and connect, s. Default 20.
    pub startup_timeout_s: f64,
    /// Ticks the orchestrator publishes ahead of the last completed tick. Default 32.
    pub window_ticks: u32,
    /// How every process waits for its inputs: `block` (iceoryx2 events only), `spin` (poll and
    /// yield), `hybrid` (spin up to 50 µs, then block) or `hybrid:<µs>`. Default `hybrid`.
    pub wait: String,
    /// The envelope the flight must stay in: a run whose true state leaves it (or is not
    /// finite) stops there as `diverged`.
    pub abort_if: crate::envelope::AbortIf,
}

impl Default for RunSettings {
    fn default() -> Self {
        Self {
            watchdog_s: 5.0,
            startup_timeout_s: 20.0,
            window_ticks: 32,
            wait: "hybrid".into(),
            abort_if: Default::default(),
        }
    }
}

impl RunSettings {
    /// The parsed wait strategy (validated with the scenario).
    pub fn wait_strategy(&self) -> lockstep::WaitStrategy {
        lockstep::WaitStrategy::parse(&self.wait).unwrap_or_default()
    }
}

/// A scenario that could not be loaded: where and what.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{}: {field}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct ScenarioError {
    /// The file (or `builtin:<name>`, or `--set`).
    pub file: String,
    /// 1-based line, where known.
    pub line: Option<usize>,
    /// The dotted field path, or `(syntax)`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// A scenario with where it came from.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The scenario.
    pub scenario: Scenario,
    /// `builtin:<name>` or the file path.
    pub origin: String,
    /// The folder relative command paths resolve against.
    pub base_dir: PathBuf,
    /// The source text as given (before `--set`).
    pub source: String,
}

impl Scenario {
    /// The control period, ns (rounded to the nearest ns).
    pub fn period_ns(&self) -> u64 {
        crate::time::period_ns(self.rate_hz)
    }

    /// The number of ticks `N = round(duration · rate)`; tick `k` is at `t_k = k·T`.
    pub fn ticks(&self) -> u64 {
        crate::time::tick_at(self.duration_s, self.rate_hz)
    }

    /// Start of the settled window, s.
    pub fn settle_window_s(&self) -> f64 {
        match self.settle_s {
            Some(s) => s,
            None if self.duration_s >= 20.0 => 10.0,
            None => 0.5 * self.duration_s,
        }
    }

    /// What `role` is handed as its parameter table: its own section of the scenario (the
    /// plant's with `initial`), with its component's `params` on top. Nothing else of the
    /// scenario: not the plant's true parameters for the controller, not the faults, not the wind.
    pub fn role_params(&self, role: lockstep::Role) -> lockstep::Params {
        fn table(v: &impl Serialize) -> toml::Table {
            toml::Table::try_from(v).unwrap_or_default()
        }
        let (mut t, spec) = match role {
            lockstep::Role::Plant => {
                let mut t = table(&self.plant);
                t.insert(plant::node::INITIAL_KEY.into(), toml::Value::Table(table(&self.initial)));
                (t, &self.components.plant)
            }
            lockstep::Role::Estimator => (table(&self.estimator), &self.components.estimator),
            lockstep::Role::Controller => (table(&self.controller), &self.components.controller),
        };
        if let Some(extra) = &spec.params {
            for (k, v) in extra {
                t.insert(k.clone(), v.clone());
            }
        }
        lockstep::Params::new(t)
    }

    /// The observer's preset (`estimator.observer.tune_controller`, on by default): with
    /// `estimator.kind = "observer"` the controller's boundary layer and altitude sliding term
    /// are the ones the observer was tuned with, for the noise it is told of. Applied to the
    /// scenario itself, so the resolved scenario (recorded with every run) says what flew.
    pub fn apply_presets(&mut self) {
        if self.estimator.kind != estimator::EstimatorKind::Observer {
            return;
        }
        if let Some(t) = self.estimator.observer.controller_tuning() {
            self.controller.switching_gain = t.switching_gain;
            self.controller.z.rho = t.z_rho;
            self.controller.z.switching_gain = Some(t.z_switching_gain);
        }
    }

    /// The resolved scenario as TOML (what the recordings get).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialize scenario: {e}\n"))
    }

    /// Checks every value; errors carry the dotted field path.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let err = |f: &str, m: String| Err((f.to_string(), m));
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return err(
                "name",
                format!("must be non-empty and use only letters, digits, - and _, got {:?}", self.name),
            );
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return err("duration_s", format!("must be positive, got {}", self.duration_s));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz >= 1.0 && self.rate_hz <= 1e6) {
            return err("rate_hz", format!("must lie in [1, 1e6] Hz, got {}", self.rate_hz));
        }
        if self.ticks() == 0 {
            return err("duration_s", "is shorter than one control period".into());
        }
        let settle = self.settle_window_s();
        if !(settle.is_finite() && settle >= 0.0 && settle < self.duration_s) {
            return err("settle_s", format!("must lie in [0, duration_s = {}), got {settle}", self.duration_s));
        }
        let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        for (f, v) in [
            ("initial.pos_world_m", &self.initial.pos_world_m),
            ("initial.vel_world_mps", &self.initial.vel_world_mps),
            ("initial.euler_rad", &self.initial.euler_rad),
            ("initial.omega_body_rad_s", &self.initial.omega_body_rad_s),
        ] {
            if !finite(v) {
                return err(f, "every number must be finite".into());
            }
        }
        self.plant
            .validate()
            .map_err(|plant::PlantError::Param { field, reason }| (format!("plant.{field}"), reason))?;
        self.reference.validate().map_err(|(f, m)| (format!("reference.{f}"), m))?;
        self.wind.validate().map_err(|(f, m)| (format!("wind.{f}"), m))?;
        for (i, w) in self.disturbances.iter().enumerate() {
            w.validate().map_err(|(f, m)| (format!("disturbances[{i}].{f}"), m))?;
        }
        let moving_air = std::iter::once(("wind".to_string(), &self.wind))
            .chain(self.disturbances.iter().enumerate().map(|(i, w)| (format!("disturbances[{i}]"), w)))
            .find(|(_, w)| w.moves_air());
        if let Some((table, _)) = moving_air
            && !self.plant.drag.is_active()
        {
            return err(
                &format!("{table}.kind"),
                "moves the air, which acts on the vehicle only through its drag: set plant.drag \
                 (e.g. linear_n_s_per_m = [0.3, 0.3, 0.3])"
                    .into(),
            );
        }
        for (i, f) in self.faults.iter().enumerate() {
            f.validate().map_err(|(field, m)| (format!("faults[{i}].{field}"), m))?;
        }
        // A role cannot crash again before it is back.
        let tick_of = |t: f64| crate::time::tick_at(t, self.rate_hz);
        let crashes: Vec<(usize, &str, u64, u64)> = self
            .faults
            .iter()
            .enumerate()
            .filter_map(|(i, f)| match f {
                FaultConfig::Crash { role, at_s, restart_after_ticks, .. } => {
                    let at = tick_of(*at_s);
                    Some((i, role.as_str(), at, at + (*restart_after_ticks).max(0) as u64))
                }
                _ => None,
            })
            .collect();
        for &(i, role, at, back) in &crashes {
            if let Some(&(j, _, _, _)) =
                crashes.iter().find(|(j, r, other_at, _)| *j != i && *r == role && (at..back).contains(other_at))
            {
                return err(&format!("faults[{j}].at_s"), format!("{role} is still down then (back at tick {back})"));
            }
        }
        self.estimator
            .differentiator
            .validate()
            .map_err(|e| ("estimator.differentiator".to_string(), e.to_string()))?;
        if let Some(z_yaw) = &self.estimator.z_yaw {
            z_yaw.validate().map_err(|e| ("estimator.z_yaw".to_string(), e.to_string()))?;
        }
        self.estimator
            .observer
            .validate(Some(1.0 / self.rate_hz))
            .map_err(|e| (format!("estimator.observer.{}", e.field), e.reason))?;
        self.controller
            .validate()
            .map_err(|controller::ControllerError::Param { field, reason }| (format!("controller.{field}"), reason))?;
        for (role, spec) in [
            ("plant", &self.components.plant),
            ("estimator", &self.components.estimator),
            ("controller", &self.components.controller),
        ] {
            if let Some(cmd) = &spec.command
                && (cmd.is_empty() || cmd[0].is_empty())
            {
                return err(&format!("components.{role}.command"), "must name a program".into());
            }
        }
        if !(self.run.watchdog_s.is_finite() && self.run.watchdog_s > 0.0) {
            return err("run.watchdog_s", format!("must be positive, got {}", self.run.watchdog_s));
        }
        if !(self.run.startup_timeout_s.is_finite() && self.run.startup_timeout_s > 0.0) {
            return err("run.startup_timeout_s", format!("must be positive, got {}", self.run.startup_timeout_s));
        }
        if lockstep::WaitStrategy::parse(&self.run.wait).is_none() {
            return err("run.wait", format!("must be block, spin, hybrid or hybrid:<µs>, got {:?}", self.run.wait));
        }
        if let Err((field, message)) = self.run.abort_if.validate() {
            return err(&format!("run.abort_if.{field}"), message);
        }
        if !(1..=1024).contains(&self.run.window_ticks) {
            return err("run.window_ticks", format!("must lie in 1..=1024, got {}", self.run.window_ticks));
        }
        Ok(())
    }
}

/// Names of the built-in scenarios.
pub fn builtin_names() -> impl Iterator<Item = &'static str> {
    BUILTIN.iter().map(|(n, _)| *n)
}

/// Loads a built-in scenario by name, or a file by path, then applies `--set key=value`s.
pub fn load(name_or_path: &str, sets: &[String]) -> Result<Loaded, ScenarioError> {
    let (origin, source, base_dir) = match BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
        Some((name, src)) => (format!("builtin:{name}"), (*src).to_string(), PathBuf::from(".")),
        None => {
            let path = Path::new(name_or_path);
            let source = std::fs::read_to_string(path).map_err(|e| ScenarioError {
                file: name_or_path.to_string(),
                line: None,
                field: "(file)".into(),
                message: if path.extension().is_none() && !name_or_path.contains('/') {
                    format!(
                        "no built-in scenario or file of that name ({e}); built-ins: {}",
                        builtin_names().collect::<Vec<_>>().join(", ")
                    )
                } else {
                    e.to_string()
                },
            })?;
            let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
            (name_or_path.to_string(), source, base_dir)
        }
    };
    let scenario = parse(&origin, &source)?;
    let scenario = if sets.is_empty() { scenario } else { apply_sets(&scenario, sets)? };
    Ok(Loaded { scenario, origin, base_dir, source })
}

/// Parses and validates scenario TOML; `origin` names it in errors.
pub fn parse(origin: &str, source: &str) -> Result<Scenario, ScenarioError> {
    let mut scenario: Scenario = toml::from_str(source).map_err(|e| from_toml_error(origin, source, &e))?;
    scenario.apply_presets();
    scenario.validate().map_err(|(field, message)| ScenarioError {
        file: origin.to_string(),
        line: locate(source, &field),
        field,
        message,
    })?;
    Ok(scenario)
}

fn from_toml_error(origin: &str, source: &str, e: &toml::de::Error) -> ScenarioError {
    let line = e.span().map(|s| source[..s.start.min(source.len())].matches('\n').count() + 1);
    let message = e.message().trim().to_string();
    // Inside an array of tables the span covers the whole array: find the unknown key itself.
    if let (Some(start), Some(key)) = (line, message.strip_prefix("unknown field `").and_then(|r| r.split('`').next()))
    {
        let found = source
            .lines()
            .enumerate()
            .skip(start - 1)
            .find(|(_, l)| l.trim().split_once('=').is_some_and(|(k, _)| k.trim() == key));
        if let Some((i, _)) = found {
            let table = table_at(source, i + 1);
            let field = if table.is_empty() { key.to_string() } else { format!("{table}.{key}") };
            return ScenarioError { file: origin.to_string(), line: Some(i + 1), field, message };
        }
    }
    // serde names unknown fields in the message; the span points at the key.
    let field = e
        .span()
        .and_then(|s| source.get(s.clone()))
        .map(|key| {
            let key = key.trim();
            let table = line.map(|l| table_at(source, l)).unwrap_or_default();
            if table.is_empty() { key.to_string() } else { format!("{table}.{key}") }
        })
        .filter(|f| !f.contains('\n') && f.len() < 80)
        .unwrap_or_else(|| "(syntax)".to_string());
    ScenarioError { file: origin.to_string(), line, field, message }
}

/// The table a header line opens: `[a.b]` is `a.b`, the n-th `[[a]]` (from 0) is `a[n]`.
fn header(t: &str, arrays: &mut std::collections::HashMap<String, usize>) -> Option<String> {
    if let Some(name) = t.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
        let name = name.trim().to_string();
        let n = arrays.entry(name.clone()).or_insert(0);
        *n += 1;
        return Some(format!("{name}[{}]", *n - 1));
    }
    t.strip_prefix('[').and_then(|r| r.split(']').next()).map(|n| n.trim().to_string())
}

/// The table header in force at 1-based `line`.
fn table_at(source: &str, line: usize) -> String {
    let mut table = String::new();
    let mut arrays = Default::default();
    for l in source.lines().take(line) {
        if let Some(t) = header(l.trim(), &mut arrays) {
            table = t;
        }
    }
    table
}

/// Finds the 1-based line that sets dotted `field` (or its closest enclosing table).
fn locate(source: &str, field: &str) -> Option<usize> {
    let mut table = String::new();
    let mut arrays = Default::default();
    let mut best: Option<(usize, usize)> = None; // (matched length, line)
    for (i, l) in source.lines().enumerate() {
        let t = l.trim();
        if let Some(h) = header(t, &mut arrays) {
            table = h;
            if field == table || field.starts_with(&format!("{table}.")) {
                let len = table.len();
                if best.is_none_or(|(b, _)| len > b) {
                    best = Some((len, i + 1));
                }
            }
            continue;
        }
        if let Some((key, _)) = t.split_once('=') {
            let key = key.trim();
            let full = if table.is_empty() { key.to_string() } else { format!("{table}.{key}") };
            if field == full || field.starts_with(&format!("{full}.")) {
                let len = full.len() + 1;
                if best.is_none_or(|(b, _)| len > b) {
                    best = Some((len, i + 1));
                }
            }
        }
    }
    best.map(|(_, line)| line)
}

/// Every settable dotted key of a scenario (its leaves), for `--set` error messages.
pub fn settable_keys(scenario: &Scenario) -> Vec<String> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, v, out);
                }
            }
            _ => out.push(prefix.to_string()),
        }
    }
    let mut out = Vec::new();
    if let Ok(v) = toml::Value::try_from(scenario) {
        walk("", &v, &mut out);
    }
    out.sort();
    out
}

/// Applies `key=value` overrides; values are TOML (`1.5`, `true`, `[1, 2]`, `"text"`) or bare text.
pub fn apply_sets(scenario: &Scenario, sets: &[String]) -> Result<Scenario, ScenarioError> {
    let set_err = |field: &str, message: String| ScenarioError {
        file: "--set".into(),
        line: None,
        field: field.to_string(),
        message,
    };
    let mut root = toml::Value::try_from(scenario).map_err(|e| set_err("(scenario)", e.to_string()))?;
    let valid = settable_keys(scenario);
    for set in sets {
        let (key, raw) = set.split_once('=').ok_or_else(|| set_err(set, "expected key=value".into()))?;
        let key = key.trim();
        let value = parse_value(raw.trim());
        let mut node = &mut root;
        let parts: Vec<&str> = key.split('.').collect();
        for (i, part) in parts.iter().enumerate() {
            let table = node
                .as_table_mut()
                .ok_or_else(|| set_err(key, format!("`{}` is not a table", parts[..i].join("."))))?;
            if i + 1 == parts.len() {
                // Switching a tagged table to another `kind` drops the old kind's fields, so the
                // new kind starts from its own defaults.
                if *part == "kind" && table.get("kind") != Some(&value) {
                    table.clear();
                }
                table.insert((*part).to_string(), value.clone());
                break;
            }
            node = table.entry((*part).to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        }
        let candidate: Result<Scenario, _> = root.clone().try_into();
        if let Err(e) = candidate {
            let msg = e.message().to_string();
            let hint = if msg.contains("unknown field") || msg.contains("unknown variant") {
                format!("{msg}\nvalid keys:\n  {}", valid.join("\n  "))
            } else {
                msg
            };
            return Err(set_err(key, hint));
        }
    }
    let mut scenario: Scenario =
        root.try_into().map_err(|e: toml::de::Error| set_err("(scenario)", e.message().to_string()))?;
    scenario.apply_presets();
    scenario.validate().map_err(|(field, message)| set_err(&field, message))?;
    Ok(scenario)
}

fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_and_match_the_paper() {
        for (name, _) in BUILTIN {
            let s = load(name, &[]).expect("builtin parses").scenario;
            assert_eq!(&s.name, name);
            assert_eq!(s.initial.pos_world_m, [0.5, 0.0, 0.0]);
            if name.starts_with("paper-") {
                assert_eq!((s.duration_s, s.rate_hz, s.ticks()), (40.0, 1000.0, 40_000));
                assert!(s.faults.is_empty() && s.disturbances.is_empty(), "{name}");
            } else {
                assert!(!s.faults.is_empty() || !s.disturbances.is_empty(), "{name} shows off a fault family");
            }
        }
        let calm = load("paper-calm", &[]).expect("ok").scenario;
        assert!(!calm.controller.sliding_mode);
        assert_eq!(calm.wind, WindConfig::None);
        let smc = load("paper-wind-smc", &[]).expect("ok").scenario;
        assert!(smc.controller.sliding_mode);
        assert_eq!(smc.wind, WindConfig::paper());
    }

    #[test]
    fn unknown_field_names_file_line_and_field() {
        let src = "name = \"x\"\n\n[controller.x]\nlambda = 3\nalpha9 = 1\n";
        let e = parse("my.toml", src).expect_err("must fail");
        assert_eq!(e.file, "my.toml");
        assert_eq!(e.line, Some(5));
        assert_eq!(e.field, "controller.x.alpha9");
        assert!(e.message.contains("unknown field"), "{e}");
        assert!(e.to_string().starts_with("my.toml:5: controller.x.alpha9:"), "{e}");
    }

    #[test]
    fn invalid_values_name_their_line() {
        let src = "name = \"x\"\n[controller.y]\nalpha2 = 1.0\nalpha1 = 1.0\nalpha0 = 5.0\n";
        let e = parse("h.toml", src).expect_err("Hurwitz");
        assert_eq!((e.line, e.field.as_str()), (Some(5), "controller.y.alpha0"));
        let e = parse("d.toml", "name = \"x\"\nduration_s = -1\n").expect_err("negative");
        assert_eq!((e.line, e.field.as_str()), (Some(2), "duration_s"));
        let e = parse("t.toml", "name = \"x\"\nduration_s = \"long\"\n").expect_err("type");
        assert_eq!(e.line, Some(2));
        let e = parse("w.toml", "name = \"x\"\n[run]\nwait = \"busy\"\n").expect_err("wait");
        assert_eq!((e.line, e.field.as_str()), (Some(3), "run.wait"));
    }

    #[test]
    fn sets_override_and_unknown_keys_list_the_valid_ones() {
        let l = load("paper-calm", &["duration_s=2".into(), "controller.x.rho=1.5".into()]).expect("ok");
        assert_eq!(l.scenario.duration_s, 2.0);
        assert_eq!(l.scenario.controller.x.rho, 1.5);
        let e = load("paper-calm", &["controller.x.rhoo=1".into()]).expect_err("unknown");
        assert_eq!(e.field, "controller.x.rhoo");
        assert!(e.message.contains("valid keys") && e.message.contains("controller.x.rho"), "{e}");
        let e = load("paper-calm", &["duration_s=-3".into()]).expect_err("invalid");
        assert_eq!(e.field, "duration_s");
        // Another kind of a tagged table starts from that kind's defaults.
        let l = load("paper-calm", &["reference.kind=figure_eight".into(), "reference.omega_rad_s=0.3".into()])
            .expect("switch kind");
        assert!(matches!(l.scenario.reference, ReferenceConfig::FigureEight { omega_rad_s, .. } if omega_rad_s == 0.3));
        let l = load("paper-wind", &["wind.kind=none".into()]).expect("switch wind off");
        assert_eq!(l.scenario.wind, WindConfig::None);
    }

    #[test]
    fn bad_fault_declarations_name_the_fault_and_field() {
        let base = "name = \"x\"\nduration_s = 5\n[[faults]]\nkind = \"delay\"\nlink = \"command\"\nticks = 2\n";
        assert!(parse("f.toml", base).is_ok());
        for (fault, line, field, says) in [
            ("kind = \"drop\"\nlink = \"radio\"\nprobability = 0.1", 9, "faults[1].link", "unknown link"),
            ("kind = \"delay\"\nlink = \"measurement\"\nticks = -1", 10, "faults[1].ticks", "0..=512"),
            ("kind = \"drop\"\nlink = \"estimate\"\nprobability = 1.5", 10, "faults[1].probability", "[0, 1]"),
            (
                "kind = \"crash\"\nrole = \"gps\"\nat_s = 1\nrestart_after_ticks = 5",
                9,
                "faults[1].role",
                "unknown role",
            ),
            (
                "kind = \"crash\"\nrole = \"plant\"\nat_s = 1\nrestart_after_ticks = 5",
                9,
                "faults[1].role",
                "cannot reboot",
            ),
            ("kind = \"jitter\"\nlink = \"command\"\nmax_ticks = 3\nbogus = 1", 11, "faults[1].bogus", "unknown field"),
            ("kind = \"late\"\nlink = \"command\"\nat_s = [-9.0]", 10, "faults[1].at_s", "not negative"),
            (
                "kind = \"crash\"\nrole = \"controller\"\nat_s = 1\nrestart_after_ticks = 500\n[[faults]]\nkind = \"crash\"\nrole = \"controller\"\nat_s = 1.2\nrestart_after_ticks = 5",
                15,
                "faults[2].at_s",
                "still down",
            ),
        ] {
            let src = format!("{base}[[faults]]\n{fault}\n");
            let e = parse("f.toml", &src).expect_err(fault);
            assert_eq!((e.line, e.field.as_str()), (Some(line), field), "{e}");
            assert!(e.message.contains(says), "{e}");
        }
        let e = parse("w.toml", "name = \"x\"\n[wind]\nkind = \"dryden\"\n").expect_err("no drag");
        assert_eq!((e.line, e.field.as_str()), (Some(3), "wind.kind"), "{e}");
    }

    #[test]
    fn resolved_toml_round_trips() {
        let s = load("paper-wind-smc", &[]).expect("ok").scenario;
        assert_eq!(parse("x", &s.to_toml()).expect("round trip"), s);
    }
}
