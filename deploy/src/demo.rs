//! `hri demo`: the dialogue of Fig. 1 in the simulator, every actor live on one in-process
//! Zenoh session, the simulated person playing a scenario script against the robot.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hri_bus::supervisor::{RestartPolicy, SupervisorHandle};
use hri_bus::{config, Bus};
use hri_protocol::{keys, CameraFrame, CameraId, CollectPhase, Detections, LearnPhase, RobotId, UtteranceSource};
use hri_sim::Outcome;
use serde::Serialize;

use crate::roles::{self, ActorConfigs, Role};
use crate::scoring::{judge, Judged, Score, Truth};
use crate::viz::Viz;

/// Options of `hri demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Scenario: a TOML file, or the name of one under sim/scenarios/ (fig1, correct_existing, forget_undo,
    /// ambiguous, not_on_table).
    #[arg(long, default_value = "fig1")]
    pub scenario: String,
    /// Seeds the world's appearance, the person's pointing noise and the learner.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Where the report (report.json), the annotated frames and the learner's data go.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 300)]
    pub timeout_s: u64,
    /// The person speaks instead of typing: each line is synthesised (espeak-ng, a voice unlike
    /// the robot's Festival one), published as microphone audio on `hri/<robot>/mic/audio` and
    /// recognised by the speech actor's PocketSphinx grammar, with the simulator's novel class
    /// names in it as teachable labels.
    #[arg(long)]
    pub voice: bool,
    /// Log the run to this Rerun recording (.rrd; open it with `rerun FILE`): camera images
    /// with boxes and labels, depth, the arm and the camera frustums in 3D, the pointing ray
    /// and centroids, the dialogue, learning progress. Needs the `viz` cargo feature.
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Stream the same to a Rerun viewer, starting `rerun` when none listens (needs `viz`).
    #[arg(long)]
    pub spawn: bool,
    /// Smallest class probability the detector reports (0.3: the shipped compact model is
    /// unsure of small objects at the Kinect's distance; 0.5 misses the cup of fig1).
    #[cfg(feature = "torch")]
    #[arg(long, default_value_t = roles::SCORE_THRESHOLD)]
    pub score_threshold: f32,
    /// Where the learner's negative-bank scenes are rendered and reused (default: OUT), so
    /// several runs (e.g. `hri bench tables`) share one.
    #[arg(long)]
    pub bank: Option<PathBuf>,
}

/// What `report.json` holds.
#[derive(Debug, Serialize)]
struct Report {
    scenario: String,
    seed: u64,
    /// The person spoke (audio through the recogniser) rather than typed.
    voice: bool,
    passed: bool,
    outcome: Outcome,
    elapsed_s: f64,
    expected_final_object: Option<String>,
    handed_over: Vec<hri_sim::sim_world::HandedOver>,
    transcript: Vec<hri_sim::Entry>,
    frames: Vec<String>,
    /// The last detections against the simulator's objects in view (why not, if they could
    /// not be scored).
    final_frame: Result<FinalFrame, String>,
    /// What the dialogue cost the person (turns, questions, confirmations, time to learn).
    cost: crate::cost::Cost,
}

/// The final frame's labelled boxes judged as `hri eval table` judges them (IoU 0.5 with the
/// simulator's boxes of the objects on the table; the model's classes from the latest model
/// update, those beyond the shipped checkpoint's taught).
#[derive(Debug, Serialize)]
pub struct FinalFrame {
    pub score: Score,
    pub precision: f64,
    pub recall: f64,
    /// Each box's verdict, best score first.
    pub boxes: Vec<Judged>,
}

/// Scores `dets` against what `world` shows the camera of `frame` now: `known` are the
/// classes of the model the detector runs, those not among the shipped checkpoint's are taught.
fn score_final(world: &hri_sim::SimWorld, frame: &CameraFrame, dets: &Detections, known: &[String]) -> Result<FinalFrame, String> {
    let sidecar = crate::home::find(Path::new(crate::home::SHIPPED_SIDECAR), "the shipped checkpoint's sidecar")?;
    let shipped = crate::home::sidecar_classes(&sidecar)?;
    let cam = hri_sim::Camera { intrinsics: frame.intrinsics, pose: frame.pose };
    let rendered = hri_sim::Renderer::default().render(&world.render_world(), &cam);
    let truth: Vec<Truth> = rendered
        .objects
        .iter()
        .map(|o| Truth {
            class: o.class_name.clone(),
            bbox: o.bbox.to_f32(),
            known: known.contains(&o.class_name),
            taught: known.contains(&o.class_name) && !shipped.contains(&o.class_name),
        })
        .collect();
    let (score, boxes, _) = judge(&dets.detections, &truth);
    Ok(FinalFrame { precision: score.precision(), recall: score.recall(), score, boxes })
}


/// The simulated person's voice for `--voice`: espeak-ng's `en-us` (Festival when it is
/// missing), at the recogniser's 16 kHz.
struct PersonVoice(hri_tts::VoiceConfig);

impl Default for PersonVoice {
    fn default() -> Self {
        Self(hri_tts::VoiceConfig { engine: hri_tts::Engine::EspeakNg, espeak_voice: "en-us".into(), fallback: true, ..Default::default() })
    }
}

impl hri_sim_actors::Voice for PersonVoice {
    fn render(&self, text: &str) -> Result<(u32, Vec<i16>), String> {
        let s = hri_tts::synthesize(&self.0, text).map_err(|e| e.to_string())?;
        Ok((s.audio.sample_rate, s.audio.samples))
    }
}

/// Latest Kinect frame and detections, for the annotated PNGs.
#[derive(Default)]
struct Seen {
    /// The latest few Kinect frames, to pair detections with their own frame.
    recent: std::collections::VecDeque<CameraFrame>,
    detections: Option<Detections>,
    last_written_version: Option<u64>,
    /// Class names of the latest model update (background excluded).
    classes: Vec<String>,
}

impl Seen {
    /// The latest detections with the frame they were made from (else the latest frame).
    fn pair(&self) -> Option<(&CameraFrame, &Detections)> {
        let d = self.detections.as_ref()?;
        let f = self.recent.iter().rev().find(|f| f.frame_id == d.frame_id).or(self.recent.back())?;
        Some((f, d))
    }
}

pub async fn demo(robot: RobotId, args: DemoArgs) -> Result<()> {
    let started = Instant::now();
    let viz: Option<Arc<Viz>> = match (&args.rrd, args.spawn) {
        (Some(p), _) => Some(Arc::new(Viz::save(p).with_context(|| format!("--rrd {}", p.display()))?)),
        (None, true) => Some(Arc::new(Viz::spawn().context("--spawn")?)),
        (None, false) => None,
    };
    std::fs::create_dir_all(args.out.join("frames")).with_context(|| format!("creating {}", args.out.display()))?;
    let learner_dir = args.out.join("learner");
    if learner_dir.exists() {
        std::fs::remove_dir_all(&learner_dir).with_context(|| format!("clearing {}", learner_dir.display()))?;
    }

    // Listen on 7447 when free, so `hri topics` / `hri echo` can watch from another terminal.
    let listen = std::net::TcpListener::bind("127.0.0.1:7447").is_ok().then_some(7447);
    let bus = Bus::open(config::loopback_peer(listen, &[])?, robot.clone()).await?;
    // The laptop preset of `hri run --role all` with the scenario's person, plus observers
    // (console lines, annotated frames, the report, Rerun).
    let sim = roles::SimConfig { scenario: args.scenario.clone(), seed: args.seed, person: true, ..Default::default() };
    let voice: Option<Arc<dyn hri_sim_actors::Voice>> = args.voice.then(|| Arc::new(PersonVoice::default()) as Arc<dyn hri_sim_actors::Voice>);
    let roles::SimParts { scenario, world, world_spec, person } = roles::sim_children(&sim, &bus, voice)?;
    let (person_spec, person) = person.context("the demo's scenario has no person")?;
    println!(
        "hri demo: scenario {:?}, seed {}, robot {robot}{}",
        scenario.name,
        args.seed,
        if listen.is_some() { ", watch with `hri topics` / `hri echo 'hri/wam1/**'`" } else { "" }
    );

    let mut cfg = ActorConfigs::default();
    #[cfg(feature = "torch")]
    {
        cfg.detector.score_threshold = args.score_threshold;
        cfg.learner.data_dir = learner_dir.clone();
        cfg.learner.seed = args.seed;
        let bank_seed = if args.bank.is_some() { 0 } else { args.seed };
        cfg.learner.base_dataset = Some(roles::negative_bank_dataset(args.bank.as_deref().unwrap_or(&args.out), bank_seed)?);
    }
    roles::find_shipped_files(&mut cfg)?;
    roles::apply_scenario(&mut cfg, &scenario);
    if args.voice {
        cfg.speech.teachable = hri_sim::catalog::novel_classes().iter().map(|c| c.name.to_owned()).collect();
        cfg.speech.bus_audio = true;
    }
    // World first, then the robot's actors, then the person, so the robot is up when it speaks.
    let mut specs = vec![world_spec];
    specs.extend(roles::children(Role::All, &bus, &roles::Fleet::default(), &cfg));
    specs.push(person_spec);

    // Dialogue time: the simulated person's clock, so every printed line shares one.
    let since = {
        let p = person.clone();
        move || p.elapsed_s()
    };
    let since_det = since.clone();
    let since_speech = since.clone();
    let seen = Arc::new(Mutex::new(Seen::default()));
    let monitor = bus.node("demo-monitor")?;
    let mut subs = Vec::new();
    {
        let (seen, viz, t) = (seen.clone(), viz.clone(), since.clone());
        subs.push(monitor.subscribe_with(&keys::camera_frame(&robot, CameraId::Kinect), move |env| {
            if let Some(v) = &viz {
                v.frame(t(), &env.body);
            }
            seen.lock()
                .map(|mut s| {
                    if s.recent.len() == 8 {
                        s.recent.pop_front();
                    }
                    s.recent.push_back(env.body);
                })
                .is_ok()
        }).await?);
    }
    if let Some(v) = &viz {
        let (v1, t1) = (v.clone(), since.clone());
        subs.push(monitor.subscribe_with(&keys::camera_frame(&robot, CameraId::EyeInHand), move |env| {
            v1.frame(t1(), &env.body);
            true
        }).await?);
        let (v2, t2) = (v.clone(), since.clone());
        subs.push(monitor.subscribe_with(&keys::arm_state(&robot), move |env| {
            v2.arm(t2(), &env.body);
            true
        }).await?);
        let (v3, t3) = (v.clone(), since.clone());
        subs.push(monitor.subscribe_with(&keys::skeleton(&robot), move |env| {
            v3.skeleton(t3(), &env.body);
            true
        }).await?);
    }
    {
        let (seen, dir, viz) = (seen.clone(), args.out.join("frames"), viz.clone());
        subs.push(monitor.subscribe_with(&keys::detections(&robot), move |env| {
            if let Some(v) = &viz {
                v.detections(since_det(), &env.body);
            }
            let Ok(mut s) = seen.lock() else { return false };
            let version = env.body.model_version;
            s.detections = Some(env.body);
            if s.last_written_version != Some(version) {
                if let Some(d) = &s.detections {
                    let seen: Vec<String> = d
                        .detections
                        .iter()
                        .map(|x| match x.centroid {
                            Some(c) => format!("{} {:.2} at ({:.2}, {:.2})", x.label, x.score, c.x, c.y),
                            None => format!("{} {:.2}", x.label, x.score),
                        })
                        .collect();
                    println!("[{:6.1} s] detector: model v{version} sees {}", since_det(), seen.join("; "));
                }
                if let Some((f, d)) = s.pair() {
                    let path = dir.join(format!("model-v{version}.png"));
                    match crate::annotate::write(&path, f, d) {
                        Ok(()) => s.last_written_version = Some(version),
                        Err(e) => tracing::warn!(error = %e, "annotated frame not written"),
                    }
                }
            }
            true
        }).await?);
    }
    {
        let seen = seen.clone();
        subs.push(monitor.subscribe_with(&keys::model_update(&robot), move |env| {
            let names = env.body.classes.iter().filter(|c| c.id != 0).map(|c| c.name.clone()).collect();
            seen.lock().map(|mut s| s.classes = names).is_ok()
        }).await?);
    }
    let t0 = since.clone();
    subs.push(monitor.subscribe_with(&keys::collection_status(&robot), move |env| {
        let c = env.body;
        let what = match &c.phase {
            CollectPhase::Collecting => format!("collecting {}: view {}/{}, {} crops", c.label, c.views, c.of, c.crops),
            CollectPhase::Sent { request_id } => format!("collected {} crops of {} (teach request {request_id})", c.crops, c.label),
            CollectPhase::Failed { reason } => format!("collection of {} failed: {reason}", c.label),
        };
        println!("[{:6.1} s] detector: {what}", t0());
        true
    }).await?);
    let viz_learner = viz.clone();
    subs.push(monitor.subscribe_with(&keys::learner_status(&robot), move |env| {
        let s = env.body;
        if let Some(v) = &viz_learner {
            v.learner(since(), &s);
        }
        let what = match &s.phase {
            LearnPhase::Queued { position } => format!("{} queued at {position}", s.label),
            LearnPhase::Extracting => format!("extracting features of {}", s.label),
            LearnPhase::Training { progress, loss } => {
                if (progress * 10.0).fract() > 0.1 && *progress < 1.0 { return true; }
                format!("training {}: {:.0}% loss {loss:.3}", s.label, progress * 100.0)
            }
            LearnPhase::Done { model_version } => format!("learned {} (model v{model_version})", s.label),
            LearnPhase::Failed { reason } => format!("learning {} failed: {reason}", s.label),
            LearnPhase::Resumed { attempt } => format!("learning {} again after a restart (attempt {attempt})", s.label),
        };
        println!("[{:6.1} s] learner: {what}", since());
        true
    }).await?);

    if args.voice {
        let t = since_speech;
        subs.push(monitor.subscribe_with(&keys::utterance(&robot), move |env| {
            let u = env.body;
            if let UtteranceSource::Speech { confidence, margin, .. } = u.source {
                let text = if u.text.is_empty() { "nothing".to_owned() } else { format!("{:?}", u.text) };
                let margin = margin.map(|m| format!(", margin {m:.1}")).unwrap_or_default();
                println!("[{:6.1} s] speech: heard {text} (confidence {confidence:.2}{margin})", t());
            }
            true
        }).await?);
    }
    let mut live = person.subscribe();
    let viz_lines = viz.clone();
    let printer = tokio::spawn(async move {
        while let Ok(e) = live.recv().await {
            println!("[{:6.1} s] {:?}: {}", e.t_s, e.who, e.text);
            if let Some(v) = &viz_lines {
                v.line(e.t_s, &format!("{:?}", e.who), &e.text);
            }
        }
    });

    let sup = SupervisorHandle::start(specs, RestartPolicy::default(), Some(bus.clone())).await?;
    let outcome = person.wait_done(Duration::from_secs(args.timeout_s)).await;
    let truth = world.truth();
    let expected = scenario.final_receive().map(str::to_owned);
    let got = truth.last_handed_over().map(|h| h.class_name.clone());
    let passed = matches!(outcome, Outcome::Passed { .. }) && (expected.is_none() || expected == got);

    // The table as it is at the end: detections of a frame captured after the dialogue ended
    // (an object handed over is gone), waited for up to 5 s, else the last ones seen.
    let ended_ns = hri_protocol::envelope::now_ns();
    let until = Instant::now() + Duration::from_secs(5);
    let last = loop {
        let pair = seen.lock().ok().and_then(|s| s.pair().map(|(f, d)| (f.clone(), d.clone(), s.classes.clone())));
        if pair.as_ref().is_some_and(|(_, d, _)| d.stamp_ns >= ended_ns) || Instant::now() > until {
            break pair;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let mut final_frame = Err("no frame with detections was seen".to_owned());
    if let Some((f, d, known)) = &last {
        final_frame = score_final(&world, f, d, known);
        let _ = crate::annotate::write(&args.out.join("frames/final.png"), f, d);
        // The same detections as data (boxes, scores, 3D centroids), for scripts.
        if let Ok(json) = serde_json::to_string_pretty(d) {
            let _ = std::fs::write(args.out.join("frames/final.json"), json);
        }
    }
    let mut frames: Vec<String> = std::fs::read_dir(args.out.join("frames"))
        .map(|it| it.filter_map(|e| e.ok().map(|e| e.path().display().to_string())).collect())
        .unwrap_or_default();
    frames.sort();
    let report = Report {
        scenario: scenario.name.clone(),
        seed: args.seed,
        voice: args.voice,
        passed,
        outcome: outcome.clone(),
        elapsed_s: started.elapsed().as_secs_f64(),
        expected_final_object: expected.clone(),
        handed_over: truth.handed_over.clone(),
        cost: crate::cost::cost(&person.transcript()),
        transcript: person.transcript(),
        frames,
        final_frame,
    };
    let report_path = args.out.join("report.json");
    crate::output::write_atomic(&report_path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    sup.shutdown().await;
    drop(subs);
    printer.abort();
    let _ = bus.close().await;
    if let Some(v) = &viz {
        v.finish();
        match &args.rrd {
            Some(p) => println!("rerun recording {} ({} log errors): open it with `rerun {}`", p.display(), v.errors(), p.display()),
            None => println!("streamed to the Rerun viewer ({} log errors)", v.errors()),
        }
    }
    match &report.final_frame {
        Ok(f) => {
            let s = &f.score;
            println!(
                "final frame: {} objects, {} labelled boxes: {} correct, {} wrong label, {} duplicates, {} on nothing, {} on untaught objects",
                s.objects, s.labelled, s.correct, s.mislabelled, s.duplicates, s.on_nothing, s.on_untaught
            );
        }
        Err(why) => println!("final frame not scored: {why}"),
    }
    println!(
        "{} in {:.1} s: {:?}; handed over {:?} (expected {:?}); report {}",
        if passed { "PASSED" } else { "FAILED" },
        started.elapsed().as_secs_f64(),
        outcome,
        got,
        expected,
        report_path.display()
    );
    if !passed {
        bail!("the scenario did not complete");
    }
    Ok(())
}
