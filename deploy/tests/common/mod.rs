//! Shared fixtures of the multi-process tests: `hri run` child processes with their role
//! files and logs, an observer session on the bus, and the shared negative-bank dataset.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use hri_bus::Bus;
use hri_protocol::RobotId;

/// The `hri` binary cargo built for these tests.
pub const HRI: &str = env!("CARGO_BIN_EXE_hri");

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// One multi-process test at a time: each starts several processes that run inference, and a
/// 2-core machine cannot run two such tests side by side within their timeouts.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: OnceLock<Mutex<()>> = OnceLock::new();
    LOCK.get_or_init(|| Mutex::new(())).lock().unwrap_or_else(|p| p.into_inner())
}

/// A free loopback port.
pub fn port() -> u16 {
    hri_bus::config::free_tcp_port().expect("free port")
}

/// A Zenoh router config listening on `listen` (e.g. `tcp/127.0.0.1:7447`).
pub fn router_json5(listen: &str) -> String {
    format!(
        r#"{{ mode: "router", listen: {{ endpoints: ["{listen}"] }}, scouting: {{ multicast: {{ enabled: false }} }},
            transport: {{ link: {{ rx: {{ max_message_size: 67108864 }} }} }} }}"#
    )
}

/// A loopback endpoint on a free port, with a router config listening on it and a client config
/// connecting to it written into `dir`: `(endpoint, router.json5, client.json5)`.
pub fn router_and_client(dir: &Path) -> (String, PathBuf, PathBuf) {
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let (rz, cz) = (dir.join("router.json5"), dir.join("client.json5"));
    std::fs::write(&rz, router_json5(&endpoint)).expect("write router.json5");
    std::fs::write(&cz, client_json5(&endpoint)).expect("write client.json5");
    (endpoint, rz, cz)
}

/// A Zenoh client config connecting to `connect`.
pub fn client_json5(connect: &str) -> String {
    format!(
        r#"{{ mode: "client", connect: {{ endpoints: ["{connect}"], timeout_ms: 30000 }}, scouting: {{ multicast: {{ enabled: false }} }},
            transport: {{ link: {{ rx: {{ max_message_size: 67108864 }} }} }} }}"#
    )
}

/// The negative-bank dataset the learner needs (60 base-class scenes, rendered once per
/// `cargo test` run into the target dir and shared by every test).
pub fn negatives() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = repo().join("target/hri-deploy-tests/negatives-seed7");
        if !dir.join("annotations.json").exists() {
            let st = Command::new(HRI)
                .args(["sim", "dataset", "--images", "60", "--seed", "1000010", "--classes", "base", "--out"])
                .arg(&dir)
                .env("OMP_WAIT_POLICY", "PASSIVE")
                .stdout(Stdio::null())
                .status()
                .expect("hri sim dataset");
            assert!(st.success(), "hri sim dataset failed");
        }
        dir
    })
    .clone()
}

/// TOML for the gpu-host role: detector and learner with the shipped weights (their default
/// relative path: the process runs in the test's folder and finds them beside its binary),
/// learner data in `data`, Zenoh config `zenoh`.
pub fn gpu_host_toml(robot: &str, zenoh: &Path, data: &Path, extra: &str) -> String {
    format!(
        r#"robot = "{robot}"
zenoh = "{zenoh}"
[restart]
max_restarts = 5
within_s = 30
backoff_ms = 100
backoff_max_ms = 2000
[actors.detector]
score_threshold = 0.3
threads = 1
[actors.learner]
data_dir = "{data}"
base_dataset = "{neg}"
seed = 7
threads = 1
{extra}
"#,
        zenoh = zenoh.display(),
        data = data.display(),
        neg = negatives().display(),
    )
}

/// TOML for the robot-pc role, with a silent tts and `sim` appended as-is.
pub fn robot_pc_toml(robot: &str, zenoh: &Path, extra: &str) -> String {
    format!(
        r#"robot = "{robot}"
zenoh = "{zenoh}"
[restart]
max_restarts = 10
within_s = 30
backoff_ms = 100
backoff_max_ms = 2000
[actors.tts.sink]
kind = "null"
{extra}
"#,
        zenoh = zenoh.display()
    )
}

/// A running `hri run` process; killed when dropped. Its stdout and stderr go to files.
pub struct Proc {
    pub name: String,
    child: Option<Child>,
    pub stdout: PathBuf,
    pub stderr: PathBuf,
    pub started: Instant,
}

impl Proc {
    /// `hri run --role ROLE --config CONFIG` in folder `dir` (not the repository: shipped files
    /// are found from anywhere), optionally wrapped (e.g. `ip netns exec NS`).
    pub fn spawn(name: &str, dir: &Path, role: &str, config: &Path, wrap: &[&str]) -> Self {
        let stdout = dir.join(format!("{name}.stdout"));
        let stderr = dir.join(format!("{name}.stderr"));
        let mut cmd = match wrap.split_first() {
            Some((first, rest)) => {
                let mut c = Command::new(first);
                c.args(rest).arg(HRI);
                c
            }
            None => Command::new(HRI),
        };
        cmd.args(["run", "--role", role, "--config"])
            .arg(config)
            .current_dir(dir)
            .env("OMP_WAIT_POLICY", "PASSIVE")
            // An error exit prints its cause without a backtrace, so it stays in `tail()`.
            .env("RUST_LIB_BACKTRACE", "0")
            .env("RUST_LOG", "info,zenoh=warn")
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).expect("stdout file"))
            .stderr(std::fs::File::create(&stderr).expect("stderr file"));
        let child = cmd.spawn().unwrap_or_else(|e| panic!("spawning {name}: {e}"));
        Self { name: name.to_owned(), child: Some(child), stdout, stderr, started: Instant::now() }
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// SIGKILL, and reap.
    pub fn kill9(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM, then waits up to `timeout` for the exit (SIGKILL after that).
    pub fn terminate(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let c = self.child.as_mut()?;
        // SAFETY: kill(2) on our own child's pid, which we have not reaped yet.
        unsafe {
            libc::kill(c.id() as i32, libc::SIGTERM);
        }
        let st = self.wait_exit(timeout);
        if st.is_none() {
            self.kill9();
        }
        st
    }

    /// Waits up to `timeout` for the process to exit by itself.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            let c = self.child.as_mut()?;
            if let Ok(Some(st)) = c.try_wait() {
                self.child = None;
                return Some(st);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Whether the process still runs.
    pub fn running(&mut self) -> bool {
        self.child.as_mut().is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    pub fn stdout_text(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    /// The last lines of stdout and stderr, for assertion messages.
    pub fn tail(&self) -> String {
        let t = |p: &Path| {
            let s = std::fs::read_to_string(p).unwrap_or_default();
            let lines: Vec<&str> = s.lines().collect();
            lines[lines.len().saturating_sub(25)..].join("\n")
        };
        format!("--- {} stdout\n{}\n--- {} stderr\n{}", self.name, t(&self.stdout), self.name, t(&self.stderr))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// Opens an observer session (a Zenoh client of `connect`) for `robot`.
pub async fn observer(connect: &str, robot: &str) -> Bus {
    let cfg = zenoh::Config::from_json5(&client_json5(connect)).expect("client config");
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        match Bus::open(cfg.clone(), RobotId::new(robot).expect("robot")).await {
            Ok(b) => return b,
            Err(e) if Instant::now() < deadline => {
                eprintln!("observer not connected yet: {e}");
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            Err(e) => panic!("observer cannot connect to {connect}: {e}"),
        }
    }
}

/// When each arm state reached `node`; keep the subscription alive.
pub async fn arm_state_arrivals(node: &hri_bus::Node) -> (Shared<Instant>, hri_bus::Subscription) {
    let states: Shared<Instant> = shared();
    let s2 = states.clone();
    let sub = node
        .subscribe_with(&hri_protocol::keys::arm_state(node.robot()), move |_| {
            lock(&s2).push(Instant::now());
            true
        })
        .await
        .expect("state sub");
    (states, sub)
}

/// Polls `f` every 50 ms until it returns `Some`, or `timeout` passes.
pub async fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() >= deadline {
            return None;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A list shared between a subscription callback and the test.
pub type Shared<T> = Arc<Mutex<Vec<T>>>;

pub fn shared<T>() -> Shared<T> {
    Arc::new(Mutex::new(Vec::new()))
}

pub fn lock<T>(s: &Shared<T>) -> MutexGuard<'_, Vec<T>> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

/// The latest status of each watched actor, and every `Say` text and model update seen.
#[derive(Default)]
pub struct Watch {
    pub statuses: Mutex<std::collections::BTreeMap<String, hri_protocol::ActorStatus>>,
    pub says: Mutex<Vec<String>>,
    pub detections: Mutex<Vec<(Instant, u64, Vec<String>)>>,
    pub models: Mutex<Vec<(u64, Vec<String>)>>,
    pub learner: Mutex<Vec<hri_protocol::LearnerStatus>>,
    /// Box of the best-scoring Kinect detection of each message that had one.
    pub last_boxes: Mutex<Vec<hri_protocol::BBox>>,
}

fn l<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Watch {
    /// Subscribes `node` to the status keys of `actors`, `tts/say`, detections, model updates
    /// and learner progress; keep the returned subscriptions alive.
    pub async fn start(node: &hri_bus::Node, actors: &[&str]) -> (Arc<Self>, Vec<hri_bus::Subscription>) {
        use hri_protocol::{keys, ActorName};
        let w = Arc::new(Self::default());
        let r = node.robot().clone();
        let mut subs = Vec::new();
        for a in actors {
            let w2 = w.clone();
            let topic = keys::actor_status(&r, &ActorName::new(a).expect("actor"));
            subs.push(
                node.subscribe_with(&topic, move |env| {
                    l(&w2.statuses).insert(env.body.actor.clone(), env.body);
                    true
                })
                .await
                .expect("status sub"),
            );
        }
        let w2 = w.clone();
        subs.push(node.subscribe_with(&keys::say(&r), move |env| {
            l(&w2.says).push(env.body.text);
            true
        }).await.expect("say sub"));
        let w2 = w.clone();
        subs.push(node.subscribe_with(&keys::detections(&r), move |env| {
            let labels = env.body.detections.iter().map(|d| d.label.clone()).collect();
            if let Some(best) = env.body.detections.iter().max_by(|a, b| a.score.total_cmp(&b.score)) {
                let mut b = l(&w2.last_boxes);
                b.push(best.bbox);
                if b.len() > 4 {
                    b.remove(0);
                }
            }
            l(&w2.detections).push((Instant::now(), env.body.model_version, labels));
            true
        }).await.expect("detections sub"));
        let w2 = w.clone();
        subs.push(node.subscribe_with(&keys::model_update(&r), move |env| {
            let names = env.body.classes.iter().map(|c| c.name.clone()).collect();
            l(&w2.models).push((env.body.version, names));
            true
        }).await.expect("model sub"));
        let w2 = w.clone();
        subs.push(node.subscribe_with(&keys::learner_status(&r), move |env| {
            l(&w2.learner).push(env.body);
            true
        }).await.expect("learner sub"));
        (w, subs)
    }

    /// Counters of `actor` on the key ending in `suffix` (e.g. `detector/detections`).
    pub fn counter(&self, actor: &str, suffix: &str) -> Option<hri_protocol::KeyCounters> {
        l(&self.statuses).get(actor)?.counters.iter().find(|c| c.key.ends_with(suffix)).cloned()
    }

    pub fn delivered(&self, actor: &str, suffix: &str) -> u64 {
        self.counter(actor, suffix).map_or(0, |c| c.delivered)
    }

    pub fn said(&self, words: &[&str]) -> bool {
        l(&self.says).iter().any(|s| {
            let s = s.to_lowercase();
            words.iter().all(|w| s.contains(w))
        })
    }

    pub fn says(&self) -> Vec<String> {
        l(&self.says).clone()
    }

    /// The model version the learner reported done for `label`.
    pub fn learned(&self, label: &str) -> Option<u64> {
        l(&self.learner).iter().find_map(|s| match s.phase {
            hri_protocol::LearnPhase::Done { model_version } if s.label == label => Some(model_version),
            _ => None,
        })
    }

    /// First detections at or after model version `v`: when they arrived.
    pub fn detections_from(&self, v: u64) -> Option<Instant> {
        l(&self.detections).iter().find(|d| d.1 >= v).map(|d| d.0)
    }

    pub fn detection_count(&self) -> usize {
        l(&self.detections).len()
    }

    pub fn restarts(&self, actor: &str) -> u32 {
        l(&self.statuses).get(actor).map_or(0, |s| s.restarts)
    }
}

/// The box of the best detection of the latest Kinect detections, if any.
pub fn lock_detections(w: &Watch) -> Option<hri_protocol::BBox> {
    l(&w.last_boxes).last().cloned()
}

pub fn lock_dets(w: &Watch) -> MutexGuard<'_, Vec<(Instant, u64, Vec<String>)>> {
    l(&w.detections)
}

/// Phases the learner reported for `label`.
pub fn learner_phases(w: &Watch, label: &str) -> Vec<hri_protocol::LearnPhase> {
    l(&w.learner).iter().filter(|s| s.label == label).map(|s| s.phase.clone()).collect()
}

pub fn model_count(w: &Watch) -> usize {
    l(&w.models).len()
}

/// Model updates seen after the first `n`.
pub fn models_since(w: &Watch, n: usize) -> Vec<(u64, Vec<String>)> {
    l(&w.models)[n..].to_vec()
}

pub fn status_of(w: &Watch, actor: &str) -> Option<hri_protocol::ActorStatus> {
    l(&w.statuses).get(actor).cloned()
}

pub fn status_names(w: &Watch) -> Vec<String> {
    l(&w.statuses).keys().cloned().collect()
}

pub fn status_map(w: &Watch) -> std::collections::BTreeMap<String, hri_protocol::ActorStatus> {
    l(&w.statuses).clone()
}

/// Network namespaces joined by veth pairs; removed when dropped.
pub struct Netns {
    pub names: Vec<String>,
    /// A veth end left in this process's namespace (`one_beside_root`), removed when dropped.
    root_link: Option<String>,
}

impl Netns {
    fn ip(args: &[&str]) -> Result<(), String> {
        let out = std::process::Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
        }
    }

    /// `a` gets 10.77.0.1/24, `b` 10.77.0.2/24.
    pub fn create() -> Result<Self, String> {
        let id = std::process::id() % 100_000;
        let n = Self { names: vec![format!("hri-a-{id}"), format!("hri-b-{id}")], root_link: None };
        let (a, b) = (n.names[0].as_str(), n.names[1].as_str());
        let (va, vb) = (format!("hva{id}"), format!("hvb{id}"));
        Self::ip(&["netns", "add", a])?;
        Self::ip(&["netns", "add", b])?;
        Self::ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])?;
        Self::ip(&["link", "set", &va, "netns", a])?;
        Self::ip(&["link", "set", &vb, "netns", b])?;
        for (ns, dev, addr) in [(a, &va, "10.77.0.1/24"), (b, &vb, "10.77.0.2/24")] {
            Self::ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
            Self::ip(&["-n", ns, "link", "set", dev, "up"])?;
            Self::ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(n)
    }

    /// One namespace joined to this process's by a veth pair: here 10.78.0.1/24, there
    /// 10.78.0.2/24 (a host beside the test's own processes).
    pub fn one_beside_root() -> Result<Self, String> {
        let id = std::process::id() % 100_000;
        let n = Self { names: vec![format!("hri-c-{id}")], root_link: Some(format!("hvr{id}")) };
        let (ns, vr, vn) = (n.names[0].as_str(), format!("hvr{id}"), format!("hvn{id}"));
        Self::ip(&["netns", "add", ns])?;
        Self::ip(&["link", "add", &vr, "type", "veth", "peer", "name", &vn])?;
        Self::ip(&["link", "set", &vn, "netns", ns])?;
        Self::ip(&["addr", "add", "10.78.0.1/24", "dev", &vr])?;
        Self::ip(&["link", "set", &vr, "up"])?;
        Self::ip(&["-n", ns, "addr", "add", "10.78.0.2/24", "dev", &vn])?;
        Self::ip(&["-n", ns, "link", "set", &vn, "up"])?;
        Self::ip(&["-n", ns, "link", "set", "lo", "up"])?;
        Ok(n)
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        if let Some(l) = &self.root_link {
            let _ = Self::ip(&["link", "del", l]);
        }
        for n in &self.names {
            let _ = Self::ip(&["netns", "del", n]);
        }
    }
}

