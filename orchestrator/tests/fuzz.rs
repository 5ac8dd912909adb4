//! A fuzzer of our own over what users write: the built-in scenarios (and each on the rotor
//! vehicles' presets) mutated as a careful new user would get them wrong, a value at a time. Its
//! property, for every file: no panic and no hang; a refusal names a field path and the line
//! that wrote it; a file that is accepted flies half a second in-process without a bad-input
//! error (it may be lost: physical nonsense that is still a vehicle is the user's to fly).
//!
//! One file in four is instead a built-in by name with a mutated `--set`, whose refusal must blame
//! that `--set` (or the line it clashed with).
//!
//! Seeded (`QUADBENCH_FUZZ_SEED` picks another run), at least [`FILES`] files, bounded in time.
#![allow(clippy::expect_used)]

use std::time::{Duration, Instant};

use orchestrator::scenario;
use orchestrator::tally::Tally;

/// Files a run mutates and checks.
const FILES: usize = 600;
/// The most a run may take, wall time (it takes a few seconds).
const BUDGET: Duration = Duration::from_secs(60);

/// A counter-based stream of numbers (splitmix64): the same seed, the same files.
struct Draws(u64);

impl Draws {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Every leaf and table of `v` with its path (`a.b[2].c`).
fn paths(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                out.push(p.clone());
                paths(&p, v, out);
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                let p = format!("{prefix}[{i}]");
                out.push(p.clone());
                paths(&p, v, out);
            }
        }
        _ => {}
    }
}

/// The value at `path` in `root`, to change.
fn at<'a>(root: &'a mut toml::Value, path: &str) -> Option<&'a mut toml::Value> {
    let mut node = root;
    for part in path.split('.') {
        let (key, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        node = node.as_table_mut()?.get_mut(key)?;
        for index in indices.split(['[', ']']).filter(|s| !s.is_empty()) {
            node = node.as_array_mut()?.get_mut(index.parse::<usize>().ok()?)?;
        }
    }
    Some(node)
}

/// One mutation of `v`, as users make them.
fn mutate(v: &mut toml::Value, d: &mut Draws) {
    use toml::Value::*;
    let scale = [0.0, -1.0, 1e-6, 1e-3, 10.0, 1e3, 1e6, 1e300, -1e300];
    let pick = d.below(10);
    *v = match (pick, v.clone()) {
        (0..=2, Float(x)) => Float(x * scale[d.below(scale.len())]),
        (0..=2, Integer(x)) => Integer(x.saturating_mul([0, -1, 2, 1000, 1 << 40][d.below(5)])),
        (3, Array(mut a)) => {
            let extra = a.last().cloned().unwrap_or(Integer(9));
            a.push(extra);
            Array(a)
        }
        (4, Array(mut a)) => {
            a.pop();
            Array(a)
        }
        (3 | 4, Table(t)) => Array(t.into_iter().map(|(_, v)| v).collect()),
        (5, Table(mut t)) => {
            t.insert("no_such_key".into(), Integer(1));
            Table(t)
        }
        (5, _) => Array(Vec::new()),
        (6, _) => String("abc".into()),
        (7, _) => Boolean(true),
        (8, _) => Table(toml::Table::new()),
        (_, Float(x)) => Integer(x as i64),
        (_, Integer(x)) => Float(-(x as f64) - 0.5),
        (_, String(_)) => String("zz".into()),
        (_, other) => other,
    };
}

/// The value at `path` in `root`, to read.
fn at_ref<'a>(root: &'a toml::Value, path: &str) -> Option<&'a toml::Value> {
    path.split('.').try_fold(root, |node, key| node.as_table()?.get(key))
}

/// Flies an accepted scenario half a second in-process: no panic, no bad-input abort. Whether
/// the vehicle was lost (physical nonsense that is still a vehicle is the user's to fly).
fn fly(s: &scenario::Scenario, what: &str) -> bool {
    let mut s = s.clone();
    s.duration_s = 0.5;
    s.settle_s = Some(0.0);
    let mut tally = Tally::for_scenario(&s);
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| orchestrator::sim::run(&s, &mut tally, |_| {})));
    let Ok(report) = run else { panic!("{what} accepted, and the run panicked") };
    let report = report.unwrap_or_else(|e| panic!("{what} accepted, then {e}"));
    let bad = report.status == orchestrator::flight::Status::Aborted;
    assert!(!bad, "{what} accepted, then aborted: {:?}", report.reason);
    report.lost.is_some()
}

#[test]
fn mutated_scenarios_are_refused_by_their_field_and_line_or_fly() {
    let seed: u64 = std::env::var("QUADBENCH_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(35);
    let mut d = Draws(seed);
    // The built-ins that fly in-process without a firmware, and the rotor vehicles' presets.
    let bases: Vec<(String, String)> = scenario::BUILTIN
        .iter()
        .filter(|(name, _)| !name.starts_with("betaflight"))
        .flat_map(|(name, src)| {
            // The vehicle in the built-in's [plant], or in a [plant] of its own when it has none.
            let on = |vehicle: &str| match src.contains("[plant]") {
                true => src.replacen("[plant]", &format!("[plant]\nvehicle = \"{vehicle}\""), 1),
                false => format!("{src}\n[plant]\nvehicle = \"{vehicle}\"\n"),
            };
            let mut v = vec![(name.to_string(), src.to_string())];
            if !src.contains("vehicle =") {
                for vehicle in ["hummingbird", "racer5", "crazyflie"] {
                    v.push((format!("{name}+{vehicle}"), on(vehicle)));
                }
            }
            v
        })
        .collect();
    let started = Instant::now();
    let (mut refused, mut flown, mut lost, mut by_set) = (0, 0, 0, 0);
    for n in 0..FILES {
        assert!(started.elapsed() < BUDGET, "{n} files in {BUDGET:?}: a run hangs or crawls");
        let (name, src) = &bases[d.below(bases.len())];
        // One file in four is a built-in by name with one `--set` on it instead: a refusal must
        // then name the field and blame that `--set` (or the line it clashed with).
        if n % 4 == 3 && !name.contains('+') {
            let root: toml::Value = toml::from_str(src).expect("a built-in parses");
            let mut all = Vec::new();
            paths("", &root, &mut all);
            all.retain(|p| p != "name" && !p.contains('[') && !matches!(at_ref(&root, p), Some(toml::Value::Table(_))));
            let Some(path) = all.get(d.below(all.len())).cloned() else { continue };
            let mut v = at_ref(&root, &path).cloned().expect("a leaf");
            mutate(&mut v, &mut d);
            let set = format!("{path}={v}");
            by_set += 1;
            let loaded = std::panic::catch_unwind(|| scenario::load(name, std::slice::from_ref(&set)));
            let Ok(loaded) = loaded else { panic!("{name} --set {set}: check panicked") };
            match loaded {
                Err(e) => {
                    refused += 1;
                    let named = !e.field.is_empty()
                        && e.field.chars().all(|c| c.is_ascii_alphanumeric() || "._[]-".contains(c));
                    assert!(
                        named && (e.file.starts_with("--set ") || e.line.is_some()),
                        "{name} --set {set}: {e}: no field, or neither the --set nor a line"
                    );
                }
                Ok(l) => {
                    fly(&l.scenario, &format!("{name} --set {set}"));
                    flown += 1;
                }
            }
            continue;
        }
        let mut root: toml::Value = toml::from_str(src).expect("a built-in parses");
        let mut all = Vec::new();
        paths("", &root, &mut all);
        all.retain(|p| p != "name");
        let path = all[d.below(all.len())].clone();
        if let Some(v) = at(&mut root, &path) {
            mutate(v, &mut d);
        }
        let text = toml::to_string(&root).expect("serializes");
        let origin = format!("fuzz-{n}.toml");
        let parsed = std::panic::catch_unwind(|| scenario::parse(&origin, &text));
        let Ok(parsed) = parsed else { panic!("{name}, {path} mutated: check panicked on\n{text}") };
        match parsed {
            Err(e) => {
                refused += 1;
                let named = !e.field.is_empty()
                    && e.field != "(syntax)"
                    && e.field.chars().all(|c| c.is_ascii_alphanumeric() || "._[]-".contains(c));
                assert!(named && e.line.is_some(), "{name}, {path} mutated: {e}: no field path and line\n{text}");
            }
            Ok(s) => {
                lost += usize::from(fly(&s, &format!("{name}, {path} mutated:\n{text}\n")));
                flown += 1;
            }
        }
    }
    println!(
        "fuzz (seed {seed}): {FILES} files ({by_set} a built-in with a mutated --set), {refused} refused by field and line \
         or --set, {flown} flown ({lost} of them lost), in {:.1?}",
        started.elapsed()
    );
    assert!(
        refused > FILES / 4 && flown > FILES / 10 && by_set > FILES / 30,
        "the mutations exercise both sides and both ways in: {refused} refused, {flown} flown, {by_set} by --set"
    );
}
