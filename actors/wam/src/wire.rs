//! Between the bus and the control core: protocol commands as planner motions, and replies
//! with bounded reasons.

use hri_kinematics::motion::{HelixSpec, Motion};
use hri_kinematics::PlanError;
use hri_protocol::validate::fit_text;
use hri_protocol::{ArmCommand, ArmReply};
use nalgebra::Point3;

/// A rejection with its reason fitted to the protocol's text limit.
pub(crate) fn rejected(reason: String) -> ArmReply {
    ArmReply::Rejected { reason: fit_text(&reason) }
}

/// The crate's motion for a protocol command; `None` for `Stop`.
pub fn to_motion(command: &ArmCommand) -> Result<Option<Motion>, PlanError> {
    let finite = |what: &str, p: &Point3<f64>| {
        if p.coords.iter().all(|v| v.is_finite()) {
            Ok(*p)
        } else {
            Err(PlanError::NonFinite { what: what.into() })
        }
    };
    Ok(Some(match command {
        ArmCommand::Home => Motion::Home,
        ArmCommand::PointAt { target, standoff } => Motion::PointAt {
            target: finite("point_at target", target)?,
            standoff: *standoff,
        },
        ArmCommand::CollectHelix { center, radius, pitch, turns, views } => {
            let views = usize::try_from(*views)
                .map_err(|_| PlanError::InvalidArgument { name: "views".into(), reason: "too many".into() })?;
            Motion::CollectHelix(HelixSpec::new(finite("helix center", center)?, *radius, *pitch, *turns, views))
        }
        ArmCommand::Pick { target } => Motion::Pick {
            target: finite("pick target", target)?,
        },
        ArmCommand::HandOver { to } => Motion::HandOver {
            to: finite("hand-over point", to)?,
        },
        ArmCommand::Stop => return Ok(None),
    }))
}

/// The command's name in logs and spans.
pub(crate) fn command_name(c: &ArmCommand) -> &'static str {
    match c {
        ArmCommand::Home => "home",
        ArmCommand::PointAt { .. } => "point_at",
        ArmCommand::CollectHelix { .. } => "collect_helix",
        ArmCommand::Pick { .. } => "pick",
        ArmCommand::HandOver { .. } => "hand_over",
        ArmCommand::Stop => "stop",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_map_onto_motions() {
        let p = Point3::new(0.6, 0.1, 0.05);
        assert_eq!(to_motion(&ArmCommand::Home).ok(), Some(Some(Motion::Home)));
        assert_eq!(to_motion(&ArmCommand::Stop).ok(), Some(None));
        assert_eq!(to_motion(&ArmCommand::Pick { target: p }).ok(), Some(Some(Motion::Pick { target: p })));
        let h = ArmCommand::CollectHelix { center: p, radius: 0.1, pitch: 0.02, turns: 0.5, views: 6 };
        assert_eq!(to_motion(&h).ok(), Some(Some(Motion::CollectHelix(HelixSpec::new(p, 0.1, 0.02, 0.5, 6)))));
        let nan = ArmCommand::HandOver { to: Point3::new(0.0, f64::NAN, 0.0) };
        assert!(matches!(to_motion(&nan), Err(PlanError::NonFinite { .. })));
    }
}
