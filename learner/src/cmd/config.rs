//! `vacm config`: every hyperparameter with its default, as TOML (the input `--config`
//! takes).

use crate::config::Config;

pub fn run() {
    print!("{}", Config::default().to_toml());
}
