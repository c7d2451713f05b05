//! The HTTP side: the page and its files, login, and the requests the page makes. Every
//! request that commands the arm is checked here (logged in, an operator, a well-formed task)
//! before it becomes a task request on the network, where the task node checks it again.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use puma_tasks::requests::{parse_task, TASK_NAMES};
use puma_tasks::wire::{PathSpec, API_VERSION};
use puma_tasks::TaskError;
use puma_traj::Trajectory;
use serde::Deserialize;

use crate::access::Role;
use crate::login::{self, Login};
use crate::server::Shared;

/// The plan preview's sample period (s): 50 Hz is smooth at any zoom the page offers.
const PREVIEW_PERIOD_S: f64 = 0.02;

/// A refusal as every reply carries an error: `{"version", "ok": false, "error"}`.
pub(crate) fn refusal(status: StatusCode, error: TaskError) -> Response {
    let body = serde_json::json!({"version": API_VERSION, "ok": false, "error": error});
    (status, json_headers(), body.to_string()).into_response()
}

fn json_headers() -> [(header::HeaderName, HeaderValue); 2] {
    [
        (
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        ),
        (header::CACHE_CONTROL, HeaderValue::from_static("no-store")),
    ]
}

fn forbidden(message: impl Into<String>) -> TaskError {
    TaskError {
        code: "forbidden".into(),
        field: None,
        message: message.into(),
    }
}

/// The caller's login and session token (`None` without access control), or the refusal.
pub(crate) fn caller(
    shared: &Shared,
    headers: &HeaderMap,
) -> Result<(Login, Option<String>), Response> {
    if !shared.options.access.login_required() {
        return Ok((
            Login {
                user: "anyone".into(),
                role: Role::Operator,
            },
            None,
        ));
    }
    let token = headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .find_map(login::token_in_cookies)
        .map(str::to_string);
    match token.as_deref().and_then(|t| shared.logins.get(t)) {
        Some(login) => Ok((login, token)),
        None => {
            shared.count_refusal();
            Err(refusal(
                StatusCode::UNAUTHORIZED,
                forbidden("not logged in (or the login expired): log in first"),
            ))
        }
    }
}

/// The caller, who must be allowed to command.
fn commander(shared: &Shared, headers: &HeaderMap) -> Result<(Login, Option<String>), Response> {
    let (login, token) = caller(shared, headers)?;
    if !login.role.may_command() {
        shared.count_refusal();
        return Err(refusal(
            StatusCode::FORBIDDEN,
            forbidden(format!(
                "{} is an observer: observers see everything and command nothing",
                login.user
            )),
        ));
    }
    Ok((login, token))
}

pub(crate) async fn index() -> Response {
    asset_response("index.html")
}

pub(crate) async fn asset(Path(path): Path<String>) -> Response {
    asset_response(&path)
}

fn asset_response(path: &str) -> Response {
    match crate::assets::find(path) {
        Some(a) => (
            [
                (
                    header::CONTENT_TYPE,
                    HeaderValue::from_static(a.content_type),
                ),
                (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
            ],
            a.bytes,
        )
            .into_response(),
        None => refusal(
            StatusCode::NOT_FOUND,
            TaskError::invalid("path", format!("no file /assets/{path}")),
        ),
    }
}

fn session_body(shared: &Shared, login: &Login) -> String {
    serde_json::json!({
        "version": API_VERSION,
        "user": login.user,
        "role": login.role,
        "access_control": shared.options.access.login_required(),
        "arm": shared.options.keys.arm,
        "logs": shared.options.log_dir.is_some(),
    })
    .to_string()
}

pub(crate) async fn session(State(shared): State<Arc<Shared>>, headers: HeaderMap) -> Response {
    match caller(&shared, &headers) {
        Ok((login, _)) => (json_headers(), session_body(&shared, &login)).into_response(),
        Err(r) => r,
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Credentials {
    user: String,
    password: String,
}

pub(crate) async fn login(State(shared): State<Arc<Shared>>, body: String) -> Response {
    let credentials: Credentials = match serde_json::from_str(&body) {
        Ok(c) => c,
        Err(e) => {
            shared.count_refusal();
            return refusal(
                StatusCode::BAD_REQUEST,
                TaskError::invalid("body", format!("{e}: expected {{\"user\", \"password\"}}")),
            );
        }
    };
    let role = match shared
        .options
        .access
        .login(&credentials.user, &credentials.password)
    {
        Ok(role) => role,
        Err(e) => {
            shared.count_refusal();
            eprintln!("puma web: login refused for {:?}", credentials.user);
            return refusal(StatusCode::UNAUTHORIZED, forbidden(e.to_string()));
        }
    };
    let login = Login {
        user: credentials.user,
        role,
    };
    let token = match shared.logins.start(login.clone()) {
        Ok(t) => t,
        Err(e) => {
            return refusal(
                StatusCode::INTERNAL_SERVER_ERROR,
                TaskError::link(format!("no random token: {e}")),
            )
        }
    };
    eprintln!("puma web: {} logged in ({:?})", login.user, login.role);
    let cookie = HeaderValue::from_str(&login::set_cookie(&token)).expect("hex token");
    (
        [(header::SET_COOKIE, cookie)],
        json_headers(),
        session_body(&shared, &login),
    )
        .into_response()
}

pub(crate) async fn logout(State(shared): State<Arc<Shared>>, headers: HeaderMap) -> Response {
    if let Ok((_, Some(token))) = caller(&shared, &headers) {
        shared.logins.end(&token);
    }
    let cookie = HeaderValue::from_str(&login::clear_cookie()).expect("ASCII");
    (
        [(header::SET_COOKIE, cookie)],
        json_headers(),
        r#"{"ok":true}"#,
    )
        .into_response()
}

pub(crate) async fn urdf(State(shared): State<Arc<Shared>>, headers: HeaderMap) -> Response {
    if let Err(r) = caller(&shared, &headers) {
        return r;
    }
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/xml"),
        )],
        shared.options.urdf.clone(),
    )
        .into_response()
}

pub(crate) async fn scene(State(shared): State<Arc<Shared>>, headers: HeaderMap) -> Response {
    if let Err(r) = caller(&shared, &headers) {
        return r;
    }
    let body = serde_json::json!({"version": API_VERSION, "objects": shared.options.scene});
    (json_headers(), body.to_string()).into_response()
}

#[derive(Deserialize)]
pub(crate) struct TaskQuery {
    /// The page's client id (its presence on the network): its tasks are cancelled when it
    /// goes.
    client: Option<String>,
}

/// `POST /api/task/<name>`: the body is the task's JSON as on `puma/<arm>/task/<name>`; the
/// reply is the task node's.
pub(crate) async fn task(
    State(shared): State<Arc<Shared>>,
    Path(name): Path<String>,
    Query(query): Query<TaskQuery>,
    headers: HeaderMap,
    body: String,
) -> Response {
    let (login, token) = match commander(&shared, &headers) {
        Ok(c) => c,
        Err(r) => return r,
    };
    let bad = |shared: &Shared, e: TaskError| {
        shared.count_refusal();
        refusal(StatusCode::BAD_REQUEST, e)
    };
    if !TASK_NAMES.contains(&name.as_str()) {
        return bad(
            &shared,
            TaskError::invalid(
                "task",
                format!("unknown task {name:?}; tasks: {}", TASK_NAMES.join(", ")),
            ),
        );
    }
    let mut value: serde_json::Value = if body.trim().is_empty() {
        serde_json::json!({"version": API_VERSION})
    } else {
        match serde_json::from_str(&body) {
            Ok(v) => v,
            Err(e) => return bad(&shared, TaskError::invalid("body", e.to_string())),
        }
    };
    let Some(object) = value.as_object_mut() else {
        return bad(
            &shared,
            TaskError::invalid("body", "expected a JSON object"),
        );
    };
    if object.contains_key("client_id") {
        return bad(
            &shared,
            TaskError::invalid("client_id", "set by the server from the page (?client=...)"),
        );
    }
    if let Some(client) = query.client {
        let owned = match &token {
            Some(t) => shared.logins.owns_client(t, &client),
            // Without access control any page's id is taken as given.
            None => client.starts_with("web-"),
        };
        if !owned {
            return bad(
                &shared,
                TaskError::invalid("client", format!("{client:?} is not a page of this login")),
            );
        }
        object.insert("client_id".into(), client.into());
    }
    let text = value.to_string();
    if let Err(e) = parse_task(&name, text.as_bytes()) {
        return bad(&shared, e);
    }
    shared.tasks_forwarded.fetch_add(1, Ordering::Relaxed);
    eprintln!("puma web: {} asks for {name}", login.user);
    match shared.link.task(&name, text).await {
        Ok(reply) => {
            let reply = if name == "plan" {
                with_preview(&reply)
            } else {
                reply
            };
            (json_headers(), reply).into_response()
        }
        Err(e) => refusal(StatusCode::BAD_GATEWAY, e),
    }
}

/// A `plan` reply with `preview`: the planned path sampled every 20 ms (`t_s`, `q_rad`,
/// `qd_rad_s`), for the page's plot of the joint curves.
fn with_preview(reply: &str) -> String {
    let Ok(mut value) = serde_json::from_str::<serde_json::Value>(reply) else {
        return reply.to_string();
    };
    let path = value
        .pointer("/plan/path")
        .cloned()
        .and_then(|p| serde_json::from_value::<PathSpec>(p).ok())
        .and_then(|p| p.to_path().ok());
    if let Some(path) = path {
        let steps = (path.duration_s() / PREVIEW_PERIOD_S).ceil() as usize;
        let (mut t_s, mut q_rad, mut qd_rad_s) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..=steps {
            let t = (k as f64 * PREVIEW_PERIOD_S).min(path.duration_s());
            let s = path.sample(t);
            t_s.push(t);
            q_rad.push(<[f64; 6]>::from(s.q));
            qd_rad_s.push(<[f64; 6]>::from(s.qd));
        }
        value["preview"] = serde_json::json!({"t_s": t_s, "q_rad": q_rad, "qd_rad_s": qd_rad_s});
    }
    value.to_string()
}

pub(crate) async fn knots_from_toml(
    State(shared): State<Arc<Shared>>,
    headers: HeaderMap,
    body: String,
) -> Response {
    if let Err(r) = caller(&shared, &headers) {
        return r;
    }
    match crate::knots::from_toml(&body) {
        Ok(knots) => (
            json_headers(),
            serde_json::json!({"version": API_VERSION, "ok": true, "knots": knots}).to_string(),
        )
            .into_response(),
        Err(e) => refusal(StatusCode::BAD_REQUEST, e),
    }
}

pub(crate) async fn knots_to_toml(
    State(shared): State<Arc<Shared>>,
    headers: HeaderMap,
    body: String,
) -> Response {
    if let Err(r) = caller(&shared, &headers) {
        return r;
    }
    let knots = match serde_json::from_str::<serde_json::Value>(&body) {
        Ok(k) => k,
        Err(e) => {
            return refusal(
                StatusCode::BAD_REQUEST,
                TaskError::invalid("body", e.to_string()),
            )
        }
    };
    match crate::knots::to_toml(&knots) {
        Ok(text) => (
            [(
                header::CONTENT_TYPE,
                HeaderValue::from_static("application/toml"),
            )],
            text,
        )
            .into_response(),
        Err(e) => refusal(StatusCode::BAD_REQUEST, e),
    }
}

/// The log directory, or the refusal of a server without one.
fn log_dir(shared: &Shared) -> Result<std::path::PathBuf, Response> {
    shared.options.log_dir.clone().ok_or_else(|| {
        refusal(
            StatusCode::NOT_FOUND,
            TaskError::invalid("logs", "this server has no log directory (--log-dir)"),
        )
    })
}

pub(crate) async fn logs(State(shared): State<Arc<Shared>>, headers: HeaderMap) -> Response {
    if let Err(r) = caller(&shared, &headers) {
        return r;
    }
    let dir = match log_dir(&shared) {
        Ok(d) => d,
        Err(r) => return r,
    };
    match tokio::task::spawn_blocking(move || crate::logs::list(&dir)).await {
        Ok(Ok(runs)) => (
            json_headers(),
            serde_json::json!({"version": API_VERSION, "runs": runs}).to_string(),
        )
            .into_response(),
        Ok(Err(e)) => refusal(
            StatusCode::INTERNAL_SERVER_ERROR,
            TaskError::link(format!("listing the logs: {e}")),
        ),
        Err(e) => refusal(
            StatusCode::INTERNAL_SERVER_ERROR,
            TaskError::link(e.to_string()),
        ),
    }
}

#[derive(Deserialize)]
pub(crate) struct LogQuery {
    /// `csv`: an MCAP file's ticks as CSV.
    format: Option<String>,
}

pub(crate) async fn log_file(
    State(shared): State<Arc<Shared>>,
    Path(file): Path<String>,
    Query(query): Query<LogQuery>,
    headers: HeaderMap,
) -> Response {
    if let Err(r) = caller(&shared, &headers) {
        return r;
    }
    let dir = match log_dir(&shared) {
        Ok(d) => d,
        Err(r) => return r,
    };
    let as_csv = match query.format.as_deref() {
        None => false,
        Some("csv") => true,
        Some(other) => {
            return refusal(
                StatusCode::BAD_REQUEST,
                TaskError::invalid("format", format!("{other:?}: expected csv")),
            )
        }
    };
    let name = file.clone();
    let read = tokio::task::spawn_blocking(move || crate::logs::read(&dir, &name, as_csv)).await;
    match read {
        Ok(Ok((bytes, content_type, download_name))) => {
            let disposition =
                HeaderValue::from_str(&format!("attachment; filename=\"{download_name}\""))
                    .unwrap_or(HeaderValue::from_static("attachment"));
            (
                [
                    (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
                    (header::CONTENT_DISPOSITION, disposition),
                ],
                Body::from(bytes),
            )
                .into_response()
        }
        Ok(Err(e)) => refusal(StatusCode::NOT_FOUND, e),
        Err(e) => refusal(
            StatusCode::INTERNAL_SERVER_ERROR,
            TaskError::link(e.to_string()),
        ),
    }
}
