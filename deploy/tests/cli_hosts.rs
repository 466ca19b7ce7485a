//! The distributed LPS on one machine, each host a network namespace (`deploy/hosts/lps-hosts`:
//! two floors, a `zenohd` router on each, the roles of paper test 2 as clients of their floor's
//! router, each as its own unprivileged user), and the link faults it must survive:
//!
//! - a camera host's link down for 5 s: its camera offline in the fleet's state within 2 s, the
//!   robot still in vision through the other floor's camera; link up: the same edge process's
//!   observations flow again within 2 s;
//! - the fleet host's link down for 3 s mid-mission: the robot (heard from the robot's floor)
//!   brakes at its last setpoint's deadline and stands; link up: the mission is reached;
//! - the link between the two routers cut and healed: floor B's cameras offline, then back.
//!
//! Needs root and `ip netns` (CI runs as root); `LPS_SKIP_NETNS=1` skips them, saying so. The
//! hosts are global (namespaces), so the tests take turns (`SERIAL`) and each has its own
//! host-name prefix. `zenohd` as `tests/src/zenohd.rs` finds it (`LPS_ZENOHD`, PATH, Cargo's bin).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/hosts/lps-hosts");
/// Router A's address as the script builds it (floor A, where the robot and the operator are).
const ROUTER_A: &str = "tcp/10.77.1.1:7447";
/// Set in the robot-side recorder's environment (the fleet-link test run again in a host).
const RECORD_ENV: &str = "LPS_HOSTS_TEST_RECORD";
/// Paper test 2's control rate (20 Hz) and r1's acceleration limit (`paper-test2.toml`).
const CONTROL_PERIOD_NS: u64 = 50_000_000;
const MAX_ACCEL_MPS2: f64 = 0.5;

/// One set of hosts at a time: they load the machine's cores, and namespaces are global.
static SERIAL: Mutex<()> = Mutex::new(());

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// Whether this test can run here. Not root, or no `ip netns`: fails saying why, unless
/// `LPS_SKIP_NETNS=1`, when it says it skips.
fn can_run(test: &str) -> bool {
    if std::env::var("LPS_SKIP_NETNS").as_deref() == Ok("1") {
        println!("{test}: skipped (LPS_SKIP_NETNS=1)");
        return false;
    }
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let uid = status
        .lines()
        .find_map(|l| l.strip_prefix("Uid:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .unwrap_or("?")
        .to_string();
    assert_eq!(
        uid, "0",
        "{test} needs root: it builds network namespaces and veth links (effective uid {uid}); \
         run it as root, or set LPS_SKIP_NETNS=1 to skip it"
    );
    let ip = Command::new("ip").args(["netns", "list"]).output();
    assert!(
        ip.as_ref().is_ok_and(|o| o.status.success()),
        "{test} needs `ip netns` (iproute2, network namespaces): {ip:?}; \
         set LPS_SKIP_NETNS=1 to skip it"
    );
    true
}

/// The hosts of one test, under its own prefix; taken down when dropped.
struct Hosts {
    prefix: &'static str,
    dir: tempfile::TempDir,
}

fn script(prefix: &str, args: &[&str]) -> Command {
    let mut cmd = Command::new(SCRIPT);
    cmd.args(args)
        .env("LPS_BIN", env!("CARGO_BIN_EXE_lps"))
        .env("LPS_HOSTS_PREFIX", prefix)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null());
    cmd
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

impl Hosts {
    fn up(prefix: &'static str) -> Hosts {
        let dir = tempfile::tempdir().unwrap();
        // A run killed before its `down` may have left this prefix's hosts.
        let _ = script(prefix, &["down"]).output();
        let o = script(prefix, &["up", "--dir", dir.path().to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "lps-hosts up failed:\n{}", text(&o));
        Hosts { prefix, dir }
    }

    fn run(&self, args: &[&str]) -> Output {
        script(self.prefix, args).output().unwrap()
    }

    fn link(&self, host: &str, state: &str) {
        let o = self.run(&["link", host, state]);
        assert!(o.status.success(), "link {host} {state}: {}", text(&o));
    }

    /// The fleet's state as the operator host sees it (`lps status --json` through router A).
    fn state(&self) -> Option<Value> {
        let o = self.run(&["status", "--json", "--timeout", "1"]);
        if !o.status.success() {
            return None;
        }
        serde_json::from_slice(&o.stdout).ok()
    }

    /// The pid `up` recorded for a process (`fleet`, `edge-C1`, ...), and whether it still runs.
    fn pid(&self, name: &str) -> (u32, bool) {
        let path = self.dir.path().join(format!("pids/{name}.pid"));
        let pid: u32 = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .trim()
            .parse()
            .unwrap();
        (pid, std::path::Path::new(&format!("/proc/{pid}")).exists())
    }

    /// The last lines of every log, for a failure's message.
    fn logs(&self) -> String {
        let mut out = String::new();
        if let Ok(entries) = std::fs::read_dir(self.dir.path().join("logs")) {
            for e in entries.flatten() {
                let body = std::fs::read_to_string(e.path()).unwrap_or_default();
                let lines: Vec<&str> = body.lines().collect();
                let tail = lines[lines.len().saturating_sub(8)..].join("\n");
                out += &format!("--- {}\n{tail}\n", e.file_name().to_string_lossy());
            }
        }
        out
    }

    /// Poll the fleet's state every 100 ms until `done` holds (then how long it took), failing
    /// after `within` with the last state and the logs.
    fn until(
        &self,
        what: &str,
        within: Duration,
        mut done: impl FnMut(&Value) -> bool,
    ) -> Duration {
        let t0 = Instant::now();
        let mut last = None;
        loop {
            if let Some(v) = self.state() {
                if done(&v) {
                    return t0.elapsed();
                }
                last = Some(v);
            }
            assert!(
                t0.elapsed() < within,
                "{what}: not within {within:?}; last state: {}\n{}",
                last.map_or("none".to_string(), |v| v.to_string()),
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        let o = self.run(&["down"]);
        if !o.status.success() {
            eprintln!("lps-hosts down: {}", text(&o));
        }
    }
}

fn camera<'a>(state: &'a Value, name: &str) -> &'a Value {
    state["cameras"]
        .as_array()
        .and_then(|cs| cs.iter().find(|c| c["camera"] == name))
        .unwrap_or(&Value::Null)
}

fn online(state: &Value, name: &str) -> bool {
    camera(state, name)["online"] == true
}

fn r1(state: &Value) -> &Value {
    &state["robots"][0]
}

fn sees(state: &Value, cam: &str) -> bool {
    r1(state)["cameras"]
        .as_array()
        .is_some_and(|cs| cs.iter().any(|c| c == cam))
}

/// Every camera of paper test 2 online and r1 in vision: the hosts are working.
fn all_up(state: &Value) -> bool {
    ["C1", "C2", "C3", "C4"].iter().all(|c| online(state, c)) && r1(state)["mode"] == "vision"
}

#[test]
fn a_camera_host_cut_for_5_s_goes_offline_and_its_observations_flow_again_without_a_restart() {
    if !can_run("camera host cut") {
        return;
    }
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let t_start = Instant::now();
    let hosts = Hosts::up("lpsc");
    // C1 is floor A's camera (lps-cam-a), C2–C4 floor B's. At r1's start, (0, 0), C2 sees it
    // only now and then (at the edge of its view): without C1 it falls to odometry. At
    // (1.4, -0.8) C1 and C2 both see it: it goes there first, and that is checked.
    let ready = hosts.until("the hosts working", Duration::from_secs(60), all_up);
    let o = hosts.run(&[
        "exec",
        "op",
        "lps",
        "goto",
        "r1",
        "1.4",
        "-0.8",
        "--speed",
        "0.5",
        "--timeout",
        "30",
    ]);
    assert!(
        o.status.success(),
        "r1 not sent where C1 and C2 see it: {}",
        text(&o)
    );
    hosts.until("r1 seen by C1 and C2", Duration::from_secs(5), |v| {
        all_up(v) && sees(v, "C1") && sees(v, "C2")
    });
    println!(
        "hosts working after {:.1} s; r1 seen by C1 and C2 after {:.1} s",
        ready.as_secs_f64(),
        t_start.elapsed().as_secs_f64()
    );
    let (edge_pid, _) = hosts.pid("edge-C1");
    let before = camera(&hosts.state().unwrap(), "C1")["last_stamp_ns"]
        .as_u64()
        .unwrap();

    hosts.link("cam-a", "down");
    let cut = Instant::now();
    let offline = hosts.until("C1 offline", Duration::from_secs(2), |v| !online(v, "C1"));
    // While the link is down (5 s): the fleet answers the operator, and the robot stays in
    // vision through C2, on the other floor.
    let mut checks = 0;
    let mut slowest = Duration::ZERO;
    while cut.elapsed() < Duration::from_secs(5) {
        let asked = Instant::now();
        let v = hosts.state().unwrap_or_else(|| {
            panic!(
                "the fleet did not answer the operator {:.1} s into C1's cut (asked for {:.1} s)\n{}",
                asked.duration_since(cut).as_secs_f64(),
                asked.elapsed().as_secs_f64(),
                hosts.logs()
            )
        });
        slowest = slowest.max(asked.elapsed());
        assert!(!online(&v, "C1"), "C1 online with its link down: {v}");
        assert_eq!(
            r1(&v)["mode"],
            "vision",
            "r1 left vision with C1 cut off: {}",
            r1(&v)
        );
        assert!(sees(&v, "C2"), "r1 not seen by C2: {}", r1(&v));
        checks += 1;
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        checks >= 5,
        "only {checks} states heard while C1 was cut off"
    );

    hosts.link("cam-a", "up");
    // Online again with stamps past the cut, and advancing from one state to the next.
    let mut last = before;
    let back = hosts.until(
        "C1's observations flowing again",
        Duration::from_secs(2),
        |v| {
            let stamp = camera(v, "C1")["last_stamp_ns"].as_u64().unwrap_or(0);
            let advancing = online(v, "C1") && last > before && stamp > last;
            last = last.max(stamp);
            advancing
        },
    );
    // And they carry the robot again: C1 takes part in r1's fix.
    let sees_again = hosts.until("r1 seen by C1 again", Duration::from_secs(2), |v| {
        sees(v, "C1") && sees(v, "C2")
    });
    let (pid_after, alive) = hosts.pid("edge-C1");
    assert!(
        pid_after == edge_pid && alive,
        "C1's edge is not the process it was"
    );
    println!(
        "cam-a cut: C1 offline {:.2} s after the cut, r1 in vision through C2 ({checks} states, the slowest \
         answer {:.2} s); \
         C1's observations flowing {:.2} s after the heal, r1 seen by C1 {:.2} s after that (same \
         edge, pid {edge_pid}); test {:.0} s",
        offline.as_secs_f64(),
        slowest.as_secs_f64(),
        back.as_secs_f64(),
        sees_again.as_secs_f64(),
        t_start.elapsed().as_secs_f64()
    );
}

/// r1's true state as its simulated drive puts it, heard on the robot's floor.
#[derive(Debug, Clone, Copy)]
struct Truth {
    recv_ns: u64,
    stamp_ns: u64,
    x: f64,
    vl: f64,
    vr: f64,
}

impl Truth {
    fn speed(&self) -> f64 {
        (self.vl + self.vr) / 2.0
    }
    fn still(&self) -> bool {
        self.vl.abs() < 1e-3 && self.vr.abs() < 1e-3
    }
}

/// A setpoint for r1 as the fleet put it, heard on the robot's floor.
#[derive(Debug, Clone, Copy)]
struct Sp {
    recv_ns: u64,
    stamp_ns: u64,
    valid_until_ns: u64,
}

#[derive(Default)]
struct Heard {
    truth: Vec<Truth>,
    setpoints: Vec<Sp>,
}

/// The recorder, run in the operator host (floor A) as this same test binary: r1's truth and
/// setpoints through router A, one line each with the time they arrived, until killed.
fn record(endpoint: &str) {
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let conf = concat!(env!("CARGO_MANIFEST_DIR"), "/zenoh/client-operator.json5");
        let mut c = zenoh::Config::from_file(conf).unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
            .unwrap();
        let session = zenoh::open(c).await.unwrap();
        let _truth = session
            .declare_subscriber(schemas::keys::sim_truth("r1"))
            .callback(|s| {
                if let Ok(t) =
                    schemas::decode::<schemas::messages::SimTruth>(&s.payload().to_bytes())
                {
                    println!(
                        "truth {} {} {} {} {}",
                        now_ns(),
                        t.stamp_ns,
                        t.pose.x_m,
                        t.v_left_mps,
                        t.v_right_mps
                    );
                }
            })
            .await
            .unwrap();
        let _setpoints = session
            .declare_subscriber(schemas::keys::setpoint("r1"))
            .callback(|s| {
                if let Ok(p) =
                    schemas::decode::<schemas::messages::Setpoint>(&s.payload().to_bytes())
                {
                    println!("setpoint {} {} {}", now_ns(), p.stamp_ns, p.valid_until_ns);
                }
            })
            .await
            .unwrap();
        println!("recording");
        std::future::pending::<()>().await;
    });
}

/// What was heard, even after a failed assertion poisoned the lock.
fn lock(heard: &Mutex<Heard>) -> std::sync::MutexGuard<'_, Heard> {
    heard.lock().unwrap_or_else(|e| e.into_inner())
}

/// The recorder started in the operator host; its lines parsed into `Heard` as they come.
struct Recorder {
    child: Child,
    heard: Arc<Mutex<Heard>>,
}

impl Recorder {
    fn start(hosts: &Hosts) -> Recorder {
        let exe = std::env::current_exe().unwrap();
        // Root in the host: the recorder is the test's instrument, not a role, and this test
        // binary may sit where the unprivileged users cannot read.
        let mut child = script(
            hosts.prefix,
            &[
                "exec",
                "--as",
                "root",
                "op",
                exe.to_str().unwrap(),
                "--exact",
                "the_fleet_host_cut_mid_mission_stops_the_robot_at_its_setpoint_deadline_and_the_mission_goes_on",
                "--nocapture",
            ],
        )
        .env(RECORD_ENV, ROUTER_A)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
        let heard = Arc::new(Mutex::new(Heard::default()));
        let sink = heard.clone();
        let out = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let f: Vec<&str> = line.split(' ').collect();
                let n = |i: usize| f[i].parse::<u64>().unwrap();
                let x = |i: usize| f[i].parse::<f64>().unwrap();
                match f[0] {
                    "truth" if f.len() == 6 => lock(&sink).truth.push(Truth {
                        recv_ns: n(1),
                        stamp_ns: n(2),
                        x: x(3),
                        vl: x(4),
                        vr: x(5),
                    }),
                    "setpoint" if f.len() == 4 => lock(&sink).setpoints.push(Sp {
                        recv_ns: n(1),
                        stamp_ns: n(2),
                        valid_until_ns: n(3),
                    }),
                    _ => {}
                }
            }
        });
        Recorder { child, heard }
    }

    /// Wait up to `within` for `done` on what was heard.
    fn until(&self, what: &str, within: Duration, done: impl Fn(&Heard) -> bool) {
        let t0 = Instant::now();
        while !done(&lock(&self.heard)) {
            if t0.elapsed() >= within {
                let h = lock(&self.heard);
                panic!(
                    "{what}: not within {within:?} ({} truths, {} setpoints heard; the last: {:?}, \
                     {:?}; now {})",
                    h.truth.len(),
                    h.setpoints.len(),
                    h.truth.last(),
                    h.setpoints.last(),
                    now_ns()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_fleet_host_cut_mid_mission_stops_the_robot_at_its_setpoint_deadline_and_the_mission_goes_on()
{
    if let Ok(endpoint) = std::env::var(RECORD_ENV) {
        // This binary run again inside the operator host, as the recorder.
        record(&endpoint);
        return;
    }
    if !can_run("fleet host cut") {
        return;
    }
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let t_start = Instant::now();
    let hosts = Hosts::up("lpsf");
    hosts.until("r1 localized", Duration::from_secs(60), all_up);
    let rec = Recorder::start(&hosts);
    rec.until(
        "r1's truth heard on floor A",
        Duration::from_secs(10),
        |h| h.truth.len() > 10,
    );

    // A mission along +x from the operator host, followed by `lps goto` until it ends.
    let mission = "hosts-fleet-cut";
    let goto = script(
        hosts.prefix,
        &[
            "exec",
            "op",
            "lps",
            "goto",
            "r1",
            "1.5",
            "0.0",
            "--speed",
            "0.3",
            "--id",
            mission,
            "--timeout",
            "90",
        ],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    rec.until("r1 cruising at 0.3 m/s", Duration::from_secs(15), |h| {
        h.truth.last().is_some_and(|t| t.speed() > 0.28)
    });

    hosts.link("fleet", "down");
    let cut_ns = now_ns();
    // The fault lasts 3 s. What the robot did meanwhile is judged afterwards from its own stamps:
    // router A may hold the robot's messages while its queue to the cut-off fleet is full, and
    // hands them on, in order, once the fleet is back.
    std::thread::sleep(Duration::from_secs(3));
    hosts.link("fleet", "up");
    let heal_ns = now_ns();

    let out = goto.wait_with_output().unwrap();
    let said = text(&out);
    assert!(
        out.status.success() && said.contains("r1 Reached at"),
        "the mission did not go on to its goal after the fleet's link came back:\n{said}\n{}",
        hosts.logs()
    );
    let reached_s = (now_ns() - heal_ns) as f64 / 1e9;
    rec.until(
        "r1's truth from after the heal",
        Duration::from_secs(5),
        |h| h.truth.last().is_some_and(|t| t.stamp_ns > heal_ns),
    );

    let heard = lock(&rec.heard);
    // The last setpoint that reached floor A before the heal, and its deadline.
    let last = *heard
        .setpoints
        .iter()
        .rfind(|s| s.recv_ns < heal_ns)
        .expect("no setpoint heard before the heal");
    assert!(
        last.recv_ns < cut_ns + 200_000_000,
        "setpoints still came {} ms after the fleet's link went down",
        (last.recv_ns - cut_ns) / 1_000_000
    );
    let deadline_ns = last.valid_until_ns - last.stamp_ns;
    assert!(
        deadline_ns <= 3 * CONTROL_PERIOD_NS,
        "the setpoint's deadline is {deadline_ns} ns ahead, more than three control periods"
    );
    // The first setpoint made after the heal (those the fleet's link still held from before the
    // cut come late and stale: the robot refuses them).
    let resumed = heard
        .setpoints
        .iter()
        .find(|s| s.recv_ns > heal_ns && s.stamp_ns > heal_ns)
        .expect("no setpoint after the heal");
    // The robot's own account, by its drive's clock (both on this machine's clock).
    let at = |stamp: u64| {
        *heard
            .truth
            .iter()
            .rfind(|t| t.stamp_ns <= stamp)
            .expect("no truth before the stamp")
    };
    // The truth is sent droppable: while router A holds the robot's messages some are lost, so
    // each claim below rests on the samples there are, and needs enough of them.
    let deadline = last.valid_until_ns;
    let at_deadline = at(deadline);
    assert!(
        deadline - at_deadline.stamp_ns < 50_000_000 && at_deadline.speed() > 0.25,
        "r1 was not seen cruising up to its last setpoint's deadline: {at_deadline:?}"
    );
    // Braking from the deadline (two drive steps' grace) at its acceleration limit: never faster
    // than that ramp allows.
    let v0 = at_deadline.speed();
    let ramp_end = deadline + (v0 / MAX_ACCEL_MPS2 * 1e9) as u64;
    let braking: Vec<Truth> = heard
        .truth
        .iter()
        .filter(|t| t.stamp_ns > deadline + 10_000_000 && t.stamp_ns < ramp_end)
        .copied()
        .collect();
    assert!(
        braking.len() >= 10,
        "only {} truths heard while r1 should brake",
        braking.len()
    );
    let late = braking.iter().find(|t| {
        let ramp = v0 - MAX_ACCEL_MPS2 * (t.stamp_ns - deadline - 10_000_000) as f64 / 1e9;
        t.speed() > ramp.max(0.0) + 0.01
    });
    assert!(
        late.is_none(),
        "r1 did not brake from its deadline ({deadline}, {v0:.3} m/s): {late:?}"
    );
    // Standing from the ramp's end (50 ms' grace) until the fleet's setpoints came back: every
    // truth heard then shows it still, and where it is when they come back is where the ramp
    // ended (so it did not move in between, heard or not).
    let standing: Vec<Truth> = heard
        .truth
        .iter()
        .filter(|t| t.stamp_ns > ramp_end + 50_000_000 && t.stamp_ns < resumed.stamp_ns)
        .copied()
        .collect();
    let moved = standing.iter().find(|t| !t.still());
    assert!(moved.is_none(), "r1 moved without setpoints: {moved:?}");
    let end = *braking.last().unwrap();
    let stood_x = end.x + end.speed().max(0.0).powi(2) / (2.0 * MAX_ACCEL_MPS2);
    let back = *heard
        .truth
        .iter()
        .find(|t| t.stamp_ns >= resumed.stamp_ns)
        .expect("no truth after the setpoints came back");
    assert!(
        back.stamp_ns - resumed.stamp_ns < 100_000_000
            && back.speed() < 0.05
            && (back.x - stood_x).abs() < 0.01,
        "r1 was not standing where it braked to ({stood_x:.3} m) when the setpoints came back: \
         {back:?}"
    );
    let stood = heard
        .truth
        .iter()
        .find(|t| t.stamp_ns > deadline && t.still())
        .map_or("not heard".to_string(), |t| {
            format!("{:.0} ms", (t.stamp_ns - deadline) as f64 / 1e6)
        });
    let at_cut = *heard.truth.iter().rfind(|t| t.stamp_ns <= cut_ns).unwrap();
    let held_ns = heard
        .truth
        .iter()
        .map(|t| t.recv_ns.saturating_sub(t.stamp_ns))
        .max()
        .unwrap_or(0);
    println!(
        "fleet cut: last setpoint {:.0} ms before the cut, deadline {:.0} ms after its stamp \
         ({:.0} ms after the cut); r1 braked from {v0:.2} m/s at the deadline, standing heard \
         {stood} after it, {:.0} mm rolled from the cut; {} truths heard while it stood (held up \
         to {:.2} s on the way); setpoints back {:.2} s after the heal, mission reached {:.1} s \
         after it; test {:.0} s",
        (cut_ns as f64 - last.recv_ns as f64) / 1e6,
        deadline_ns as f64 / 1e6,
        (deadline as f64 - cut_ns as f64) / 1e6,
        (stood_x - at_cut.x) * 1e3,
        standing.len(),
        held_ns as f64 / 1e9,
        (resumed.recv_ns - heal_ns) as f64 / 1e9,
        reached_s,
        t_start.elapsed().as_secs_f64()
    );
}

#[test]
fn the_routers_link_cut_and_healed_takes_floor_b_s_cameras_offline_and_back() {
    if !can_run("routers' link cut") {
        return;
    }
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let t_start = Instant::now();
    let hosts = Hosts::up("lpsr");
    hosts.until("the hosts working", Duration::from_secs(60), all_up);
    let floor_b = ["C2", "C3", "C4"];

    hosts.link("routers", "down");
    let cut = Instant::now();
    let offline = hosts.until("floor B's cameras offline", Duration::from_secs(2), |v| {
        floor_b.iter().all(|c| !online(v, c)) && online(v, "C1")
    });
    // Cut past the routers' lease (3 s): the routers drop their session and must make anew.
    std::thread::sleep(Duration::from_secs(4).saturating_sub(cut.elapsed()));
    hosts.link("routers", "up");
    let back = hosts.until(
        "floor B's cameras back online",
        Duration::from_secs(10),
        |v| floor_b.iter().all(|c| online(v, c)),
    );
    println!(
        "routers cut: floor B's cameras offline {:.2} s after the cut, online {:.2} s after the \
         heal; test {:.0} s",
        offline.as_secs_f64(),
        back.as_secs_f64(),
        t_start.elapsed().as_secs_f64()
    );
}
