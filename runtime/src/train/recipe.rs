//! The settings an epoch was trained under, as `train.json` records them beside its losses.
//! A resumed run takes the settings of its own command line, which is how a schedule (a lower
//! learning rate after some epochs) is made; recording them per epoch keeps such a run
//! reproducible, and comparing them at a resume makes a changed key visible instead of silent.

use std::collections::BTreeMap;

use robovln_config::Config;
use serde_json::Value;

/// A recipe: dotted config keys and their values.
pub type Recipe = BTreeMap<String, Value>;

/// Keys that decide only when a run stops or where its inputs are read from: raising
/// `train.max_epochs` is what a resume is for, and the demos are checked by their hash.
const NOT_THE_RECIPE: [&str; 3] = ["train.max_epochs", "train.patience", "train.demos_dir"];

/// The `[train]` section and the `[agent]` keys that shape training beyond the weights'
/// sizes: `agent.dropout`, and `agent.reasoner_period`, which the exported weights record but a
/// resumed checkpoint would otherwise change silently.
pub fn of(cfg: &Config) -> Recipe {
    let mut recipe = Recipe::new();
    if let Ok(Value::Object(section)) = serde_json::to_value(&cfg.train) {
        for (key, value) in section {
            recipe.insert(format!("train.{key}"), value);
        }
    }
    recipe.insert("agent.dropout".into(), Value::from(cfg.agent.dropout));
    recipe.insert(
        "agent.reasoner_period".into(),
        Value::from(cfg.agent.reasoner_period),
    );
    recipe
}

/// The keys whose values differ between `before` and `now`, with both values, in key
/// order; keys only one of them has (from an older `train.json`) are not compared.
pub fn changes<'a>(before: &'a Recipe, now: &'a Recipe) -> Vec<(&'a str, &'a Value, &'a Value)> {
    before
        .iter()
        .filter(|(key, _)| !NOT_THE_RECIPE.contains(&key.as_str()))
        .filter_map(|(key, old)| {
            now.get(key)
                .filter(|new| *new != old)
                .map(|new| (key.as_str(), old, new))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recipe_names_each_training_key_with_its_value() {
        let mut cfg = Config::default();
        cfg.train.learning_rate = 0.0005;
        cfg.train.mirror_probability = 0.25;
        cfg.agent.dropout = 0.1;
        cfg.agent.reasoner_period = 3;
        let r = of(&cfg);
        assert_eq!(r["train.learning_rate"], Value::from(0.0005));
        assert_eq!(r["train.mirror_probability"], Value::from(0.25));
        assert_eq!(
            r["train.batch_episodes"],
            Value::from(cfg.train.batch_episodes)
        );
        assert_eq!(r["agent.dropout"], Value::from(0.1));
        assert_eq!(r["agent.reasoner_period"], Value::from(3));
    }

    #[test]
    fn a_changed_learning_rate_is_named_but_more_epochs_are_not() {
        let cfg = Config::default();
        let before = of(&cfg);
        let mut resumed = cfg.clone();
        resumed.train.learning_rate = cfg.train.learning_rate / 5.0;
        resumed.train.max_epochs = cfg.train.max_epochs + 3;
        resumed.train.patience = cfg.train.patience + 1;
        let now = of(&resumed);
        let changed = changes(&before, &now);
        assert_eq!(changed.len(), 1, "{changed:?}");
        let (key, old, new) = changed[0];
        assert_eq!(key, "train.learning_rate");
        assert_eq!(*old, Value::from(cfg.train.learning_rate));
        assert_eq!(*new, Value::from(resumed.train.learning_rate));
        assert!(changes(&before, &of(&cfg)).is_empty());
    }

    #[test]
    fn keys_an_older_log_lacks_are_not_compared() {
        let cfg = Config::default();
        let mut before = of(&cfg);
        before.remove("train.mirror_probability");
        let mut now_cfg = cfg.clone();
        now_cfg.train.mirror_probability = 0.5;
        assert!(changes(&before, &of(&now_cfg)).is_empty());
        assert!(changes(&Recipe::new(), &of(&now_cfg)).is_empty());
    }
}
