//! Every `config.toml` and `trial.toml` committed under docs/results reads with the values it
//! gives: saved by builds of config versions 0 to 2 (a run folder's, a pending trial's) or
//! written by hand (a sweep's base), PlaNet's fields stood flat in `[planet]`, and each must
//! land in its section today holding the value the file gives it.

use armprior_common::config::saved::{get, MOVES};
use armprior_common::Config;

mod results;

#[test]
fn every_committed_run_config_reads_with_the_planet_values_it_was_saved_with() {
    let found = results::files_named(&["config.toml", "trial.toml"]);
    // The reproduction alone commits 60 SAC runs and 5 PlaNet models.
    assert!(
        found.len() >= 65,
        "{} configs under {}",
        found.len(),
        results::dir().display()
    );
    let mut moved = 0;
    for path in &found {
        let text = std::fs::read_to_string(path).unwrap();
        let saved: toml::Table = toml::from_str(&text).unwrap();
        let config = if saved.contains_key("config_version") {
            Config::read_saved(path)
        } else {
            Config::parse(&text, None)
        }
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let today = toml::Value::try_from(&config).unwrap();
        let today = today.as_table().unwrap();
        for (from, to) in MOVES {
            if let Some(value) = get(&saved, from) {
                assert_eq!(get(today, to), Some(value), "{}: {from}", path.display());
                moved += 1;
            }
        }
    }
    // The reproduction's paper/model-based runs alone (65) were saved whole at version 2, 36
    // flat fields each.
    assert!(moved >= 36 * 65, "{moved} flat values checked");
}
