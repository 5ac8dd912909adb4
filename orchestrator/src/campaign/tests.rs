use super::*;

const BASE: &str = "name = \"t\"\nscenario = \"paper-calm\"\nseed = 9\n";

fn campaign(extra: &str) -> Result<Campaign, ScenarioError> {
    parse("c.toml", &format!("{BASE}{extra}"))
}

#[test]
fn the_same_index_gives_the_same_values_and_draws_stay_in_their_bounds() {
    let c = campaign(
        "runs = 200\nsets = [\"duration_s=2\"]\n\
         [[vary]]\nkey = \"plant.mass_kg\"\nuniform = [0.8, 1.2]\nrelative = true\n\
         [[vary]]\nkey = \"plant.inertia_kg_m2\"\nlog_uniform = [0.5, 2.0]\nrelative = true\n\
         [[vary]]\nkey = \"initial.pos_world_m[1]\"\nnormal = { mean = 0.0, std = 1.0, min = -0.5, max = 0.5 }\n\
         [[vary]]\nkey = \"seed\"\nseeds = true\n",
    )
    .expect("loads");
    assert_eq!(c.len(), 200);
    assert_eq!(c.run(7), c.run(7));
    assert_ne!(c.run(7), c.run(8));
    let again = parse("elsewhere.toml", &c.source).expect("loads");
    assert_eq!(c.run(7).sets, again.run(7).sets, "a pure function of the file's text and the index");
    let mut masses = Vec::new();
    for i in 0..200 {
        let s = c.scenario(i).expect("resolves").scenario;
        assert_eq!(s.duration_s, 2.0, "the fixed sets apply to every run");
        assert!((0.8..=1.2).contains(&s.plant.mass_kg), "{}", s.plant.mass_kg);
        let r = s.plant.inertia_kg_m2[2] / 1.24;
        assert!((0.5..=2.0).contains(&r) && (s.plant.inertia_kg_m2[0] / 0.62 - r).abs() < 1e-12, "one factor for all");
        assert!(s.initial.pos_world_m[1].abs() <= 0.5);
        assert_eq!(s.initial.pos_world_m[0], 0.5, "the other elements keep the base's");
        masses.push(s.plant.mass_kg);
    }
    let mean = masses.iter().sum::<f64>() / masses.len() as f64;
    assert!((mean - 1.0).abs() < 0.03, "uniform on [0.8, 1.2]: mean {mean}");
    let distinct_seeds: std::collections::BTreeSet<_> = (0..200).map(|i| c.run(i).values[3].1.clone()).collect();
    assert_eq!(distinct_seeds.len(), 200);
}

#[test]
fn a_grid_visits_every_combination_repeat_times() {
    let c = campaign(
        "grid = true\nrepeat = 2\n\
         [[vary]]\nkey = \"controller.x.rho\"\nvalues = [1.0, 2.0, 3.0]\n\
         [[vary]]\nkey = \"estimator.kind\"\nvalues = [\"differentiator\", \"observer\"]\n",
    )
    .expect("loads");
    assert_eq!(c.len(), 12);
    let points: Vec<(String, String)> =
        (0..12).map(|i| (c.run(i).values[0].1.clone(), c.run(i).values[1].1.clone())).collect();
    assert_eq!(points[0], ("1.0".to_string(), "\"differentiator\"".to_string()));
    assert_eq!(points[0], points[1], "repeats are adjacent");
    assert_eq!(points[2], ("1.0".to_string(), "\"observer\"".to_string()));
    assert_eq!(points[11], ("3.0".to_string(), "\"observer\"".to_string()));
    let distinct: std::collections::BTreeSet<_> = points.iter().collect();
    assert_eq!(distinct.len(), 6);
    assert!(
        c.command(5).starts_with("quadbench run paper-calm --inprocess --set controller.x.rho=2.0"),
        "{}",
        c.command(5)
    );
}

#[test]
fn bad_campaigns_name_the_file_line_and_field_before_anything_runs() {
    for (extra, line, field, says) in [
        ("runs = 3\nbogus = 1\n", Some(5), "bogus", "unknown field"),
        (
            "runs = 3\n[[vary]]\nkey = \"plant.mass_kg\"\nnormal = { mean = 1.0, std = 0.1 }\n",
            Some(7),
            "vary[0].normal",
            "bounds",
        ),
        ("runs = 3\n[[vary]]\nkey = \"plant.mass_kg\"\nuniform = [1.0]\n", Some(7), "vary[0].uniform", "bounds"),
        ("grid = true\n[[vary]]\nkey = \"plant.mass_kg\"\nvalues = []\n", Some(7), "vary[0].values", "empty"),
        (
            "runs = 3\n[[vary]]\nkey = \"plant.mass_kg\"\nuniform = [-1.0, 1.0]\n",
            Some(7),
            "vary[0].uniform",
            "must be positive",
        ),
        (
            "runs = 3\n[[vary]]\nkey = \"plant.mass_kgg\"\nuniform = [1.0, 2.0]\n",
            Some(6),
            "vary[0].key",
            "plant.mass_kg",
        ),
        (
            "runs = 3\n[[vary]]\nkey = \"plant.mass_kg\"\nuniform = [1.0, 2.0]\nseeds = true\n",
            Some(6),
            "vary[0].key",
            "exactly one",
        ),
        ("runs = 3\n[[vary]]\nkey = \"estimator.kind\"\nvalues = [\"magic\"]\n", Some(7), "vary[0].values", "magic"),
        ("[[vary]]\nkey = \"seed\"\nseeds = true\n", None, "runs", "number of runs"),
        (
            "runs = 3\n[[vary]]\nkey = \"name\"\nuniform = [1.0, 2.0]\nrelative = true\n",
            Some(8),
            "vary[0].relative",
            "not one",
        ),
    ] {
        let e = campaign(extra).expect_err(extra);
        assert_eq!((e.file.as_str(), e.field.as_str()), ("c.toml", field), "{extra}: {e}");
        if line.is_some() {
            assert_eq!(e.line, line, "{extra}: {e}");
        }
        assert!(e.message.contains(says), "{extra}: {e}");
    }
}

#[test]
fn the_builtins_load() {
    for name in builtin_names() {
        let c = load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!c.is_empty());
        c.scenario(c.len() - 1).unwrap_or_else(|e| panic!("{name}: last run: {e}"));
    }
}
