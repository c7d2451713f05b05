//! Opening a Zenoh session for a node.

use std::path::PathBuf;

use zenoh::Wait;

/// Where `puma serve` listens by default.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// How a node joins the network.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NetOptions {
    /// A Zenoh configuration file (JSON5): authentication, access control, anything else.
    pub config_file: Option<PathBuf>,
    /// Endpoints to listen on (override the file).
    pub listen: Vec<String>,
    /// Endpoints to connect to (override the file).
    pub connect: Vec<String>,
}

/// Opens a peer session: listening and connecting where asked, multicast scouting off (the
/// nodes find each other by their endpoints, so nothing answers from elsewhere on the LAN).
pub fn open_session(options: &NetOptions) -> anyhow::Result<zenoh::Session> {
    let mut config = match &options.config_file {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| anyhow::anyhow!("zenoh configuration {}: {e}", path.display()))?,
        None => zenoh::Config::default(),
    };
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("zenoh configuration {key} = {value}: {e}"))
    };
    if options.config_file.is_none() {
        set(&mut config, "mode", "\"peer\"".into())?;
    }
    // A relative user dictionary is taken from the configuration file's directory, so that a
    // configuration works from any working directory.
    if let Some(path) = &options.config_file {
        if let Ok(text) = config.get_json("transport/auth/usrpwd/dictionary_file") {
            if let Ok(Some(file)) = serde_json::from_str::<Option<String>>(&text) {
                let file = PathBuf::from(file);
                if file.is_relative() {
                    let dir = path.parent().unwrap_or_else(|| std::path::Path::new("."));
                    let resolved = dir.join(file);
                    set(
                        &mut config,
                        "transport/auth/usrpwd/dictionary_file",
                        serde_json::to_string(&resolved.to_string_lossy())?,
                    )?;
                }
            }
        }
    }
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    if !options.listen.is_empty() {
        set(
            &mut config,
            "listen/endpoints",
            serde_json::to_string(&options.listen)?,
        )?;
    }
    if !options.connect.is_empty() {
        set(
            &mut config,
            "connect/endpoints",
            serde_json::to_string(&options.connect)?,
        )?;
    }
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the zenoh session: {e}"))
}

/// Closes a session (its declarations are undeclared, its links closed).
pub fn close_session(session: zenoh::Session) {
    if let Err(e) = session.close().wait() {
        eprintln!("closing the zenoh session: {e}");
    }
}
