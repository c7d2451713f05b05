//! Login sessions: a random token in an HTTP-only, same-site cookie names the user and role;
//! each page opened under it gets a client id of its own (its liveliness token on the
//! network), which only that login may use.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::access::Role;

/// The session cookie's name.
pub const COOKIE: &str = "puma_session";

/// How long a login lasts without use.
pub const IDLE_LIMIT: Duration = Duration::from_secs(12 * 3600);

/// Most logins kept at once: the oldest idle one goes first beyond this.
const MAX_LOGINS: usize = 1024;

/// A logged-in user.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Login {
    /// The user's name (`anyone` without access control).
    pub user: String,
    /// What the user may do.
    pub role: Role,
}

#[derive(Debug)]
struct Entry {
    login: Login,
    last_used: Instant,
    clients: HashSet<String>,
}

/// The logins of one server.
#[derive(Debug, Clone, Default)]
pub struct Logins {
    inner: Arc<Mutex<HashMap<String, Entry>>>,
}

/// 128 random bits in hex, from the operating system.
pub fn random_token() -> std::io::Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| std::io::Error::other(e.to_string()))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

impl Logins {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Entry>> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Starts a login: its token.
    pub fn start(&self, login: Login) -> std::io::Result<String> {
        let token = random_token()?;
        let mut map = self.lock();
        map.retain(|_, e| e.last_used.elapsed() < IDLE_LIMIT);
        if map.len() >= MAX_LOGINS {
            if let Some(oldest) = map
                .iter()
                .min_by_key(|(_, e)| e.last_used)
                .map(|(t, _)| t.clone())
            {
                map.remove(&oldest);
            }
        }
        map.insert(
            token.clone(),
            Entry {
                login,
                last_used: Instant::now(),
                clients: HashSet::new(),
            },
        );
        Ok(token)
    }

    /// The login of `token`, if it is current (and marks it used).
    pub fn get(&self, token: &str) -> Option<Login> {
        let mut map = self.lock();
        let entry = map.get_mut(token)?;
        if entry.last_used.elapsed() >= IDLE_LIMIT {
            map.remove(token);
            return None;
        }
        entry.last_used = Instant::now();
        Some(entry.login.clone())
    }

    /// Ends a login.
    pub fn end(&self, token: &str) {
        self.lock().remove(token);
    }

    /// Records that `client` (a page's client id) belongs to the login `token`.
    pub fn add_client(&self, token: &str, client: &str) {
        if let Some(e) = self.lock().get_mut(token) {
            e.clients.insert(client.to_string());
        }
    }

    /// Forgets a page's client id.
    pub fn remove_client(&self, token: &str, client: &str) {
        if let Some(e) = self.lock().get_mut(token) {
            e.clients.remove(client);
        }
    }

    /// Whether `client` is a page of the login `token`.
    pub fn owns_client(&self, token: &str, client: &str) -> bool {
        self.lock()
            .get(token)
            .is_some_and(|e| e.clients.contains(client))
    }
}

/// The session token in a `Cookie` header, if any.
pub fn token_in_cookies(header: &str) -> Option<&str> {
    header
        .split(';')
        .map(str::trim)
        .find_map(|pair| pair.strip_prefix(COOKIE)?.strip_prefix('='))
        .filter(|t| !t.is_empty() && t.len() <= 64 && t.bytes().all(|b| b.is_ascii_hexdigit()))
}

/// The `Set-Cookie` value for `token` (HTTP only, same site only, the whole site).
pub fn set_cookie(token: &str) -> String {
    format!("{COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/")
}

/// The `Set-Cookie` value that ends the cookie.
pub fn clear_cookie() -> String {
    format!("{COOKIE}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_login_lives_by_its_token_and_owns_its_pages() {
        let logins = Logins::default();
        let login = Login {
            user: "operator".into(),
            role: Role::Operator,
        };
        let a = logins.start(login.clone()).unwrap();
        let b = logins.start(login.clone()).unwrap();
        assert_ne!(a, b);
        assert_eq!(a.len(), 32);
        assert_eq!(logins.get(&a), Some(login));
        logins.add_client(&a, "web-1");
        assert!(logins.owns_client(&a, "web-1"));
        assert!(!logins.owns_client(&b, "web-1"));
        logins.remove_client(&a, "web-1");
        assert!(!logins.owns_client(&a, "web-1"));
        logins.end(&a);
        assert_eq!(logins.get(&a), None);
    }

    #[test]
    fn the_token_is_read_from_the_cookie_header_and_nothing_else() {
        assert_eq!(
            token_in_cookies("theme=dark; puma_session=00ff; x=1"),
            Some("00ff")
        );
        assert_eq!(token_in_cookies("puma_session="), None);
        assert_eq!(token_in_cookies("puma_session=../etc"), None);
        assert_eq!(token_in_cookies("puma_sessionx=00"), None);
        assert_eq!(token_in_cookies("other=1"), None);
    }
}
