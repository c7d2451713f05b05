//! A page's WebSocket: the state at up to 50 Hz and every event as it comes, out; jog
//! commands, in. The socket is the page's presence: while it is open the page has a client id
//! with a liveliness token on the network; when it closes (the tab closed, the connection
//! lost) the token goes, the task node cancels the page's tasks, and the jog stream falls
//! silent, so the control node's dead-man stops the arm.
//!
//! Out: `{"type": "hello", "client_id", "user", "role"}` first, then `{"type": "state",
//! "state": <ArmState>}`, `{"type": "event", "event": <event>}`, `{"type": "missed",
//! "events": n}` (a page that fell behind), `{"type": "refused", "error"}` (a jog refused).
//! In: `{"type": "jog", "twist": [...]}` or `{"type": "jog", "joint_rad_s": [...]}`, each
//! exactly the teleoperation command's fields and limits.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::Response;
use puma_net::TeleopCommand;
use puma_tasks::wire::API_VERSION;
use puma_tasks::TaskError;
use serde::Deserialize;
use tokio::sync::broadcast::error::RecvError;

use crate::login::Login;
use crate::server::Shared;

/// Shortest time between two states sent to a page: 50 Hz.
pub const STATE_PERIOD: Duration = Duration::from_millis(20);

/// Largest message a page may send.
const MAX_PAGE_MESSAGE_BYTES: usize = 4096;

/// What a page sends.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
enum PageMessage {
    /// One jog command: exactly a teleoperation command's velocity.
    Jog {
        #[serde(default)]
        twist: Option<[f64; 6]>,
        #[serde(default)]
        joint_rad_s: Option<[f64; 6]>,
    },
}

pub(crate) async fn upgrade(
    State(shared): State<Arc<Shared>>,
    headers: HeaderMap,
    ws: WebSocketUpgrade,
) -> Response {
    let (login, token) = match crate::api::caller(&shared, &headers) {
        Ok(c) => c,
        Err(r) => return r,
    };
    ws.max_message_size(MAX_PAGE_MESSAGE_BYTES)
        .on_upgrade(move |socket| async move {
            if let Err(e) = serve_page(shared, login, token, socket).await {
                eprintln!("puma web: a page's connection ended: {e:#}");
            }
        })
}

async fn send(socket: &mut WebSocket, text: &str) -> anyhow::Result<()> {
    socket.send(Message::Text(text.into())).await?;
    Ok(())
}

async fn serve_page(
    shared: Arc<Shared>,
    login: Login,
    token: Option<String>,
    mut socket: WebSocket,
) -> anyhow::Result<()> {
    let presence = shared.link.page_presence().await?;
    let client_id = presence.client_id.clone();
    if let Some(t) = &token {
        shared.logins.add_client(t, &client_id);
    }
    shared.pages_opened.fetch_add(1, Ordering::Relaxed);
    let result = page_loop(&shared, &login, &client_id, &mut socket).await;
    if let Some(t) = &token {
        shared.logins.remove_client(t, &client_id);
    }
    // The presence goes with the page: the task node cancels what it asked for.
    drop(presence);
    result
}

async fn page_loop(
    shared: &Shared,
    login: &Login,
    client_id: &str,
    socket: &mut WebSocket,
) -> anyhow::Result<()> {
    let hello = serde_json::json!({
        "type": "hello", "version": API_VERSION, "client_id": client_id,
        "user": login.user, "role": login.role,
    });
    send(socket, &hello.to_string()).await?;
    let mut states = shared.link.states();
    let mut events = shared.link.events();
    let mut closing = shared.closing.clone();
    let mut ticker = tokio::time::interval(STATE_PERIOD);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last_sent = 0;
    loop {
        tokio::select! {
            _ = ticker.tick() => {
                let frame = states.borrow_and_update().clone();
                if let Some(frame) = frame.filter(|f| f.sequence != last_sent) {
                    last_sent = frame.sequence;
                    send(socket, &frame.text).await?;
                }
            }
            event = events.recv() => match event {
                Ok(text) => send(socket, &text).await?,
                Err(RecvError::Lagged(n)) => {
                    send(socket, &format!(r#"{{"type":"missed","events":{n}}}"#)).await?;
                }
                Err(RecvError::Closed) => return Ok(()),
            },
            message = socket.recv() => match message {
                None => return Ok(()),
                Some(Err(e)) => return Err(e.into()),
                Some(Ok(Message::Text(text))) => {
                    if let Err(e) = on_page_message(shared, login, text.as_str()).await {
                        shared.count_refusal();
                        let refused = serde_json::json!({"type": "refused", "error": e});
                        send(socket, &refused.to_string()).await?;
                    }
                }
                Some(Ok(Message::Close(_))) => return Ok(()),
                Some(Ok(_)) => {}
            },
            _ = closing.changed() => {
                let _ = socket.send(Message::Close(None)).await;
                return Ok(());
            }
        }
    }
}

/// A page's message: checked (an operator's, a well-formed jog within the teleoperation
/// limits), then sent on.
async fn on_page_message(shared: &Shared, login: &Login, text: &str) -> Result<(), TaskError> {
    let message: PageMessage =
        serde_json::from_str(text).map_err(|e| TaskError::invalid("message", e.to_string()))?;
    match message {
        PageMessage::Jog { twist, joint_rad_s } => {
            if !login.role.may_command() {
                return Err(TaskError {
                    code: "forbidden".into(),
                    field: None,
                    message: format!(
                        "{} is an observer: observers see everything and command nothing",
                        login.user
                    ),
                });
            }
            let command = TeleopCommand {
                version: Some(API_VERSION),
                twist,
                joint_rad_s,
            };
            command.velocity()?;
            let body = serde_json::to_string(&command)
                .map_err(|e| TaskError::invalid("message", e.to_string()))?;
            shared.jog_commands.fetch_add(1, Ordering::Relaxed);
            shared.link.teleop(body).await
        }
    }
}
