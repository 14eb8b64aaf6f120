//! The `hri arm` tools: argument parsing and printed results.

use clap::Parser;
use hri_wam::cli::{render, ArmCommand};
use hri_wam::PlanError;

#[derive(Debug, Parser)]
struct Arm {
    #[command(subcommand)]
    cmd: ArmCommand,
}

fn parse(args: &[&str]) -> ArmCommand {
    let mut v = vec!["arm"];
    v.extend_from_slice(args);
    Arm::try_parse_from(v).unwrap_or_else(|e| panic!("{e}")).cmd
}

#[test]
fn fk_prints_the_home_tool_pose() {
    let out = render(&parse(&["fk", "0", "-1.9", "0", "3.14", "0", "0", "0"])).expect("fk");
    assert!(
        out.contains("tool position (m): -0.20830 0.00000 0.02455"),
        "{out}"
    );
    assert!(out.contains("rpy"));
}

#[test]
fn fk_rejects_bad_joint_vectors() {
    assert!(Arm::try_parse_from(["arm", "fk", "0", "0", "0"]).is_err());
    let e = render(&ArmCommand::Fk {
        q: vec![0.0, 0.0, 0.0, 3.5, 0.0, 0.0, 0.0],
    });
    assert!(matches!(e, Err(PlanError::OutOfLimits { joint: 4, .. })));
    let e = render(&ArmCommand::Fk { q: vec![0.0; 8] });
    assert!(matches!(e, Err(PlanError::WrongDof { got: 8, .. })));
}

#[test]
fn ik_prints_a_solution_that_reaches_the_point() {
    let out = render(&parse(&["ik", "0.5", "-0.1", "0.2"])).expect("ik");
    assert!(out.contains("q (rad):"), "{out}");
    assert!(
        out.contains("reached tool position (m): 0.50000 -0.10000 0.20000"),
        "{out}"
    );
    let out = render(&parse(&["ik", "0.5", "0.0", "0.0", "0", "3.14159", "0"])).expect("ik rpy");
    assert!(
        out.contains("reached tool position (m): 0.50000 0.00000 0.00000"),
        "{out}"
    );
}

#[test]
fn ik_says_why_there_is_no_solution() {
    let e = render(&parse(&["ik", "2.0", "0", "0"])).expect_err("too far");
    assert!(matches!(e, PlanError::Unreachable { .. }));
    assert!(e.to_string().contains("unreachable"));
    assert!(matches!(
        render(&parse(&["ik", "NaN", "0", "0"])),
        Err(PlanError::NonFinite { .. })
    ));
    assert!(Arm::try_parse_from(["arm", "ik", "0.5", "0", "0", "0.1"]).is_err());
}

#[test]
fn helix_prints_every_view() {
    let out = render(&parse(&["helix", "--views", "6"])).expect("helix");
    assert_eq!(
        out.lines().filter(|l| l.starts_with("view ")).count(),
        6,
        "{out}"
    );
    let e = render(&parse(&["helix", "--radius", "2.0"])).expect_err("radius");
    assert!(matches!(e, PlanError::InvalidArgument { .. }));
}
