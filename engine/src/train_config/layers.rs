//! A configuration laid from layers (a preset, the user's file, flags) whose errors
//! point at the user's own file and line, not at the merged text's.

use super::{ConfigError, TrainConfig};
use toml::de::{DeTable, DeValue};

/// Lays `over` onto `base`, table by table (a value of `over` replaces `base`'s).
pub fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// A file the user wrote: its name as they gave it, and its text.
#[derive(Debug, Clone, Copy)]
pub struct UserFile<'a> {
    /// The name errors give it.
    pub origin: &'a str,
    /// Its text.
    pub text: &'a str,
}

impl UserFile<'_> {
    /// `:line (`the line`)` of byte `at`.
    pub(super) fn at(&self, at: usize) -> String {
        let start = at.min(self.text.len());
        let line = self.text[..start].matches('\n').count() + 1;
        let quoted = self.text.lines().nth(line - 1).unwrap_or("").trim();
        format!(":{line} (`{quoted}`)")
    }

    /// Where the key `path` (`["schedule", "total_episodes"]`) is written, if it is.
    fn locate(&self, path: &[String]) -> Option<String> {
        let doc = DeTable::parse(self.text).ok()?;
        let mut table = doc.get_ref();
        for (i, key) in path.iter().enumerate() {
            let (k, v) = table
                .iter()
                .find(|(k, _)| k.get_ref().as_ref() == key.as_str())?;
            match v.get_ref() {
                DeValue::Table(t) if i + 1 < path.len() => table = t,
                _ => return Some(self.at(k.span().start)),
            }
        }
        None
    }
}

/// The key path whose key or value holds byte `at` of `text` (the deepest one).
fn path_at(text: &str, at: usize) -> Option<Vec<String>> {
    fn walk(t: &DeTable<'_>, at: usize) -> Option<Vec<String>> {
        for (k, v) in t {
            let key = k.get_ref().to_string();
            if let DeValue::Table(inner) = v.get_ref() {
                if let Some(mut rest) = walk(inner, at) {
                    rest.insert(0, key);
                    return Some(rest);
                }
            }
            if k.span().contains(&at) || v.span().contains(&at) {
                return Some(vec![key]);
            }
        }
        None
    }
    walk(DeTable::parse(text).ok()?.get_ref(), at)
}

/// The field a validation message is about: its first word (`branches must be …`,
/// `decision_interval = …`, `vlm.max_tokens.default must …`, `schedule: …`).
fn field_of(message: &str) -> Vec<String> {
    let word = message
        .split(|c: char| c.is_whitespace() || c == ':' || c == '=')
        .next()
        .unwrap_or("");
    word.split('.').map(str::to_string).collect()
}

/// `"unknown field `x`, expected one of `a`, `b`"` with "did you mean `a`?" added
/// after the unknown name when one of the allowed ones is near it.
pub(super) fn with_suggestion(message: &str) -> String {
    let Some(rest) = message.strip_prefix("unknown field `") else {
        return message.to_string();
    };
    let Some((name, tail)) = rest.split_once('`') else {
        return message.to_string();
    };
    let allowed: Vec<&str> = tail.split('`').skip(1).step_by(2).collect();
    let hint = crate::suggest::did_you_mean(name, allowed.iter().copied());
    if hint.is_empty() {
        return message.to_string();
    }
    let expected = tail.trim_start_matches(',').trim();
    format!("unknown field `{name}`{hint} ({expected})")
}

impl TrainConfig {
    /// The configuration `base` (a preset's table) with the user's `file` laid over it,
    /// then `flags`; validated. An error in a value the file set names the file and
    /// the line there; one elsewhere names "the configuration".
    pub fn layered(
        base: toml::Table,
        file: Option<UserFile<'_>>,
        flags: toml::Table,
    ) -> Result<TrainConfig, ConfigError> {
        let mut table = base;
        if let Some(f) = file {
            let over: toml::Table = toml::from_str(f.text).map_err(|e| ConfigError::Parse {
                origin: f.origin.to_string(),
                at: e.span().map(|s| f.at(s.start)).unwrap_or_default(),
                message: with_suggestion(e.message().trim()),
            })?;
            merge(&mut table, over);
        }
        merge(&mut table, flags);
        let merged = toml::to_string(&table)?;
        let whose = |path: Option<Vec<String>>| -> (String, String) {
            let found = file.and_then(|f| Some((f.origin, f.locate(&path?)?)));
            match found {
                Some((origin, at)) => (origin.to_string(), at),
                None => ("the configuration".to_string(), String::new()),
            }
        };
        let cfg: TrainConfig = toml::from_str(&merged).map_err(|e| {
            let (origin, at) = whose(e.span().and_then(|s| path_at(&merged, s.start)));
            ConfigError::Parse {
                origin,
                at,
                message: with_suggestion(e.message().trim()),
            }
        })?;
        cfg.validate().map_err(|e| {
            let (origin, at) = whose(Some(field_of(&e.to_string())));
            ConfigError::InFile {
                origin: format!("{origin}{at}"),
                error: Box::new(e),
            }
        })?;
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train_config::Preset;

    fn tiny() -> toml::Table {
        toml::from_str(&TrainConfig::preset(Preset::Tiny).to_toml().unwrap()).unwrap()
    }

    fn layered(text: &str) -> Result<TrainConfig, ConfigError> {
        let file = UserFile {
            origin: "mine.toml",
            text,
        };
        TrainConfig::layered(tiny(), Some(file), toml::Table::new())
    }

    #[test]
    fn an_error_in_a_nested_table_names_the_users_line() {
        let e = layered("seed = 2\n\n[ppo]\nactor_lr = \"fast\"\n").unwrap_err();
        let text = e.to_string();
        assert!(
            text.starts_with("mine.toml:4 (`actor_lr = \"fast\"`)"),
            "{text}"
        );
    }

    #[test]
    fn a_value_the_file_did_not_set_names_the_configuration() {
        let mut flags = toml::Table::new();
        flags.insert("seed".into(), toml::Value::String("x".into()));
        let e = TrainConfig::layered(tiny(), None, flags).unwrap_err();
        assert!(e.to_string().starts_with("the configuration: "), "{e}");
    }

    #[test]
    fn the_layers_apply_in_order() {
        let mut flags = toml::Table::new();
        flags.insert("seed".into(), toml::Value::Integer(9));
        let file = UserFile {
            origin: "mine.toml",
            text: "seed = 3\nbranches = 2\n",
        };
        let cfg = TrainConfig::layered(tiny(), Some(file), flags).unwrap();
        assert_eq!((cfg.seed, cfg.branches), (9, 2));
    }

    #[test]
    fn a_near_miss_gets_one_suggestion_and_a_far_one_none() {
        let m = "unknown field `branchs`, expected one of `seed`, `branches`";
        assert_eq!(
            with_suggestion(m),
            "unknown field `branchs`; did you mean `branches`? (expected one of `seed`, `branches`)"
        );
        let far = "unknown field `colour`, expected one of `seed`, `branches`";
        assert_eq!(with_suggestion(far), far);
    }
}
