//! The one error type of the configuration, [`ConfigError`] (file, key, line and message),
//! defined in `pendubot-model` so that the board's and the safety monitor's checks return it too.

pub use pendubot_model::ConfigError;
