//! The operator's web page beside the nodes: `puma serve` serves it by default (`--http ADDR`,
//! `--no-http`), `puma node web` on a PC of its own. Either way the web server is a Zenoh
//! client of the nodes with a session of its own.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use puma_model::Model;
use puma_net::{Keys, NetOptions};
use puma_web::{Access, SceneObject, WebOptions, WebServer};

/// The page's options for `puma serve`.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeWebArgs {
    /// Serve the operator's web page on ADDR.
    #[arg(long, value_name = "ADDR", default_value = puma_web::DEFAULT_ADDRESS)]
    pub http: SocketAddr,
    /// Do not serve the web page.
    #[arg(long)]
    pub no_http: bool,
    /// The web server's own Zenoh configuration: its credentials when the network has access
    /// control (e.g. config/zenoh-web.json5). Default: a plain session connecting to this
    /// process's endpoints.
    #[arg(long, value_name = "FILE")]
    pub web_zenoh_config: Option<PathBuf>,
}

/// The page's options for `puma node web`.
#[derive(clap::Args, Debug, Clone)]
pub struct WebNodeArgs {
    /// Serve the operator's web page on ADDR.
    #[arg(long, value_name = "ADDR", default_value = puma_web::DEFAULT_ADDRESS)]
    pub http: SocketAddr,
    /// Who may log in and as what: the Zenoh configuration holding the network's user
    /// dictionary and access control (e.g. config/zenoh-acl.json5). Default: open access.
    #[arg(long, value_name = "FILE")]
    pub web_access: Option<PathBuf>,
    /// The servo log's directory (as the control node's --log-dir), for the logs panel.
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// The world the 3D view draws: `table` (default), `pad`, `empty` or a scene file (as the
    /// control node's --scene).
    #[arg(long, value_name = "NAME|FILE", default_value = "table")]
    pub scene: String,
}

/// The arm's surroundings for the 3D view, in the model's base frame: the scene's boxes and
/// the fiducial targets of the simulated cameras' table.
pub fn scene_objects(model: &Model, scene: &str) -> anyhow::Result<Vec<SceneObject>> {
    let scene = puma_sim::Scene::load(scene).map_err(|e| anyhow::anyhow!("--scene: {e}"))?;
    // The scene and the targets are written in the reference set's base frame.
    let base_from_reference = model.base_in_reference().inverse();
    let mut objects = Vec::new();
    if let Some(scene) = scene.transformed(&base_from_reference) {
        for p in &scene.primitives {
            if let puma_sim::scene::Shape::Box { min_m, max_m } = p.shape {
                objects.push(SceneObject::Box {
                    name: p.name.clone(),
                    min_m: min_m.coords.into(),
                    max_m: max_m.coords.into(),
                });
            }
        }
    }
    for placed in puma_vision::VisualScene::default_table().tags {
        let pose = base_from_reference * placed.base_from_tag;
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&pose.rotation)
            .into_inner()
            .coords;
        objects.push(SceneObject::Tag {
            id: placed.tag.id,
            size_m: placed.tag.size_m,
            position_m: pose.translation.vector.into(),
            quaternion_xyzw: [q.x, q.y, q.z, q.w],
        });
    }
    Ok(objects)
}

/// Everything but the network side of the web server's options.
pub fn web_options(
    model: &Model,
    keys: &Keys,
    address: SocketAddr,
    access: Access,
    log_dir: Option<PathBuf>,
    scene: &str,
) -> anyhow::Result<WebOptions> {
    Ok(WebOptions {
        address,
        keys: keys.clone(),
        urdf: crate::bridges::arm_urdf(model)?,
        scene: scene_objects(model, scene)?,
        access,
        log_dir,
    })
}

/// The users and roles of `file` (a Zenoh configuration), or open access without one.
pub fn access_of(file: Option<&Path>, keys: &Keys) -> anyhow::Result<Access> {
    match file {
        Some(path) => Ok(Access::from_zenoh_config(path, &keys.arm)?),
        None => Ok(Access::open()),
    }
}

/// Whether the Zenoh configuration `path` holds credentials (a user/password to log in with).
pub fn has_credentials(path: &Path) -> anyhow::Result<bool> {
    let config = puma_net::zenoh::Config::from_file(path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(config
        .get_json("transport/auth/usrpwd/user")
        .ok()
        .and_then(|text| serde_json::from_str::<Option<String>>(&text).ok().flatten())
        .is_some())
}

/// Starts the server, saying where and who may log in.
pub fn start(options: WebOptions, net: NetOptions) -> anyhow::Result<WebServer> {
    let login = if options.access.login_required() {
        let users: Vec<String> = options
            .access
            .roles()
            .into_iter()
            .map(|(user, role)| format!("{user} ({role:?})").to_lowercase())
            .collect();
        format!("log in as {}", users.join(", "))
    } else {
        "no login (the network has no access control)".into()
    };
    let server = WebServer::start(options, move || puma_net::open_session(&net))?;
    eprintln!(
        "puma web: the operator's page on http://{}/ ; {login}",
        server.address()
    );
    Ok(server)
}

/// Stops the server, saying what it did.
pub fn finish(server: Option<WebServer>) -> anyhow::Result<()> {
    if let Some(server) = server {
        eprintln!("puma web: {}", serde_json::to_string(&server.shutdown()?)?);
    }
    Ok(())
}
