//! Shared helpers for the integration tests in `tests/tests/`.

use serde_json::Value;

pub use shearcell_core::collision::{Collision, head_on};

/// Run a scene given as TOML text and return its `summary.json` value.
pub fn run_scene(toml_text: &str) -> Value {
    let scene = shearcell_core::config::Scene::from_toml(toml_text).expect("scene parses");
    let (summary, _) = shearcell_app::runner::execute(scene, &mut |_| {}).expect("scene runs");
    summary
}

/// Mean and standard error of a quantity in a summary.
pub fn quantity(summary: &Value, name: &str) -> (f64, f64) {
    let q = &summary["quantities"][name];
    let get = |k: &str| {
        q[k].as_f64()
            .unwrap_or_else(|| panic!("summary has no {name}.{k}: {q}"))
    };
    (get("mean"), get("stderr"))
}

/// `scenes/friction.toml`: the default scene with friction and rotations.
pub const FRICTION_SCENE: &str = include_str!("../../scenes/friction.toml");

/// The default scene with some `key = value` lines replaced, for variants of it.
pub fn default_scene_with(replacements: &[(&str, &str)]) -> String {
    scene_with(shearcell_app::runner::DEFAULT_SCENE, replacements)
}

/// A scene's text with some `key = value` lines replaced (the first line of
/// each key).
pub fn scene_with(scene: &str, replacements: &[(&str, &str)]) -> String {
    let mut text = scene.to_string();
    for (key, value) in replacements {
        let line = text
            .lines()
            .find(|l| l.split('=').next().is_some_and(|k| k.trim() == *key))
            .unwrap_or_else(|| panic!("the scene has no key {key}"))
            .to_string();
        text = text.replace(&line, &format!("{key} = {value}"));
    }
    text
}
