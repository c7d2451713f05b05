//! `puma serve` and `puma node`: the network nodes.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::history_cmd::{HistoryArgs, HistoryJournal};
use anyhow::Context;
use puma_control::AnyController;
use puma_experiment::arm::{Arm, IoSelection};
use puma_model::{ArmParams, Model};
use puma_net::{
    open_session, CameraSubscriber, ControlNode, Keys, NetOptions, PlannerNode, RemoteArm, TaskNode,
};
use puma_servo::{LogFiles, ServoConfig, ServoLoop, ServoThread, ThreadOptions};
use puma_sim::SimOptions;
use puma_tasks::{LocalArm, TaskExecutor, VisionSetup};

/// How a node joins the network.
#[derive(clap::Args, Debug, Clone)]
pub struct NetArgs {
    /// The arm's name in the key expressions `puma/<arm>/...`.
    #[arg(long, default_value = "puma560")]
    pub arm: String,
    /// Zenoh endpoint to listen on (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A Zenoh configuration file (JSON5), e.g. config/zenoh-acl.json5 for authentication and
    /// access control.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "SECONDS")]
    pub exit_after: Option<f64>,
}

/// The control node's arm and loop.
#[derive(clap::Args, Debug, Clone)]
pub struct ControlArgs {
    #[arg(long, default_value = "sim", value_parser = crate::parse_io, help = crate::IO_HELP)]
    pub io: IoSelection,
    /// Servo rate (Hz).
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// State publication rate (Hz), 1 to 1000.
    #[arg(long, default_value_t = 100.0)]
    pub state_rate: f64,
    /// Controller at start.
    #[arg(long, default_value = "pd")]
    pub controller: String,
    /// Seed of the simulated arm's power-on state.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Inject a simulator fault (see `puma calibrate --help`), or a fault of the simulated
    /// cameras: `camera-freeze@T`, `camera-drop@T`, `target-occluded@T[:D]` (T, D in seconds
    /// of the arm's clock; D default 1). Repeatable.
    #[arg(long, value_name = "FAULT", value_parser = crate::parse_injection)]
    pub inject: Vec<crate::Injection>,
    /// Write the servo log (every tick) into DIR: run-000001.mcap, ... (compressed,
    /// rotating; `puma log export-csv DIR` makes a CSV of it).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Also write DIR/run.csv (uncompressed, about 1 kB a tick, never rotated).
    #[arg(long, requires = "log_dir")]
    pub csv: bool,
    #[command(flatten)]
    pub log_options: crate::log_cmd::LogOptions,
    /// Stop a trajectory when the commanding node's heartbeat is silent this long (ms).
    #[arg(long, default_value_t = 250.0)]
    pub heartbeat_timeout_ms: f64,
    /// Let the simulated arm follow the wall clock even through host stalls (the arm moves on
    /// uncontrolled while the loop is stalled, and the watchdog guards it, as with real I/O).
    /// By default the simulated plant waits for the loop's ticks.
    #[arg(long)]
    pub wall_clock_plant: bool,
    /// Run the servo loop on this CPU only, every other thread of the process (network, tasks,
    /// log) off it.
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// The tool on the flange: `probe` (a 0.5 kg, 0.10 m rod with a 5 mm tip on an ATI Gamma
    /// wrist force/torque sensor) or a tool file; mounted on the controllers' model and on the
    /// simulated arm, whose sensor is then published on `puma/<arm>/sensors/wrench`.
    #[arg(long, value_name = "NAME|FILE")]
    pub tool: Option<String>,
    /// The world the tool can touch: `table` (default), `pad`, `empty` or a scene file.
    #[arg(long, value_name = "NAME|FILE", default_value = "table")]
    pub scene: String,
    /// The simulated cameras this process runs, comma-separated: `hand` (eye-in-hand) and
    /// `fixed` (eye-to-hand, seeing the tag on the table from power-on), or `none`.
    #[arg(long, default_value = "hand,fixed")]
    pub cameras: String,
    /// How often each camera publishes its image for viewers (Hz; the detections go out at
    /// the frame rate).
    #[arg(long, default_value_t = 5.0)]
    pub image_rate: f64,
}

/// The camera specs `--cameras` names, seeded from `--seed`.
fn camera_specs(args: &ControlArgs) -> anyhow::Result<Vec<puma_vision::CameraSpec>> {
    named_cameras(&args.cameras, args.seed)
}

/// The simulated cameras `names` lists (`hand`, `fixed`, or `none`), seeded from `seed`.
fn named_cameras(names: &str, seed: u64) -> anyhow::Result<Vec<puma_vision::CameraSpec>> {
    let mut specs = Vec::new();
    for name in names.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        match name {
            "none" => return Ok(Vec::new()),
            "hand" => specs.push(puma_vision::CameraSpec::hand(seed)),
            // Its own draw of the hidden truth.
            "fixed" => specs.push(puma_vision::CameraSpec::fixed(seed.wrapping_add(1))),
            other => anyhow::bail!("--cameras {other}: expected hand, fixed or none"),
        }
    }
    Ok(specs)
}

/// The simulated cameras' node, if any camera is asked for.
fn start_cameras(
    session: &puma_net::zenoh::Session,
    keys: &Keys,
    plant: &ArmParams,
    args: &ControlArgs,
    truth: Option<rtrb::Consumer<puma_sim::TruthSample>>,
) -> anyhow::Result<Option<crate::camera_node::CameraNode>> {
    let specs = camera_specs(args)?;
    let Some(truth) = truth.filter(|_| !specs.is_empty()) else {
        return Ok(None);
    };
    let image_every = image_every(args.image_rate, specs[0].rate_hz)?;
    // The plant's own kinematics: the cameras picture the real arm.
    let plant_model = Model::from_params(plant.clone())
        .map_err(|e| anyhow::anyhow!("the plant's kinematics: {e}"))?;
    let node = crate::camera_node::CameraNode::spawn_simulated(
        session,
        keys,
        specs,
        puma_vision::VisualScene::default_table(),
        plant_model,
        crate::camera_node::JointSource::Truth(truth),
        image_every,
        &crate::split_injections(&args.inject).1,
    )?;
    Ok(Some(node))
}

/// `--image-rate`'s frames between images at `rate_hz`.
fn image_every(image_rate: f64, rate_hz: f64) -> anyhow::Result<u64> {
    if !(image_rate.is_finite() && (0.1..=30.0).contains(&image_rate)) {
        anyhow::bail!("--image-rate {image_rate}: must be between 0.1 and 30 Hz");
    }
    Ok((rate_hz / image_rate).round().max(1.0) as u64)
}

fn finish_cameras(cameras: Option<crate::camera_node::CameraNode>) -> anyhow::Result<()> {
    if let Some(node) = cameras {
        let summary = node.shutdown()?;
        eprintln!("puma cameras: {}", serde_json::to_string(&summary)?);
    }
    Ok(())
}

fn stop_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, flag.clone()).context("installing signal handlers")?;
    }
    Ok(flag)
}

fn wait_for_stop(net: &NetArgs) -> anyhow::Result<()> {
    let flag = stop_flag()?;
    let started = Instant::now();
    while !flag.load(Ordering::Relaxed) {
        if net
            .exit_after
            .is_some_and(|s| started.elapsed().as_secs_f64() >= s)
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

fn net_options(net: &NetArgs, default_listen: bool) -> NetOptions {
    let listen = if net.listen.is_empty()
        && net.connect.is_empty()
        && default_listen
        && net.zenoh_config.is_none()
    {
        vec![puma_net::DEFAULT_ENDPOINT.to_string()]
    } else {
        net.listen.clone()
    };
    NetOptions {
        config_file: net.zenoh_config.clone(),
        listen,
        connect: net.connect.clone(),
    }
}

/// The tool `--tool` names (a built-in name or a file), if any.
fn load_tool(name_or_file: Option<&str>) -> anyhow::Result<Option<puma_model::Tool>> {
    name_or_file
        .map(puma_model::Tool::load)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--tool: {e}"))
}

/// `model` with `tool` mounted: what the control node's loop, the planner and the task
/// executor all use, so lines are planned at the tool centre point and `identify-tool` knows
/// the sensor's frame.
fn with_tool(model: &Model, tool: Option<&puma_model::Tool>) -> Model {
    let mut model = model.clone();
    if let Some(tool) = tool {
        model.mount_tool(tool);
    }
    model
}

type TruthTap = Option<rtrb::Consumer<puma_sim::TruthSample>>;

fn start_arm(
    model: &Model,
    plant: &ArmParams,
    args: &ControlArgs,
) -> anyhow::Result<(Arc<LocalArm>, TruthTap)> {
    if !(args.rate.is_finite() && (50.0..=20_000.0).contains(&args.rate)) {
        anyhow::bail!("--rate {}: must be between 50 and 20000 Hz", args.rate);
    }
    if !(args.heartbeat_timeout_ms.is_finite()
        && (20.0..=10_000.0).contains(&args.heartbeat_timeout_ms))
    {
        anyhow::bail!(
            "--heartbeat-timeout-ms {}: must be between 20 and 10000",
            args.heartbeat_timeout_ms
        );
    }
    let controller = AnyController::by_name(&args.controller)
        .map_err(|e| anyhow::anyhow!("--controller: {e}"))?;
    let tool = load_tool(args.tool.as_deref())?;
    let scene = puma_sim::Scene::load(&args.scene).map_err(|e| anyhow::anyhow!("--scene: {e}"))?;
    if let (IoSelection::Mesa { .. } | IoSelection::MesaEmulator { .. }, Some(t)) =
        (&args.io, tool.as_ref().filter(|t| t.sensor.is_some()))
    {
        anyhow::bail!(
            "--tool {}: its wrist force/torque sensor is read by the simulated arm, and --io {:?} \
             has no sensor driver beside the card: use --io sim, or a tool without a sensor",
            t.name,
            args.io
        );
    }
    let model = &with_tool(model, tool.as_ref());
    let loop_io = puma_experiment::setup::loop_io(model)?;
    let cameras = !camera_specs(args)?.is_empty();
    let (arm, truth) = Arm::open_tapped(
        &args.io,
        plant,
        SimOptions {
            seed: args.seed,
            pacing: crate::servo_cmd::plant_pacing(true, args.wall_clock_plant),
            faults: crate::split_injections(&args.inject).0,
            tool,
            scene,
            ..SimOptions::default()
        },
        &loop_io,
        cameras.then_some(crate::camera_node::TRUTH_TAP_CAPACITY),
    )?;
    if cameras && truth.is_none() {
        eprintln!(
            "puma: no simulated cameras in this process: they picture the simulated arm, and \
             --io {:?} is a real one (`puma node camera` pictures the arm from its published \
             state; --cameras none says this)",
            args.io
        );
    }
    let config = ServoConfig {
        rate_hz: args.rate,
        realtime: true,
        heartbeat_timeout_s: Some(args.heartbeat_timeout_ms * 1e-3),
        log: match &args.log_dir {
            Some(dir) => {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
                args.log_options.files(dir, args.csv)?
            }
            None => LogFiles::default(),
        },
        ..ServoConfig::default()
    };
    let servo = ServoLoop::new(arm, model.clone(), &loop_io, controller, config)
        .context("starting the servo loop")?;
    let (thread, handle, status) = ServoThread::spawn(
        servo,
        ThreadOptions {
            realtime_priority: Some(crate::servo_cmd::REALTIME_PRIORITY),
            cpu: args.cpu,
        },
    )
    .context("starting the servo thread")?;
    Ok((Arc::new(LocalArm::new(thread, handle, status)), truth))
}

fn finish_control(control: ControlNode) -> anyhow::Result<()> {
    if let Some(summary) = control.shutdown()? {
        println!(
            "{}",
            serde_json::json!({
                "log": summary.log,
                "timing": summary.timing,
                "final_state": summary.last_status.state.name(),
            })
        );
        crate::log_cmd::warn(&summary.log);
    }
    Ok(())
}

/// The answers to the network's `history` query and the coordinator of the moves that state
/// requirements, from the journal's database if it keeps one.
type HistoryServices = (
    Option<Arc<dyn puma_tasks::HistoryReader>>,
    Option<Arc<puma_net::Coordination>>,
);

fn history_services(journal: Option<&HistoryJournal>) -> anyhow::Result<HistoryServices> {
    Ok(match journal {
        Some(j) => (
            Some(Arc::new(crate::history_cmd::HistoryQueries::open(j)?)),
            Some(Arc::new(crate::history_cmd::coordination(j)?)),
        ),
        None => (None, None),
    })
}

/// Says where the task node keeps its history.
fn report_history(journal: Option<&HistoryJournal>) {
    match journal {
        Some(j) => eprintln!(
            "puma tasks: every finished task recorded in {}",
            j.path().display()
        ),
        None => eprintln!("puma tasks: no history kept (--no-history)"),
    }
}

/// Says how many camera messages the task node refused (each camera's first was printed).
fn report_refused_detections(feed: &CameraSubscriber) {
    if feed.refused() > 0 {
        eprintln!(
            "puma tasks: {} camera messages refused (see the first of each camera above)",
            feed.refused()
        );
    }
}

/// `puma serve`: the control, planning and task nodes of `model` in one process on the
/// simulated arm `plant`.
pub fn serve(
    model: &Model,
    plant: &ArmParams,
    net: &NetArgs,
    control_args: &ControlArgs,
    bridge_args: &crate::bridges::BridgeArgs,
    web_args: &crate::web_cmd::ServeWebArgs,
    history_args: &HistoryArgs,
) -> anyhow::Result<()> {
    let keys = Keys::new(&net.arm)?;
    let options = net_options(net, true);
    // Checked before anything starts: who may use the page, and whether the web server can
    // join this network.
    let web_access = if web_args.no_http {
        None
    } else {
        let access = crate::web_cmd::access_of(net.zenoh_config.as_deref(), &keys)?;
        if access.login_required() && web_args.web_zenoh_config.is_none() {
            anyhow::bail!(
                "--zenoh-config has a user dictionary: the web server needs credentials of its own \
                 (--web-zenoh-config config/zenoh-web.json5), or --no-http"
            );
        }
        Some(access)
    };
    let (arm, truth) = start_arm(model, plant, control_args)?;
    let bare_model = model;
    let model = &with_tool(model, load_tool(control_args.tool.as_deref())?.as_ref());
    let session = open_session(&options)?;
    let cameras = start_cameras(&session, &keys, plant, control_args, truth)?;
    // The task and planning nodes first: once the state is published, they answer.
    let planner = PlannerNode::start(&session, &keys, model.clone())?;
    // The vision tasks hear the cameras on the network, this process's and any other's.
    let camera_feed = CameraSubscriber::start(&session, &keys)?;
    let journal = crate::history_cmd::open_journal(
        history_args,
        &model.params().name,
        crate::history_cmd::plant_of(
            &control_args.io,
            &plant.name,
            control_args.seed,
            &control_args.scene,
            control_args.tool.as_deref(),
            &control_args
                .inject
                .iter()
                .map(|i| format!("{i:?}"))
                .collect::<Vec<_>>(),
        ),
    )?;
    report_history(journal.as_ref());
    let (queries, coordination) = history_services(journal.as_ref())?;
    let executor = TaskExecutor::spawn_with_journal(
        Box::new(arm.clone()),
        model.clone(),
        Some(Box::new(camera_feed.feed())),
        VisionSetup::simulated_default(),
        journal.map(|j| Box::new(j) as Box<dyn puma_tasks::TaskJournal>),
    )?;
    let tasks =
        TaskNode::start_with_history(&session, &keys, executor, false, queries, coordination)?;
    let control = ControlNode::start(&session, &keys, arm.clone(), control_args.state_rate)?;
    eprintln!(
        "puma serve: arm {} listening on {}; state on {} at {} Hz; tasks on {}; Ctrl-C stops",
        keys.arm,
        if options.listen.is_empty() {
            "the configured endpoints".to_string()
        } else {
            options.listen.join(", ")
        },
        keys.state(),
        control_args.state_rate,
        keys.task("*"),
    );
    // The bridges after the nodes: the model they show is the arm's, without the tool.
    let bridges = crate::bridges::Bridges::start(&session, &keys, bare_model, bridge_args)?;
    // The web server last, a client of this process's endpoints with a session of its own.
    let web = match web_access {
        Some(access) => {
            let web_net = NetOptions {
                config_file: web_args.web_zenoh_config.clone(),
                listen: Vec::new(),
                connect: own_endpoints(&options)?,
            };
            let web_options = crate::web_cmd::web_options(
                bare_model,
                &keys,
                web_args.http,
                access,
                control_args.log_dir.clone(),
                &control_args.scene,
            )?;
            Some(crate::web_cmd::start(web_options, web_net)?)
        }
        None => None,
    };
    wait_for_stop(net)?;
    crate::web_cmd::finish(web)?;
    bridges.finish()?;
    drop(tasks);
    drop(planner);
    report_refused_detections(&camera_feed);
    finish_cameras(cameras)?;
    finish_control(control)?;
    puma_net::close_session(session);
    Ok(())
}

/// Where this process listens, for a client of its own to connect to: the listen endpoints
/// given, or the configuration file's.
fn own_endpoints(options: &NetOptions) -> anyhow::Result<Vec<String>> {
    if !options.listen.is_empty() {
        return Ok(options.listen.clone());
    }
    let from_file = options.config_file.as_ref().and_then(|path| {
        let config = puma_net::zenoh::Config::from_file(path).ok()?;
        serde_json::from_str::<Vec<String>>(&config.get_json("listen/endpoints").ok()?).ok()
    });
    match from_file {
        Some(endpoints) if !endpoints.is_empty() => Ok(endpoints),
        _ => anyhow::bail!(
            "the web server cannot tell where this process listens: give --listen, or --no-http"
        ),
    }
}

/// `puma node web`: the operator's page, a client of the nodes `net` reaches.
pub fn web_node(
    model: &Model,
    net: &NetArgs,
    web: &crate::web_cmd::WebNodeArgs,
) -> anyhow::Result<()> {
    let keys = Keys::new(&net.arm)?;
    let access = crate::web_cmd::access_of(web.web_access.as_deref(), &keys)?;
    // A web server with credentials of its own on a network without its users would give
    // every visitor those credentials' rights.
    if !access.login_required() {
        if let Some(config) = &net.zenoh_config {
            if crate::web_cmd::has_credentials(config)? {
                anyhow::bail!(
                    "{} gives the web server credentials, but no --web-access says who may use \
                     the page: every visitor would command with them (give --web-access \
                     config/zenoh-acl.json5, the network's users and access control)",
                    config.display()
                );
            }
        }
    }
    let options = crate::web_cmd::web_options(
        model,
        &keys,
        web.http,
        access,
        web.log_dir.clone(),
        &web.scene,
    )?;
    let server = crate::web_cmd::start(options, net_options(net, false))?;
    wait_for_stop(net)?;
    crate::web_cmd::finish(Some(server))?;
    Ok(())
}

/// `puma node control`.
pub fn control_node(
    model: &Model,
    plant: &ArmParams,
    net: &NetArgs,
    control_args: &ControlArgs,
) -> anyhow::Result<()> {
    let keys = Keys::new(&net.arm)?;
    let (arm, truth) = start_arm(model, plant, control_args)?;
    let session = open_session(&net_options(net, true))?;
    let cameras = start_cameras(&session, &keys, plant, control_args, truth)?;
    let control = ControlNode::start(&session, &keys, arm, control_args.state_rate)?;
    eprintln!(
        "puma node control: arm {} serving {}",
        keys.arm,
        keys.control()
    );
    wait_for_stop(net)?;
    finish_cameras(cameras)?;
    finish_control(control)?;
    puma_net::close_session(session);
    Ok(())
}

/// `puma node planner`.
pub fn planner_node(model: &Model, net: &NetArgs) -> anyhow::Result<()> {
    let keys = Keys::new(&net.arm)?;
    let session = open_session(&net_options(net, false))?;
    let _planner = PlannerNode::start(&session, &keys, model.clone())?;
    eprintln!("puma node planner: serving {}", keys.task("plan"));
    wait_for_stop(net)?;
    puma_net::close_session(session);
    Ok(())
}

/// `puma node task`; `tool` is the control node's `--tool`, for the task layer's model.
pub fn task_node(
    model: &Model,
    net: &NetArgs,
    serve_plan: bool,
    tool: Option<&str>,
    history_args: &HistoryArgs,
) -> anyhow::Result<()> {
    let model = &with_tool(model, load_tool(tool)?.as_ref());
    // The arm is the control node's, elsewhere: the history names the network's arm.
    let journal = crate::history_cmd::open_journal(
        history_args,
        &model.params().name,
        serde_json::json!({"control_node": "remote", "arm": net.arm}),
    )?;
    report_history(journal.as_ref());
    let (queries, coordination) = history_services(journal.as_ref())?;
    let keys = Keys::new(&net.arm)?;
    let session = open_session(&net_options(net, false))?;
    let remote = RemoteArm::connect(&session, &keys, Duration::from_secs(30))?;
    let camera_feed = CameraSubscriber::start(&session, &keys)?;
    let executor = TaskExecutor::spawn_with_journal(
        Box::new(remote),
        model.clone(),
        Some(Box::new(camera_feed.feed())),
        VisionSetup::simulated_default(),
        journal.map(|j| Box::new(j) as Box<dyn puma_tasks::TaskJournal>),
    )?;
    let _tasks =
        TaskNode::start_with_history(&session, &keys, executor, serve_plan, queries, coordination)?;
    eprintln!("puma node task: serving {}", keys.task("*"));
    wait_for_stop(net)?;
    drop(_tasks);
    report_refused_detections(&camera_feed);
    puma_net::close_session(session);
    Ok(())
}

/// `puma node bridge`: the bridges on their own, for the arm whose model is `model`.
pub fn bridge_node(
    model: &Model,
    net: &NetArgs,
    bridge_args: &crate::bridges::BridgeArgs,
) -> anyhow::Result<()> {
    let keys = Keys::new(&net.arm)?;
    if !crate::bridges::Bridges::asked(bridge_args) {
        anyhow::bail!("puma node bridge: no bridge asked for (--ros2, --foxglove)");
    }
    let session = open_session(&net_options(net, false))?;
    let bridges = crate::bridges::Bridges::start(&session, &keys, model, bridge_args)?;
    wait_for_stop(net)?;
    bridges.finish()?;
    puma_net::close_session(session);
    Ok(())
}

/// `puma node camera`'s own options.
#[derive(clap::Args, Debug, Clone)]
pub struct CameraArgs {
    /// The simulated cameras, comma-separated (`hand`, `fixed`), picturing the arm from its
    /// published state; ignored with `--images`.
    #[arg(long, default_value = "hand")]
    pub cameras: String,
    /// Seed of the simulated cameras' hidden truth and noise: the control node's `--seed`
    /// gives the cameras `puma serve` would run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// How often each camera publishes its image for viewers (Hz).
    #[arg(long, default_value_t = 5.0)]
    pub image_rate: f64,
    /// A folder of image files (PNG, 8-bit grey or colour, sorted by name) to detect in
    /// instead of simulated cameras: a lab's own camera's frames.
    #[arg(long, value_name = "DIR")]
    pub images: Option<PathBuf>,
    /// The camera's name on the network with `--images`.
    #[arg(long, default_value = "files")]
    pub name: String,
    /// Frames per second with `--images` (their stamps are frame / rate on the node's clock).
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// The intrinsics of the camera the files come from, `fx,fy,cx,cy` (px, pixel centres at
    /// integers; no distortion): the tags' poses go through them. Default the nominal camera
    /// (60 deg field of view) at the files' size.
    #[arg(long, value_name = "FX,FY,CX,CY", value_parser = parse_intrinsics)]
    pub intrinsics: Option<[f64; 4]>,
    /// The printed tags' black square (m), for their poses, with `--images`.
    #[arg(long, value_name = "M", default_value_t = 0.08)]
    pub tag_size: f64,
    /// Faults of the simulated cameras: `camera-freeze@T`, `camera-drop@T`,
    /// `target-occluded@T[:D]` (arm clock). Repeatable.
    #[arg(long, value_name = "FAULT", value_parser = crate::parse_injection)]
    pub inject: Vec<crate::Injection>,
}

/// `--intrinsics fx,fy,cx,cy`: four finite numbers, the focal lengths positive.
fn parse_intrinsics(text: &str) -> Result<[f64; 4], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{text:?}: {e}; expected fx,fy,cx,cy in px"))?;
    let [fx, fy, cx, cy] = values[..] else {
        return Err(format!("{text:?}: expected four numbers fx,fy,cx,cy"));
    };
    if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0) {
        return Err(format!(
            "{text:?}: the focal lengths must be finite and positive"
        ));
    }
    if !(cx.is_finite() && cy.is_finite()) {
        return Err(format!("{text:?}: the principal point must be finite"));
    }
    Ok([fx, fy, cx, cy])
}

/// `puma node camera`: simulated cameras picturing the arm from its published state (another
/// machine's camera node), or the detector on a folder of image files.
pub fn camera_node(plant: &ArmParams, net: &NetArgs, args: &CameraArgs) -> anyhow::Result<()> {
    use puma_net::zenoh::Wait as _;
    let keys = Keys::new(&net.arm)?;
    let (arm_faults, vision_faults) = crate::split_injections(&args.inject);
    if let Some(f) = arm_faults.first() {
        anyhow::bail!("--inject {f:?}: an arm fault; inject it into the control node");
    }
    let session = open_session(&net_options(net, false))?;
    if let Some(dir) = &args.images {
        let node = crate::camera_node::FileCameraNode::spawn(
            &session,
            &keys,
            &args.name,
            dir,
            args.rate,
            image_every(args.image_rate, args.rate)?,
            args.intrinsics,
            args.tag_size,
        )?;
        eprintln!(
            "puma node camera: {} images from {} at {} Hz on {}",
            node.frames(),
            dir.display(),
            args.rate,
            keys.camera_detections(&args.name)
        );
        wait_for_stop(net)?;
        let summary = node.shutdown()?;
        eprintln!("puma node camera: {}", serde_json::to_string(&summary)?);
        puma_net::close_session(session);
        return Ok(());
    }
    let specs = named_cameras(&args.cameras, args.seed)?;
    anyhow::ensure!(
        !specs.is_empty(),
        "--cameras {}: no camera named",
        args.cameras
    );
    let image_every = image_every(args.image_rate, specs[0].rate_hz)?;
    // The arm's joint angles from its state, as they arrive.
    let (tx, rx) = std::sync::mpsc::channel();
    let state_key = keys.state();
    let tx = std::sync::Mutex::new(tx);
    let _state = session
        .declare_subscriber(&state_key)
        .callback(move |sample| {
            if let Ok(s) =
                serde_json::from_slice::<puma_tasks::wire::ArmState>(&sample.payload().to_bytes())
            {
                if s.t_s.is_finite() && s.q_rad.iter().all(|v| v.is_finite()) {
                    let _ = tx
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .send((s.t_s, s.q_rad));
                }
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {state_key}: {e}"))?;
    let plant_model = Model::from_params(plant.clone())
        .map_err(|e| anyhow::anyhow!("the plant's kinematics: {e}"))?;
    let names: Vec<String> = specs.iter().map(|s| s.name.clone()).collect();
    let node = crate::camera_node::CameraNode::spawn_simulated(
        &session,
        &keys,
        specs,
        puma_vision::VisualScene::default_table(),
        plant_model,
        crate::camera_node::JointSource::States(rx),
        image_every,
        &vision_faults,
    )?;
    eprintln!(
        "puma node camera: {} from the arm's state on {}",
        names.join(", "),
        state_key
    );
    wait_for_stop(net)?;
    finish_cameras(Some(node))?;
    puma_net::close_session(session);
    Ok(())
}
