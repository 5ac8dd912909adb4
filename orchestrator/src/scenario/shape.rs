//! What the user wrote against what it was read as: serde takes a table given as an array
//! (`ground = [5.0, 0.3, true]` read as a contact height of 5 m) and cuts a fixed-size array
//! given too long (`pos_world_m = [0.5, 0, 0, 7]`) without a word. Walking the user's tree beside
//! the scenario it became finds both, at the path the user wrote.

/// The first place where `user` (the file's table with the `--set`s on it) has another shape
/// than `read` (the scenario it was read as, serialized): `(dotted path, reason)`.
pub(super) fn check(user: &toml::Value, read: &toml::Value) -> Result<(), (String, String)> {
    walk("", user, read)
}

fn walk(path: &str, user: &toml::Value, read: &toml::Value) -> Result<(), (String, String)> {
    use toml::Value::{Array, Table};
    let join = |key: &str| if path.is_empty() { key.to_string() } else { format!("{path}.{key}") };
    match (user, read) {
        (Table(u), Table(r)) => {
            for (key, value) in u {
                // A key the scenario does not serialize (its default, or one serde refused
                // already) has no shape to compare.
                if let Some(theirs) = r.get(key) {
                    walk(&join(key), value, theirs)?;
                }
            }
            Ok(())
        }
        (Array(_), Table(_)) => Err((
            path.to_string(),
            format!(
                "is a table: write `[{path}]` with its keys, or `{{ key = value, ... }}`; an array's values have no names"
            ),
        )),
        (Array(u), Array(r)) if u.len() != r.len() => {
            Err((path.to_string(), format!("takes {} values, got {}", r.len(), u.len())))
        }
        (Array(u), Array(r)) => {
            for (i, (a, b)) in u.iter().zip(r).enumerate() {
                walk(&format!("{path}[{i}]"), a, b)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(user: &str, read: &str) -> Result<(), (String, String)> {
        check(&toml::Value::Table(user.parse().expect("toml")), &toml::Value::Table(read.parse().expect("toml")))
    }

    #[test]
    fn a_table_given_as_an_array_and_an_array_too_long_are_named_where_they_were_written() {
        assert_eq!(shape("a = { b = [1, 2] }", "a = { b = [1, 2], c = 3 }"), Ok(()));
        let (field, reason) =
            shape("[plant]\nground = [5.0, 0.3]", "[plant.ground]\ncontact_height_m = 5.0").expect_err("a table");
        assert_eq!(field, "plant.ground");
        assert!(reason.contains("is a table"), "{reason}");
        let (field, reason) = shape("[initial]\npos_world_m = [0.5, 0, 0, 7]", "[initial]\npos_world_m = [0.5, 0, 0]")
            .expect_err("too long");
        assert_eq!((field.as_str(), reason.as_str()), ("initial.pos_world_m", "takes 3 values, got 4"));
        let (field, _) =
            shape("p = [[0.1, 0.1, 0, 9], [1, 2, 3]]", "p = [[0.1, 0.1, 0], [1, 2, 3]]").expect_err("inner");
        assert_eq!(field, "p[0]");
    }
}
