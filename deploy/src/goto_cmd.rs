//! `lps goto ROBOT X Y`: put a mission on `lps/robots/{id}/mission` (JSON) and follow the
//! robot's state (`lps/robots/{id}/state`) until the mission is reached, aborted or refused.
//! A Zenoh client like any other. World frame, metres, radians (docs/DESIGN.md).

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use schemas::codec::{JSON_ENCODING, JsonMessage, decode_json, encode_json};
use schemas::keys;
use schemas::messages::{Mission, MissionCancel, MissionRequest, MissionStatus, RobotState};
use schemas::net::NetOptions;
use zenoh::Session;
use zenoh::bytes::Encoding;

/// How often the robot's state is asked for while following (host time).
const POLL: Duration = Duration::from_millis(250);
/// How long one state query waits.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);

#[derive(Debug, Args)]
pub struct GotoArgs {
    /// The robot's id.
    pub robot: String,
    /// Goal x, metres.
    #[arg(allow_hyphen_values = true, required_unless_present = "cancel")]
    pub x: Option<f64>,
    /// Goal y, metres.
    #[arg(allow_hyphen_values = true, required_unless_present = "cancel")]
    pub y: Option<f64>,
    /// Cancel the robot's mission instead (only mission --id, when given): it stops where it is.
    #[arg(long, conflicts_with_all = ["x", "y", "heading", "via", "speed", "no_wait", "queue"])]
    pub cancel: bool,
    /// Final heading, radians from +X.
    #[arg(long, allow_hyphen_values = true)]
    pub heading: Option<f64>,
    /// A point to pass through on the way, `X,Y` (repeat for several, in order).
    #[arg(long = "via", value_parser = parse_xy, allow_hyphen_values = true)]
    pub via: Vec<[f64; 2]>,
    /// Cruise speed, m/s (capped by the robot's limit).
    #[arg(long)]
    pub speed: Option<f64>,
    /// A name for the mission, echoed in its progress (default: one made up from the process).
    #[arg(long)]
    pub id: Option<String>,
    /// Queue the mission behind the robot's mission under way (and any already queued)
    /// instead of replacing it.
    #[arg(long)]
    pub queue: bool,
    /// Put the mission and return without following it.
    #[arg(long)]
    pub no_wait: bool,
    /// Give up following after this many seconds (host time).
    #[arg(long, default_value_t = 600.0)]
    pub timeout: f64,
    /// Zenoh endpoint to connect to (the embedded system's, or a router's).
    #[arg(long, default_value = schemas::net::DEFAULT_LISTEN)]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 config file instead of --connect.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
}

fn parse_xy(text: &str) -> std::result::Result<[f64; 2], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [x, y] = parts.as_slice() else {
        return Err(format!("`{text}` is not X,Y"));
    };
    let x: f64 = x.parse().map_err(|e| format!("x in `{text}`: {e}"))?;
    let y: f64 = y.parse().map_err(|e| format!("y in `{text}`: {e}"))?;
    if !x.is_finite() || !y.is_finite() {
        return Err(format!("`{text}` is not finite"));
    }
    Ok([x, y])
}

/// Ask the fleet for one robot's state.
pub async fn robot_state(session: &Session, robot: &str) -> Result<Option<RobotState>> {
    let key = keys::robot_state(robot);
    let replies = session
        .get(&key)
        .timeout(QUERY_TIMEOUT)
        .await
        .map_err(|e| anyhow!("query {key}: {e}"))?;
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            let state = decode_json::<RobotState>(&sample.payload().to_bytes())
                .with_context(|| format!("the reply on {key}"))?;
            return Ok(Some(state));
        }
    }
    Ok(None)
}

/// Put `request` (a [`Mission`], or a [`MissionRequest`] such as a cancel) on `robot`'s
/// mission key.
pub async fn put_mission<T: JsonMessage>(
    session: &Session,
    robot: &str,
    request: &T,
) -> Result<()> {
    let key = keys::mission(robot);
    session
        .put(&key, encode_json(request)?)
        .encoding(Encoding::from(JSON_ENCODING))
        .await
        .map_err(|e| anyhow!("put {key}: {e}"))
}

/// `lps goto ROBOT --cancel`: put the cancel, then wait for the robot's mission to say so.
async fn cancel(session: &Session, args: &GotoArgs) -> Result<ExitCode> {
    if robot_state(session, &args.robot).await?.is_none() {
        bail!("no fleet answered for robot {}", args.robot);
    }
    let request = MissionRequest::Cancel(MissionCancel {
        cancel: true,
        id: args.id.clone(),
    });
    put_mission(session, &args.robot, &request).await?;
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        if let Some(s) = robot_state(session, &args.robot).await?
            && s.mission.status == MissionStatus::Cancelled
        {
            eprintln!("{}: mission cancelled; the robot stops", args.robot);
            return Ok(ExitCode::SUCCESS);
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    bail!(
        "robot {}'s mission did not end within 5 s: it had none under way, or not that --id \
         (the fleet's counters count the refused cancel under `missions`)",
        args.robot
    )
}

pub async fn run(args: GotoArgs) -> Result<ExitCode> {
    keys::validate_id(&args.robot).map_err(|e| anyhow!("robot id `{}`: {e}", args.robot))?;
    let mission = if args.cancel {
        None
    } else {
        Some(mission_of(&args)?)
    };
    let mut net = NetOptions::client_of(args.connect.clone());
    net.config_file = args.config.clone();
    let session = net.open().await?;
    let result = match &mission {
        None => cancel(&session, &args).await,
        Some(m) => follow(&session, &args, m).await,
    };
    let _ = session.close().await;
    result
}

/// The mission the arguments ask for, checked.
fn mission_of(args: &GotoArgs) -> Result<Mission> {
    let (Some(x), Some(y)) = (args.x, args.y) else {
        bail!("a goal needs X and Y (or --cancel)");
    };
    if !x.is_finite() || !y.is_finite() {
        bail!("the goal ({x}, {y}) is not finite");
    }
    if let Some(h) = args.heading
        && !h.is_finite()
    {
        bail!("--heading {h} is not finite");
    }
    if let Some(s) = args.speed
        && !(s.is_finite() && s > 0.0)
    {
        bail!("--speed must be a positive speed in m/s, not {s}");
    }
    Ok(Mission {
        goal: [x, y],
        heading_rad: args.heading,
        via: args.via.clone(),
        speed_mps: args.speed,
        // An id of our own, so that the previous mission's end is not taken for this one's.
        id: Some(args.id.clone().unwrap_or_else(|| {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_millis())
                .unwrap_or(0);
            format!("goto-{}-{t}", std::process::id())
        })),
        queue: args.queue,
    })
}

async fn follow(session: &Session, args: &GotoArgs, mission: &Mission) -> Result<ExitCode> {
    // The robot must be known: its state answers before the mission goes out.
    if robot_state(session, &args.robot).await?.is_none() {
        bail!(
            "no fleet answered for robot {} (is `lps up` running at {}?)",
            args.robot,
            args.connect.join(", ")
        );
    }
    put_mission(session, &args.robot, mission).await?;
    println!(
        "{}: mission to ({:.3}, {:.3}) sent",
        args.robot, mission.goal[0], mission.goal[1]
    );
    if args.no_wait {
        return Ok(ExitCode::SUCCESS);
    }
    let started = std::time::Instant::now();
    let mut last_line = String::new();
    loop {
        tokio::time::sleep(POLL).await;
        if started.elapsed().as_secs_f64() > args.timeout {
            bail!("gave up following after {:.0} s", args.timeout);
        }
        let Some(state) = robot_state(session, &args.robot).await? else {
            continue;
        };
        // A refusal leaves the mission under way in the state: the answer says it.
        if let Some(a) = &state.answer
            && a.id == mission.id
            && a.status == MissionStatus::Refused
        {
            println!(
                "{} Refused ({})",
                args.robot,
                a.reason.as_deref().unwrap_or("no reason given")
            );
            return Ok(ExitCode::FAILURE);
        }
        let m = &state.mission;
        // Ignore the previous mission's state until ours shows up.
        if m.id != mission.id {
            continue;
        }
        let pose = state
            .estimate
            .as_ref()
            .map(|e| {
                format!(
                    "({:.3}, {:.3}, {:.1}°)",
                    e.pose.x_m,
                    e.pose.y_m,
                    e.pose.yaw_rad.to_degrees()
                )
            })
            .unwrap_or_else(|| "(no pose)".to_string());
        let line = format!(
            "{} {:?} at {pose} remaining {}{} {:?}{}",
            args.robot,
            m.status,
            m.remaining_m
                .map(|r| format!("{r:.2} m"))
                .unwrap_or_else(|| "-".into()),
            m.eta_s
                .map(|t| format!(", ETA {t:.1} s"))
                .unwrap_or_default(),
            state.mode,
            m.reason
                .as_ref()
                .map(|r| format!(" ({r})"))
                .unwrap_or_default(),
        );
        if line != last_line {
            println!("{line}");
            last_line = line;
        }
        match m.status {
            MissionStatus::Reached => return Ok(ExitCode::SUCCESS),
            MissionStatus::Aborted | MissionStatus::Refused | MissionStatus::Cancelled => {
                return Ok(ExitCode::FAILURE);
            }
            _ => {}
        }
    }
}
