//! The teach panel's files: knots in the `puma plan` TOML format to the same schema in JSON
//! (what the `plan` task takes) and back, each checked by the planner's own parser so that an
//! error names the knot and field as `puma plan` would.

use puma_tasks::TaskError;
use puma_traj::knots::KnotFile;

/// A knot file's TOML text as JSON (the same schema), after checking it.
pub fn from_toml(text: &str) -> Result<serde_json::Value, TaskError> {
    KnotFile::from_toml_str(text).map_err(|e| TaskError::invalid("knots", e.to_string()))?;
    let value: toml::Value =
        toml::from_str(text).map_err(|e| TaskError::invalid("knots", e.to_string()))?;
    serde_json::to_value(value).map_err(|e| TaskError::invalid("knots", e.to_string()))
}

/// Knots in JSON (the `plan` task's `knots`) as `puma plan` TOML, after checking them.
pub fn to_toml(knots: &serde_json::Value) -> Result<String, TaskError> {
    KnotFile::from_json_str(&knots.to_string())
        .map_err(|e| TaskError::invalid("knots", e.to_string()))?;
    // Tables before the arrays of tables (`[[knots]]`), as TOML needs: the serializer writes
    // them in this order.
    toml::to_string(knots).map_err(|e| TaskError::invalid("knots", e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE2: &str = include_str!("../../../examples/table2.toml");
    const TABLE2_JSON: &str = include_str!("../../../examples/table2.json");

    #[test]
    fn table2_in_toml_is_the_examples_json_and_comes_back_the_same_knots() {
        let json = from_toml(TABLE2).unwrap();
        let expected: serde_json::Value = serde_json::from_str(TABLE2_JSON).unwrap();
        assert_eq!(
            KnotFile::from_json_str(&json.to_string()).unwrap(),
            KnotFile::from_json_str(&expected.to_string()).unwrap()
        );
        let toml = to_toml(&json).unwrap();
        assert_eq!(
            KnotFile::from_toml_str(&toml).unwrap(),
            KnotFile::from_toml_str(TABLE2).unwrap()
        );
    }

    #[test]
    fn a_bad_knot_is_named() {
        let bad = TABLE2.replace("t_s = 7.0", "t_s = 3.0");
        let e = from_toml(&bad).unwrap_err();
        assert_eq!(e.code, "invalid");
        assert!(e.message.contains("knot 2"), "{e}");
        let e = to_toml(&serde_json::json!({"knots": []})).unwrap_err();
        assert!(e.message.contains("at least 2 knots"), "{e}");
        assert!(from_toml("knots = 3 = 4").is_err());
    }
}
