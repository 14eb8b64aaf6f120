//! Every message type survives encode/decode unchanged; random and truncated bytes fed to
//! every decoder give an error, never a panic, and never allocate past the size limit.

use hri_protocol::any::MessageKind;
use hri_protocol::keys::kind_of_key;
use hri_protocol::codec::{decode, encode, CodecError};
use hri_protocol::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use proptest::prelude::*;

fn finite() -> impl Strategy<Value = f64> {
    -10.0f64..10.0
}

fn point() -> impl Strategy<Value = Point3<f64>> {
    (finite(), finite(), finite()).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

fn pose() -> impl Strategy<Value = Isometry3<f64>> {
    (point(), -3.1f64..3.1, -1.5f64..1.5, -3.1f64..3.1).prop_map(|(p, r, pi, y)| {
        Isometry3::from_parts(Translation3::from(p.coords), UnitQuaternion::from_euler_angles(r, pi, y))
    })
}

fn label() -> impl Strategy<Value = String> {
    "[a-z][a-z0-9'-]{0,10}( [a-z][a-z0-9]{0,8})?"
}

fn text() -> impl Strategy<Value = String> {
    "[ -~]{0,80}"
}

fn unit() -> impl Strategy<Value = f32> {
    0.0f32..=1.0
}

fn bbox() -> impl Strategy<Value = BBox> {
    (0.0f32..400.0, 0.0f32..400.0, 0.0f32..200.0, 0.0f32..200.0).prop_map(|(x, y, w, h)| BBox::from_xywh(x, y, w, h))
}

fn detection() -> impl Strategy<Value = Detection> {
    (bbox(), 0u32..40, label(), unit(), unit(), proptest::option::of(point())).prop_map(
        |(bbox, label_id, label, score, objectness, centroid)| Detection { bbox, label_id, label, score, objectness, centroid },
    )
}

fn camera() -> impl Strategy<Value = CameraId> {
    prop_oneof![Just(CameraId::Kinect), Just(CameraId::EyeInHand)]
}

fn frame() -> impl Strategy<Value = CameraFrame> {
    (camera(), any::<u64>(), 1u32..12, 1u32..12, pose(), any::<bool>(), any::<u64>()).prop_map(
        |(camera, frame_id, w, h, pose, with_depth, seed)| {
            let n = (w * h) as usize;
            let rgb = (0..n * 3).map(|i| (seed as usize).wrapping_add(i * 31) as u8).collect();
            let depth_mm = if with_depth { (0..n).map(|i| (i * 7) as u16).collect() } else { Vec::new() };
            let intrinsics = Intrinsics { width: w, height: h, fx: 525.0, fy: 525.0, cx: w as f64 / 2.0, cy: h as f64 / 2.0 };
            CameraFrame { camera, frame_id, stamp_ns: seed, intrinsics, pose, rgb, depth_mm }
        },
    )
}

fn intent() -> impl Strategy<Value = Intent> {
    prop_oneof![
        label().prop_map(|label| Intent::Bring { label }),
        Just(Intent::WhatDoYouSee),
        label().prop_map(|label| Intent::ThisIs { label }),
        Just(Intent::Wrong),
        Just(Intent::Yes),
        Just(Intent::No),
        Just(Intent::Stop),
        Just(Intent::Help),
        label().prop_map(|label| Intent::Forget { label }),
        Just(Intent::Undo),
        label().prop_map(|label| Intent::Instead { label }),
        label().prop_map(|label| Intent::Name { label }),
        Just(Intent::DontKnow),
        text().prop_map(|text| Intent::NotUnderstood { text }),
    ]
}

fn source() -> impl Strategy<Value = UtteranceSource> {
    prop_oneof![
        (unit(), proptest::option::of(-50.0f32..50.0), proptest::option::of(-20.0f32..80.0))
            .prop_map(|(confidence, margin, snr_db)| UtteranceSource::Speech { confidence, margin, snr_db }),
        Just(UtteranceSource::Typed),
        Just(UtteranceSource::Simulated),
    ]
}

fn pointed() -> impl Strategy<Value = PointedObject> {
    (detection(), 0.0f64..90.0).prop_map(|(detection, angle_deg)| PointedObject { detection, angle_deg })
}

fn arm_command() -> impl Strategy<Value = ArmCommand> {
    prop_oneof![
        Just(ArmCommand::Home),
        (point(), 0.0f64..1.0).prop_map(|(target, standoff)| ArmCommand::PointAt { target, standoff }),
        (point(), 0.05f64..0.5, -0.2f64..0.2, 0.0f64..3.0, 1u32..64)
            .prop_map(|(center, radius, pitch, turns, views)| ArmCommand::CollectHelix { center, radius, pitch, turns, views }),
        point().prop_map(|target| ArmCommand::Pick { target }),
        point().prop_map(|to| ArmCommand::HandOver { to }),
        Just(ArmCommand::Stop),
    ]
}

fn crop() -> impl Strategy<Value = ImageCrop> {
    (1u32..8, 1u32..8, any::<u8>(), any::<u64>(), bbox()).prop_map(|(width, height, v, frame_id, bbox)| ImageCrop {
        width,
        height,
        rgb: vec![v; (width * height * 3) as usize],
        frame_id,
        bbox,
        object: (frame_id % 2 == 0).then_some(BBox::from_xywh(0.0, 0.0, width as f32, height as f32)),
    })
}

fn model_update() -> impl Strategy<Value = ModelUpdate> {
    (1u32..6, 1u32..8, proptest::collection::vec(label(), 6), any::<u64>()).prop_map(|(rows, cols, names, version)| {
        let classes = (0..rows).map(|i| ClassInfo { id: i, name: names[i as usize].clone() }).collect();
        let head = HeadWeights {
            rows,
            cols,
            weight: (0..rows * cols).map(|i| i as f32 * 0.01).collect(),
            bias: vec![0.5; rows as usize],
        };
        ModelUpdate { version, classes, head, trunk: format!("{version:016x}"), epoch: version / 2, signature: vec![1; 32] }
    })
}

fn envelope<M: Message>(body: M) -> Envelope<M> {
    Envelope::new("test-peer", 5, 1_700_000_000_000_000_000, body)
}

fn round_trip<M: Message + PartialEq>(body: M) -> Result<(), TestCaseError> {
    let env = envelope(body);
    prop_assert!(env.validate().is_ok(), "generated message invalid: {:?}", env.validate());
    let bytes = encode(&env).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let back = decode::<M>(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(back, env);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn camera_frame(f in frame()) { round_trip(f)?; }

    #[test]
    fn detections(camera in camera(), frame_id in any::<u64>(), v in any::<u64>(), d in proptest::collection::vec(detection(), 0..8)) {
        round_trip(Detections { camera, frame_id, stamp_ns: frame_id, model_version: v, detections: d })?;
    }

    #[test]
    fn audio(samples in proptest::collection::vec(any::<i16>(), 0..200), eou in any::<bool>()) {
        round_trip(AudioChunk { stream_id: 1, seq: 2, sample_rate: 16_000, samples, end_of_utterance: eou })?;
    }

    #[test]
    fn utterance(id in any::<u64>(), t in text(), s in source()) {
        round_trip(Utterance { id, text: t, source: s })?;
    }

    #[test]
    fn intent_msg(id in any::<u64>(), t in text(), i in intent(), s in source()) {
        round_trip(IntentMsg { utterance_id: id, text: t, intent: i, source: s })?;
    }

    #[test]
    fn say_and_spoken(id in any::<u64>(), t in "[a-z]{1,40}", interrupt in any::<bool>(), d in 0.0f32..60.0, r in text(), which in 0u8..3) {
        round_trip(Say { id, text: t.clone(), interrupt })?;
        let outcome = match which { 0 => SpokenOutcome::Done, 1 => SpokenOutcome::Interrupted, _ => SpokenOutcome::Failed { reason: r } };
        round_trip(Spoken { id, text: t, outcome, duration_s: d })?;
    }

    #[test]
    fn skeleton(head in point(), c in unit(), id in any::<u32>()) {
        let hand = head + nalgebra::Vector3::new(0.3, 0.1, -0.2);
        round_trip(Skeleton { person_id: id, stamp_ns: 1, head, hand, confidence: c })?;
    }

    #[test]
    fn pointing(id in any::<u64>(), a in pointed(), b in pointed(), which in 0u8..4, req in any::<bool>()) {
        round_trip(PointingRequest { id })?;
        let outcome = match which {
            0 => PointingOutcome::Target(a),
            1 => PointingOutcome::Ambiguous { first: a, second: b },
            2 => PointingOutcome::NothingThere,
            _ => PointingOutcome::NoPerson,
        };
        round_trip(PointingTarget { request_id: req.then_some(id), outcome })?;
    }

    #[test]
    fn arm(id in any::<u64>(), c in arm_command(), r in text(), accepted in any::<bool>()) {
        round_trip(ArmRequest { request_id: id, command: c })?;
        round_trip(if accepted { ArmReply::accepted(id) } else { ArmReply::Rejected { reason: r } })?;
    }

    #[test]
    fn arm_state(j in proptest::array::uniform7(-3.0f64..3.0), tool in pose(), cam in pose(), m in proptest::option::of(any::<u64>()), r in text(), which in 0u8..5) {
        let status = match which { 0 => ArmStatus::Idle, 1 => ArmStatus::Moving, 2 => ArmStatus::Holding, 3 => ArmStatus::Stopping, _ => ArmStatus::Fault { reason: r } };
        round_trip(ArmState { stamp_ns: 9, joints: j, velocities: j, tool_pose: tool, camera_pose: cam, motion_id: m, status, overruns: 3 })?;
    }

    #[test]
    fn arm_event(m in any::<u64>(), of in 1u32..50, cam in pose(), r in text(), which in 0u8..7) {
        let kind = match which {
            0 => ArmEventKind::Started,
            1 => ArmEventKind::ViewReached { index: of - 1, of, camera_pose: cam },
            2 => ArmEventKind::Grasped,
            3 => ArmEventKind::Finished,
            4 => ArmEventKind::Preempted,
            5 => ArmEventKind::Released,
            _ => ArmEventKind::Failed { reason: r },
        };
        round_trip(ArmEvent { request_id: m.wrapping_add(7), motion_id: m, kind })?;
    }

    #[test]
    fn teach(id in any::<u64>(), l in label(), c in proptest::option::of(label()), crops in proptest::collection::vec(crop(), 1..5), r in text(), accepted in any::<bool>()) {
        round_trip(TeachRequest { request_id: id, label: l, correction_of: c, scene: crops.iter().find(|c| c.object.is_some()).cloned(), scene_proposals: Vec::new(), crops, words: String::new() })?;
        round_trip(if accepted { TeachReply::Accepted { request_id: id, position: 2 } } else { TeachReply::Rejected { request_id: id, reason: r } })?;
    }

    #[test]
    fn learner_status(id in any::<u64>(), l in label(), p in unit(), loss in 0.0f32..10.0, r in text(), which in 0u8..5) {
        let phase = match which {
            0 => LearnPhase::Queued { position: 1 },
            1 => LearnPhase::Extracting,
            2 => LearnPhase::Training { progress: p, loss },
            3 => LearnPhase::Done { model_version: id },
            _ => LearnPhase::Failed { reason: r },
        };
        round_trip(LearnerStatus { request_id: id, label: l, phase })?;
    }

    #[test]
    fn collection(id in any::<u64>(), l in label(), c in proptest::option::of(label()), p in point(), of in 1u32..40, r in text(), which in 0u8..3) {
        round_trip(CollectRequest { collection_id: id, arm_request_id: id ^ 1, label: l.clone(), correction_of: c, target: p, words: "this is a cup / yes".into() })?;
        let phase = match which { 0 => CollectPhase::Collecting, 1 => CollectPhase::Sent { request_id: id }, _ => CollectPhase::Failed { reason: r } };
        round_trip(CollectionStatus { collection_id: id, label: l, views: of, of, crops: of / 2, phase })?;
    }

    #[test]
    fn model(m in model_update()) { round_trip(m)?; }

    #[test]
    fn interaction_and_status(s in "[A-Za-z]{1,20}", d in text(), k in "[a-z/]{1,30}", n in any::<u64>()) {
        round_trip(InteractionState { state: s, detail: d, since_ns: n })?;
        let counters = vec![KeyCounters { key: k, delivered: n, decode_errors: 1, invalid: 2, oversize: 3 }];
        round_trip(ActorStatus { actor: "wam".into(), counters, restarts: 1, parked: Some("tts sink: permission denied".into()) })?;
    }

    #[test]
    fn class_registry_requests_and_replies(label in "[a-z]{1,12}( [a-z]{1,8})?", v in any::<u64>(), png in proptest::collection::vec(any::<u8>(), 0..64)) {
        for command in [ClassesCommand::List, ClassesCommand::Show { label: label.clone() }, ClassesCommand::Forget { label: label.clone() }, ClassesCommand::Rollback { version: v }] {
            round_trip(ClassesRequest { request_id: v, command })?;
        }
        let lesson = LessonSummary { version: v, request_id: 3, robot: "wam1".into(), stamp_ns: v, correction_of: Some("cup".into()), crops: 12, thumbnails: vec![png.clone(), png], words: "this is a cup".into() };
        round_trip(ClassesReply::Class { label: label.clone(), base: false, lessons: vec![lesson] })?;
        let classes = vec![ClassSummary { label: label.clone(), base: false, lessons: 1 }];
        let versions = vec![VersionSummary { version: v, parent: v.checked_sub(1), change: format!("taught {label} (request 3)") }];
        round_trip(ClassesReply::Registry { version: v, classes, versions })?;
        round_trip(ClassesReply::Changed { version: v, change: format!("forgot {label}") })?;
        round_trip(ClassesReply::Refused { reason: format!("there is no class {label:?} to forget") })?;
    }

    /// Random bytes: every decoder answers with an error or a valid message, never a panic.
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        for kind in MessageKind::ALL {
            let _ = kind.decode_json(&bytes);
        }
    }

    /// Split payloads decode exactly as whole ones, valid or not.
    #[test]
    fn split_decoding_agrees(f in frame(), cut in any::<prop::sample::Index>(), junk in proptest::collection::vec(any::<u8>(), 0..64), flip in any::<prop::sample::Index>()) {
        let mut bytes = encode(&envelope(f)).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let i = flip.index(bytes.len());
        bytes[i] ^= 0x5A;
        bytes.extend_from_slice(&junk);
        let n = cut.index(bytes.len());
        let whole = decode::<CameraFrame>(&bytes);
        let parts = hri_protocol::codec::decode_parts::<CameraFrame>(&[&bytes[..n], &bytes[n..]]);
        prop_assert_eq!(whole.is_ok(), parts.is_ok());
        if let (Ok(a), Ok(b)) = (whole, parts) {
            prop_assert_eq!(a, b);
        }
    }

    /// Every strict prefix of a valid encoding is rejected.
    #[test]
    fn truncation_rejected(f in frame(), cut in any::<prop::sample::Index>()) {
        let bytes = encode(&envelope(f)).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let n = cut.index(bytes.len());
        prop_assert!(decode::<CameraFrame>(&bytes[..n]).is_err());
    }
}

/// Byte strings claiming huge lengths at every position fail on the limit without allocating.
#[test]
fn forged_lengths_fail_within_limit() {
    let env = envelope(Say { id: 1, text: "bring me the multimeter".into(), interrupt: false });
    let bytes = encode(&env).expect("encode");
    for pos in 0..bytes.len() {
        for marker in [0xFBu8, 0xFC, 0xFD] {
            let mut forged = bytes[..pos].to_vec();
            forged.push(marker);
            forged.extend_from_slice(&[0xFF; 16]);
            assert!(decode::<Say>(&forged).is_err());
        }
    }
}

#[test]
fn wrong_type_on_a_key_is_an_error() {
    let bytes = encode(&envelope(Say { id: 1, text: "hello".into(), interrupt: false })).expect("encode");
    assert!(matches!(decode::<ArmRequest>(&bytes), Err(CodecError::Malformed { .. } | CodecError::TrailingBytes { .. } | CodecError::Invalid { .. })));
}

#[test]
fn every_published_key_maps_to_its_type() {
    let r = RobotId::new("r1").expect("robot");
    let a = ActorName::new("wam").expect("actor");
    let cases = [
        (keys::camera_frame(&r, CameraId::Kinect).key().to_owned(), MessageKind::CameraFrame),
        (keys::camera_frame(&r, CameraId::EyeInHand).key().to_owned(), MessageKind::CameraFrame),
        (keys::detections(&r).key().to_owned(), MessageKind::Detections),
        (keys::audio(&r).key().to_owned(), MessageKind::AudioChunk),
        (keys::utterance_inject(&r).key().to_owned(), MessageKind::Utterance),
        (keys::utterance(&r).key().to_owned(), MessageKind::Utterance),
        (keys::intent(&r).key().to_owned(), MessageKind::IntentMsg),
        (keys::say(&r).key().to_owned(), MessageKind::Say),
        (keys::spoken(&r).key().to_owned(), MessageKind::Spoken),
        (keys::skeleton(&r).key().to_owned(), MessageKind::Skeleton),
        (keys::pointing(&r).key().to_owned(), MessageKind::PointingRequest),
        (keys::pointing_target(&r).key().to_owned(), MessageKind::PointingTarget),
        (keys::arm_command(&r).key().to_owned(), MessageKind::ArmRequest),
        (keys::arm_state(&r).key().to_owned(), MessageKind::ArmState),
        (keys::arm_event(&r).key().to_owned(), MessageKind::ArmEvent),
        (keys::collect(&r).key().to_owned(), MessageKind::CollectRequest),
        (keys::collection_status(&r).key().to_owned(), MessageKind::CollectionStatus),
        (keys::teach(&r).key().to_owned(), MessageKind::TeachRequest),
        (keys::learner_status(&r).key().to_owned(), MessageKind::LearnerStatus),
        (keys::model_update(&r).key().to_owned(), MessageKind::ModelUpdate),
        (keys::interaction_state(&r).key().to_owned(), MessageKind::InteractionState),
        (keys::heard_right(&r).key().to_owned(), MessageKind::HeardRight),
        (keys::heard_wrong(&r).key().to_owned(), MessageKind::HeardWrong),
        (keys::actor_status(&r, &a).key().to_owned(), MessageKind::ActorStatus),
    ];
    for (key, kind) in cases {
        assert_eq!(kind_of_key(&key), Some(kind), "{key}");
    }
    assert_eq!(kind_of_key("hri/r1/nobody/nothing"), None);
}

#[test]
fn nan_coordinates_are_refused() {
    let env = envelope(ArmRequest { request_id: 1, command: ArmCommand::PointAt { target: Point3::new(f64::NAN, 0.0, 0.0), standoff: 0.2 } });
    let bytes = encode(&env).expect("encode does not validate");
    assert!(matches!(decode::<ArmRequest>(&bytes), Err(CodecError::Invalid { .. })));
}

#[test]
fn a_crop_object_box_outside_the_crop_is_refused() {
    let crop = |object| ImageCrop { width: 4, height: 4, rgb: vec![1; 48], frame_id: 1, bbox: BBox::from_xywh(0.0, 0.0, 4.0, 4.0), object };
    assert!(crop(Some(BBox::from_xywh(1.0, 1.0, 2.0, 3.0))).validate().is_ok());
    assert!(crop(None).validate().is_ok());
    for bad in [BBox::from_xywh(3.0, 0.0, 4.0, 4.0), BBox::from_xywh(0.0, 0.0, 0.2, 2.0), BBox::from_xywh(f32::NAN, 0.0, 2.0, 2.0)] {
        let err = crop(Some(bad)).validate().expect_err("outside");
        assert!(err.to_string().contains("object"), "{err}");
    }
}

#[test]
fn the_readme_key_table_lists_every_key_of_the_table() {
    let readme = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md")).expect("README");
    for k in keys::KEYS {
        assert!(readme.contains(&format!("`hri/<r>/{}`", k.path())), "README's key table lacks hri/<r>/{}", k.path());
    }
    for topic in [keys::STATUS_TOPIC, keys::ALIVE_TOPIC] {
        assert!(readme.contains(&format!("`hri/<r>/<actor>/{topic}`")), "README's key table lacks {topic}");
    }
}

#[test]
fn box_overlaps_of_known_boxes() {
    let a = BBox::from_xywh(0.0f32, 0.0, 10.0, 10.0);
    let inner = BBox::from_xywh(5.0f32, 5.0, 5.0, 4.0);
    let apart = BBox::from_xywh(20.0f32, 0.0, 5.0, 5.0);
    assert_eq!(a.intersection(&inner), 20.0);
    assert_eq!(inner.share_inside(&a), 1.0);
    assert_eq!(a.share_inside(&inner), 0.2);
    assert!((a.iou(&inner) - 0.2).abs() < 1e-6);
    assert_eq!((a.iou(&apart), a.share_inside(&apart)), (0.0, 0.0));
    let empty = BBox::from_xywh(1.0f32, 1.0, 0.0, 0.0);
    assert_eq!((empty.iou(&empty), empty.share_inside(&a)), (0.0, 0.0));
}
