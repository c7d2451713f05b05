//! The server: its options, the shared state of the handlers, the routes, and the thread that
//! runs it.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use axum::routing::{get, post};
use axum::Router;
use puma_net::zenoh;
use puma_net::Keys;
use serde::Serialize;

use crate::access::Access;
use crate::link::ArmLink;
use crate::login::Logins;

/// Where `puma serve --http` listens by default.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8080";

/// Something in the arm's world the 3D view draws (base frame, m).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum SceneObject {
    /// An axis-aligned box (a table, a pad).
    Box {
        /// Its name.
        name: String,
        /// Lowest corner (m).
        min_m: [f64; 3],
        /// Highest corner (m).
        max_m: [f64; 3],
    },
    /// A fiducial target, a square of side `size_m` in the x-y plane of its frame.
    Tag {
        /// The tag's id.
        id: u16,
        /// Its side (m).
        size_m: f64,
        /// Its centre (m).
        position_m: [f64; 3],
        /// Its orientation, x, y, z, w.
        quaternion_xyzw: [f64; 4],
    },
}

/// What the server serves.
#[derive(Debug, Clone)]
pub struct WebOptions {
    /// Where to listen (port 0: any free port).
    pub address: SocketAddr,
    /// The arm's keys.
    pub keys: Keys,
    /// The arm's URDF (`puma export urdf`): the 3D view and the limit bars come from it.
    pub urdf: String,
    /// What the 3D view draws around the arm.
    pub scene: Vec<SceneObject>,
    /// Who may log in, with which role.
    pub access: Access,
    /// The servo log's directory, whose runs the logs panel lists (none: no logs panel).
    pub log_dir: Option<PathBuf>,
}

/// What the server did, when it stops.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct WebSummary {
    /// Pages opened (WebSocket connections).
    pub pages_opened: u64,
    /// Task requests forwarded.
    pub tasks_forwarded: u64,
    /// Requests refused by the server itself (not logged in, an observer commanding, bad
    /// input).
    pub refused: u64,
    /// Teleoperation commands forwarded.
    pub jog_commands: u64,
    /// State messages refused (not a state of this API).
    pub bad_states: u64,
}

/// The handlers' shared state.
pub(crate) struct Shared {
    pub options: WebOptions,
    pub link: ArmLink,
    pub logins: Logins,
    pub pages_opened: AtomicU64,
    pub tasks_forwarded: AtomicU64,
    pub refused: AtomicU64,
    pub jog_commands: AtomicU64,
    /// Becomes true when the server stops: the pages' sockets close.
    pub closing: tokio::sync::watch::Receiver<bool>,
}

impl Shared {
    pub fn count_refusal(&self) {
        self.refused.fetch_add(1, Ordering::Relaxed);
    }
}

/// A running web server.
pub struct WebServer {
    address: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<anyhow::Result<WebSummary>>>,
}

fn router(shared: Arc<Shared>) -> Router {
    Router::new()
        .route("/", get(crate::api::index))
        .route("/assets/{*path}", get(crate::api::asset))
        .route("/api/session", get(crate::api::session))
        .route("/api/login", post(crate::api::login))
        .route("/api/logout", post(crate::api::logout))
        .route("/api/robot.urdf", get(crate::api::urdf))
        .route("/api/scene", get(crate::api::scene))
        .route("/api/task/{name}", post(crate::api::task))
        .route("/api/knots/from-toml", post(crate::api::knots_from_toml))
        .route("/api/knots/to-toml", post(crate::api::knots_to_toml))
        .route("/api/logs", get(crate::api::logs))
        .route("/api/logs/{file}", get(crate::api::log_file))
        .route("/ws", get(crate::feed::upgrade))
        .layer(axum::extract::DefaultBodyLimit::max(
            puma_tasks::wire::MAX_MESSAGE_BYTES,
        ))
        .with_state(shared)
}

impl WebServer {
    /// Starts serving on a thread of its own (a tokio runtime of two workers), with a Zenoh
    /// session opened by `open_session` on that runtime: the server's own, with its own
    /// credentials. Returns once the port is bound and the session open.
    pub fn start(
        options: WebOptions,
        open_session: impl FnOnce() -> anyhow::Result<zenoh::Session> + Send + 'static,
    ) -> anyhow::Result<Self> {
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new().name("puma-web".into()).spawn(
            move || -> anyhow::Result<WebSummary> {
                let runtime = tokio::runtime::Builder::new_multi_thread()
                    .worker_threads(2)
                    .thread_name("puma-web-worker")
                    .enable_all()
                    .build()?;
                runtime.block_on(async move {
                    let started = async {
                        let session = open_session()?;
                        let link = ArmLink::start(session.clone(), options.keys.clone()).await?;
                        let listener = tokio::net::TcpListener::bind(options.address)
                            .await
                            .map_err(|e| anyhow::anyhow!("--http {}: {e}", options.address))?;
                        let address = listener.local_addr()?;
                        anyhow::Ok((session, link, listener, address))
                    }
                    .await;
                    let (session, link, listener, address) = match started {
                        Ok(s) => s,
                        Err(e) => {
                            let text = format!("{e:#}");
                            let _ = ready_tx.send(Err(e));
                            anyhow::bail!(text);
                        }
                    };
                    let (closing_tx, closing) = tokio::sync::watch::channel(false);
                    let shared = Arc::new(Shared {
                        options,
                        link,
                        logins: Logins::default(),
                        pages_opened: AtomicU64::new(0),
                        tasks_forwarded: AtomicU64::new(0),
                        refused: AtomicU64::new(0),
                        jog_commands: AtomicU64::new(0),
                        closing,
                    });
                    let _ = ready_tx.send(Ok(address));
                    axum::serve(listener, router(shared.clone()))
                        .with_graceful_shutdown(async move {
                            let _ = stop_rx.await;
                            let _ = closing_tx.send(true);
                        })
                        .await?;
                    let summary = WebSummary {
                        pages_opened: shared.pages_opened.load(Ordering::Relaxed),
                        tasks_forwarded: shared.tasks_forwarded.load(Ordering::Relaxed),
                        refused: shared.refused.load(Ordering::Relaxed),
                        jog_commands: shared.jog_commands.load(Ordering::Relaxed),
                        bad_states: shared.link.counters().bad_states.load(Ordering::Relaxed),
                    };
                    drop(shared);
                    if let Err(e) = session.close().await {
                        eprintln!("puma web: closing the zenoh session: {e}");
                    }
                    Ok(summary)
                })
            },
        )?;
        let address = ready_rx
            .recv()
            .map_err(|_| anyhow::anyhow!("the web server's thread ended before it was ready"))??;
        Ok(Self {
            address,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Stops serving (open pages are closed, which ends their presence on the network) and
    /// says what it did.
    pub fn shutdown(mut self) -> anyhow::Result<WebSummary> {
        self.stop_thread()
    }

    fn stop_thread(&mut self) -> anyhow::Result<WebSummary> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow::anyhow!("the web server's thread panicked"))?,
            None => Ok(WebSummary::default()),
        }
    }
}

impl Drop for WebServer {
    fn drop(&mut self) {
        if self.thread.is_some() {
            if let Err(e) = self.stop_thread() {
                eprintln!("puma web: {e:#}");
            }
        }
    }
}
