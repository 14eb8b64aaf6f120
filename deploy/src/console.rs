//! `hri run --console`: a person at the keyboard. Typed lines go to the speech actor as typed
//! utterances; `:objects` lists what the fixed camera's detector sees, `:point N` points the
//! person's arm at detection N (a skeleton on the bus, as a Kinect skeleton tracker would send),
//! `:rest` lowers it; the robot's lines are printed as it says them.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Result;
use hri_bus::Bus;
use hri_protocol::{keys, CameraId, Detections, Skeleton, Utterance, UtteranceSource};
use hri_sim::person::Person;

/// Skeleton rate, Hz (a Kinect skeleton tracker's 30 Hz).
const SKELETON_HZ: u64 = 30;

const HELP: &str = "type what you would say (e.g. \"what do you see\", \"this is a multimeter\", \"bring me the cup\");
  :objects      list what the fixed camera sees, numbered
  :point N      point at object N of the last list (keep pointing while you talk)
  :rest         lower the arm
  :help         this text
  :quit         leave (stops this process and its actors; so does Ctrl-C)";

/// One console command.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Say(String),
    Objects,
    Point(usize),
    Rest,
    Help,
    Quit,
    Empty,
    /// Not understood, with the reason to print.
    Bad(String),
}

/// Parses one typed line.
pub fn parse(line: &str) -> Command {
    let t = line.trim();
    if t.is_empty() {
        return Command::Empty;
    }
    let Some(cmd) = t.strip_prefix(':') else { return Command::Say(t.to_lowercase()) };
    let mut parts = cmd.split_whitespace();
    match (parts.next(), parts.next(), parts.next()) {
        (Some("objects" | "o"), None, _) => Command::Objects,
        (Some("point" | "p"), Some(n), None) => match n.parse::<usize>() {
            Ok(i) => Command::Point(i),
            Err(_) => Command::Bad(format!("{n:?} is not an object number; see :objects")),
        },
        (Some("rest" | "r"), None, _) => Command::Rest,
        (Some("help" | "h" | "?"), None, _) => Command::Help,
        (Some("quit" | "q" | "exit"), None, _) => Command::Quit,
        _ => Command::Bad(format!("unknown command {t:?}; :help lists them")),
    }
}

fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// The person's skeleton as the bus message.
fn message(s: &hri_sim::person::Skeleton) -> Skeleton {
    Skeleton { person_id: 1, stamp_ns: now_ns(), head: s.head, hand: s.hand, confidence: 0.95 }
}

/// Runs the console until `:quit` or the end of input.
pub async fn run(bus: &Bus) -> Result<()> {
    let robot = bus.robot().clone();
    let node = bus.node("console")?;
    let utter = node.publisher(&keys::utterance_inject(&robot)).await?;
    let skeletons = node.publisher(&keys::skeleton(&robot)).await?;
    let seen: Arc<Mutex<Option<Detections>>> = Arc::new(Mutex::new(None));
    let latest = seen.clone();
    let _dets = node
        .subscribe_with(&keys::detections(&robot), move |env| {
            if env.body.camera == CameraId::Kinect {
                *latest.lock().unwrap_or_else(|p| p.into_inner()) = Some(env.body);
            }
            true
        })
        .await?;
    let _says = node
        .subscribe_with(&keys::say(&robot), |env| {
            println!("Robot: {}", env.body.text);
            true
        })
        .await?;
    let person = Person::default();
    let pose = Arc::new(Mutex::new(person.rest()));
    let current = pose.clone();
    let skeleton_task = tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(1000 / SKELETON_HZ));
        loop {
            tick.tick().await;
            let s = message(&current.lock().unwrap_or_else(|p| p.into_inner()));
            if let Err(e) = skeletons.publish(&s).await {
                tracing::warn!(error = %e, "skeleton not published");
            }
        }
    });
    // Blocking stdin on its own thread: the runtime's workers stay free.
    let (tx, mut lines) = tokio::sync::mpsc::unbounded_channel::<String>();
    std::thread::spawn(move || {
        let mut line = String::new();
        while std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) {
            if tx.send(std::mem::take(&mut line)).is_err() {
                break;
            }
        }
    });
    println!("hri console on robot {robot}: {HELP}");
    let mut listed: Vec<(String, nalgebra::Point3<f64>)> = Vec::new();
    let mut id = 0u64;
    while let Some(line) = lines.recv().await {
        match parse(&line) {
            Command::Empty => {}
            Command::Help => println!("{HELP}"),
            Command::Quit => break,
            Command::Bad(why) => println!("console: {why}"),
            Command::Say(text) => {
                id += 1;
                if let Err(e) = utter.publish(&Utterance { id, text, source: UtteranceSource::Typed }).await {
                    println!("console: not sent: {e}");
                }
            }
            Command::Objects => {
                let d = seen.lock().unwrap_or_else(|p| p.into_inner()).clone();
                listed = d
                    .map(|d| d.detections.into_iter().filter_map(|x| x.centroid.map(|c| (format!("{} {:.2}", x.label, x.score), c))).collect())
                    .unwrap_or_default();
                if listed.is_empty() {
                    println!("console: the fixed camera's detector has reported nothing with a 3D centroid yet");
                }
                for (i, (what, c)) in listed.iter().enumerate() {
                    println!("  {i}: {what} at ({:.2}, {:.2}, {:.2})", c.x, c.y, c.z);
                }
            }
            Command::Point(i) => match listed.get(i) {
                Some((what, c)) => {
                    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(i as u64);
                    *pose.lock().unwrap_or_else(|p| p.into_inner()) = person.point_at(c, 0.0, &mut rng);
                    println!("console: pointing at {i} ({what}); say what it is, or :rest");
                }
                None => println!("console: no object {i} in the last list ({} objects); run :objects", listed.len()),
            },
            Command::Rest => *pose.lock().unwrap_or_else(|p| p.into_inner()) = person.rest(),
        }
    }
    skeleton_task.abort();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typed_lines_and_commands_parse() {
        assert_eq!(parse("  This is a Multimeter \n"), Command::Say("this is a multimeter".into()));
        assert_eq!(parse(""), Command::Empty);
        assert_eq!(parse(":objects"), Command::Objects);
        assert_eq!(parse(":point 2"), Command::Point(2));
        assert_eq!(parse(":p 0"), Command::Point(0));
        assert_eq!(parse(":rest"), Command::Rest);
        assert_eq!(parse(":quit"), Command::Quit);
        assert!(matches!(parse(":point x"), Command::Bad(_)));
        assert!(matches!(parse(":point 1 2"), Command::Bad(_)));
        assert!(matches!(parse(":fly"), Command::Bad(_)));
    }
}
