//! Who may log in to the page and what each may do: the users and roles of the Zenoh network's
//! own authentication and access control, read from the same configuration file, so that the
//! page grants nobody more than the network would.
//!
//! A user is an **operator** when a policy of the access-control list gives a subject that
//! matches the user a rule allowing `query` on the arm's task keys (`puma/<arm>/task/move`),
//! as the sample `config/zenoh-acl.json5` does for `operator`; every other user of the
//! dictionary is an **observer**. Without a user dictionary there is no login: the page is
//! open, as the network is, and everyone is an operator.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use puma_net::zenoh::key_expr::KeyExpr;
use serde::{Deserialize, Serialize};
use subtle::ConstantTimeEq;

/// What a logged-in user may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// Sees everything and commands the arm.
    Operator,
    /// Sees everything, commands nothing.
    Observer,
}

impl Role {
    /// Whether this role may command the arm.
    pub fn may_command(self) -> bool {
        self == Role::Operator
    }
}

/// Why the access configuration cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum AccessError {
    /// The Zenoh configuration file.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The user dictionary.
    #[error("{path}, line {line}: {message}")]
    Users {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// A login refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown user or wrong password")]
pub struct LoginRefused;

#[derive(Debug, Clone)]
struct User {
    password: String,
    role: Role,
}

/// The page's users, or none (open access).
#[derive(Debug, Clone, Default)]
pub struct Access {
    users: Option<HashMap<String, User>>,
}

/// The parts of Zenoh's access-control list that decide the roles.
#[derive(Debug, Deserialize)]
struct AclConfig {
    #[serde(default)]
    enabled: bool,
    #[serde(default)]
    default_permission: Option<String>,
    #[serde(default)]
    rules: Vec<AclRule>,
    #[serde(default)]
    subjects: Vec<AclSubject>,
    #[serde(default)]
    policies: Vec<AclPolicy>,
}

#[derive(Debug, Deserialize)]
struct AclRule {
    id: String,
    #[serde(default)]
    messages: Vec<String>,
    #[serde(default)]
    flows: Vec<String>,
    permission: String,
    #[serde(default)]
    key_exprs: Vec<String>,
}

#[derive(Debug, Deserialize)]
struct AclSubject {
    id: String,
    #[serde(default)]
    usernames: Option<Vec<String>>,
}

#[derive(Debug, Deserialize)]
struct AclPolicy {
    #[serde(default)]
    rules: Vec<String>,
    #[serde(default)]
    subjects: Vec<String>,
}

impl Access {
    /// No login, everyone an operator (a network without authentication).
    pub fn open() -> Self {
        Self { users: None }
    }

    /// Whether the page asks for a login.
    pub fn login_required(&self) -> bool {
        self.users.is_some()
    }

    /// The users and roles of the Zenoh configuration `path` (JSON5), for arm `arm`: its user
    /// dictionary (`transport/auth/usrpwd/dictionary_file`, relative to the file) and its
    /// access-control list. A configuration without a dictionary gives open access.
    pub fn from_zenoh_config(path: &Path, arm: &str) -> Result<Self, AccessError> {
        let config_error = |message: String| AccessError::Config {
            path: path.display().to_string(),
            message,
        };
        let config =
            puma_net::zenoh::Config::from_file(path).map_err(|e| config_error(e.to_string()))?;
        let dictionary = config
            .get_json("transport/auth/usrpwd/dictionary_file")
            .ok()
            .and_then(|text| serde_json::from_str::<Option<String>>(&text).ok().flatten());
        let Some(dictionary) = dictionary else {
            return Ok(Self::open());
        };
        let mut dictionary = PathBuf::from(dictionary);
        if dictionary.is_relative() {
            dictionary = path.parent().unwrap_or(Path::new(".")).join(dictionary);
        }
        let acl: Option<AclConfig> = match config.get_json("access_control") {
            Ok(text) => Some(
                serde_json::from_str(&text)
                    .map_err(|e| config_error(format!("access_control: {e}")))?,
            ),
            Err(_) => None,
        };
        let text = std::fs::read_to_string(&dictionary).map_err(|e| AccessError::Users {
            path: dictionary.display().to_string(),
            line: 0,
            message: e.to_string(),
        })?;
        let probe = format!("puma/{arm}/task/move");
        let mut users = HashMap::new();
        for (index, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let Some((name, password)) = line.split_once(':') else {
                return Err(AccessError::Users {
                    path: dictionary.display().to_string(),
                    line: index + 1,
                    message: "expected user:password".into(),
                });
            };
            let role = match &acl {
                Some(acl) => acl_role(acl, name, &probe).map_err(config_error)?,
                None => Role::Operator,
            };
            users.insert(
                name.to_string(),
                User {
                    password: password.to_string(),
                    role,
                },
            );
        }
        Ok(Self { users: Some(users) })
    }

    /// The role of `user` with `password`.
    pub fn login(&self, user: &str, password: &str) -> Result<Role, LoginRefused> {
        let Some(users) = &self.users else {
            return Ok(Role::Operator);
        };
        let found = users.get(user).ok_or(LoginRefused)?;
        if bool::from(found.password.as_bytes().ct_eq(password.as_bytes())) {
            Ok(found.role)
        } else {
            Err(LoginRefused)
        }
    }

    /// The users known and their roles, sorted by name (for the server's start-up line).
    pub fn roles(&self) -> Vec<(String, Role)> {
        let mut out: Vec<_> = self
            .users
            .iter()
            .flatten()
            .map(|(name, user)| (name.clone(), user.role))
            .collect();
        out.sort();
        out
    }
}

/// Whether the list lets `user` query `probe` (a task key) inbound, as Zenoh decides it: an
/// allowing rule in a policy of a subject that matches the user, or the default permission.
fn acl_role(acl: &AclConfig, user: &str, probe: &str) -> Result<Role, String> {
    if !acl.enabled || acl.default_permission.as_deref() == Some("allow") {
        return Ok(Role::Operator);
    }
    let probe = KeyExpr::try_from(probe.to_string()).map_err(|e| e.to_string())?;
    let subject_matches = |id: &str| {
        acl.subjects.iter().any(|s| {
            s.id == id
                && s.usernames
                    .as_ref()
                    .is_none_or(|names| names.iter().any(|n| n == user))
        })
    };
    for policy in &acl.policies {
        if !policy.subjects.iter().any(|s| subject_matches(s)) {
            continue;
        }
        for rule in acl.rules.iter().filter(|r| policy.rules.contains(&r.id)) {
            let allows_query = rule.permission == "allow"
                && rule.messages.iter().any(|m| m == "query")
                && rule.flows.iter().any(|f| f == "ingress");
            if !allows_query {
                continue;
            }
            for key in &rule.key_exprs {
                let key = KeyExpr::try_from(key.clone())
                    .map_err(|e| format!("access_control rule {}: {key}: {e}", rule.id))?;
                if key.intersects(&probe) {
                    return Ok(Role::Operator);
                }
            }
        }
    }
    Ok(Role::Observer)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo_config() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/zenoh-acl.json5")
    }

    #[test]
    fn the_sample_acl_makes_operator_an_operator_and_observer_an_observer() {
        let access = Access::from_zenoh_config(&repo_config(), "puma560").unwrap();
        assert!(access.login_required());
        let roles: HashMap<_, _> = access.roles().into_iter().collect();
        assert_eq!(roles["operator"], Role::Operator);
        assert_eq!(roles["observer"], Role::Observer);
        // The nodes' own user may do everything under puma/.
        assert_eq!(roles["puma-node"], Role::Operator);
        assert_eq!(
            access.login("operator", "sample-operator-password"),
            Ok(Role::Operator)
        );
        assert_eq!(
            access.login("observer", "sample-observer-password"),
            Ok(Role::Observer)
        );
        assert_eq!(access.login("operator", "wrong"), Err(LoginRefused));
        assert_eq!(access.login("nobody", "x"), Err(LoginRefused));
        // Another arm's task keys are not what operator's rule names... it names puma/*:
        // every arm.
        let other = Access::from_zenoh_config(&repo_config(), "left").unwrap();
        assert_eq!(
            other.login("operator", "sample-operator-password"),
            Ok(Role::Operator)
        );
    }

    #[test]
    fn without_a_dictionary_the_page_is_open() {
        let access = Access::open();
        assert!(!access.login_required());
        assert_eq!(access.login("", ""), Ok(Role::Operator));
    }

    #[test]
    fn the_rule_decides_not_the_name() {
        let acl: AclConfig = serde_json::from_value(serde_json::json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": [
                {"id": "watch", "messages": ["declare_subscriber"], "flows": ["ingress"],
                 "permission": "allow", "key_exprs": ["puma/**"]},
                {"id": "left-only", "messages": ["query"], "flows": ["ingress"],
                 "permission": "allow", "key_exprs": ["puma/left/task/**"]},
                {"id": "denied", "messages": ["query"], "flows": ["ingress"],
                 "permission": "deny", "key_exprs": ["puma/**"]}
            ],
            "subjects": [{"id": "a", "usernames": ["alice"]}, {"id": "b", "usernames": ["bob"]}],
            "policies": [
                {"rules": ["watch", "left-only"], "subjects": ["a"]},
                {"rules": ["watch", "denied"], "subjects": ["b"]}
            ]
        }))
        .unwrap();
        assert_eq!(
            acl_role(&acl, "alice", "puma/left/task/move"),
            Ok(Role::Operator)
        );
        assert_eq!(
            acl_role(&acl, "alice", "puma/right/task/move"),
            Ok(Role::Observer)
        );
        assert_eq!(
            acl_role(&acl, "bob", "puma/left/task/move"),
            Ok(Role::Observer)
        );
        assert_eq!(
            acl_role(&acl, "carol", "puma/left/task/move"),
            Ok(Role::Observer)
        );
    }
}
