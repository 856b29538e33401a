//! Rust mirror of the `brake_msgs` ROS 2 interface package in this directory.
//!
//! Each struct mirrors its `msg/*.msg` file field for field and in order (CDR serialises
//! fields in declaration order, so the order is part of the wire format). The `.msg` texts
//! are embedded for MCAP schemas. SI units, as documented in the .msg files.

pub mod cdr_string;
pub mod standard;

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    /// At most [`cdr_string::MAX_FRAME_ID_BYTES`] bytes; NUL-terminated on the wire.
    #[serde(deserialize_with = "cdr_string::frame_id")]
    pub frame_id: String,
}

/// `brake_msgs/msg/ForceDemand` (msg/ForceDemand.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ForceDemand {
    pub header: Header,
    /// F_S,set [N].
    pub force: f64,
}

/// `brake_msgs/msg/BrakeState` (msg/BrakeState.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BrakeState {
    pub header: Header,
    /// p [Pa]
    pub pressure: f64,
    /// F_N [N]
    pub normal_force: f64,
    /// F_R [N]
    pub friction_force: f64,
    /// F_S [N]
    pub supporting_force: f64,
    /// M_Br [N m]
    pub brake_torque: f64,
    /// mu [1]
    pub friction_coefficient: f64,
    /// alpha [1]
    pub alpha: f64,
    /// y [m]
    pub spool_position: f64,
    /// x [m]
    pub piston_position: f64,
    /// dx/dt [m/s]
    pub piston_velocity: f64,
    /// omega [rad/s]
    pub angular_velocity: f64,
    /// [K]
    pub disc_temperature: f64,
    /// dy [m]
    pub suspension_travel: f64,
    /// dx [m]
    pub arm_length_change: f64,
}

/// `brake_msgs/msg/ValveCommand` (msg/ValveCommand.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ValveCommand {
    pub header: Header,
    /// y [m]
    pub spool_position: f64,
    /// F_S,set [N]
    pub set_force: f64,
    /// One of the `MODE_*` constants.
    pub mode: u8,
}

impl ValveCommand {
    pub const MODE_HYDROMECHANICAL: u8 = 0;
    pub const MODE_OPEN_LOOP: u8 = 1;
    pub const MODE_SAFE_FALLBACK: u8 = 2;
}

/// `brake_msgs/msg/ControllerState` (msg/ControllerState.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ControllerState {
    /// The step answered.
    pub header: Header,
    /// y after the step [m]
    pub spool_position: f64,
    /// dy/dt after the step [m/s]
    pub spool_velocity: f64,
    /// F_S,set of the command [N]
    pub set_force: f64,
    /// The command's `ValveCommand::MODE_*`.
    pub mode: u8,
    /// Demand applied by the step [N]
    pub demand: f64,
}

/// `brake_msgs/msg/SupportingForce` (msg/SupportingForce.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SupportingForce {
    pub header: Header,
    /// F_S [N], signed.
    pub force: f64,
}

/// `brake_msgs/msg/Friction` (msg/Friction.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Friction {
    pub header: Header,
    /// mu [1]
    pub friction_coefficient: f64,
}

/// `brake_msgs/msg/Suspension` (msg/Suspension.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Suspension {
    pub header: Header,
    /// dy [m]
    pub suspension_travel: f64,
    /// dx [m]
    pub arm_length_change: f64,
}

/// The `.msg` definitions, by ROS type name.
pub const MSG_DEFINITIONS: &[(&str, &str)] = &[
    (
        "brake_msgs/msg/ForceDemand",
        include_str!("../msg/ForceDemand.msg"),
    ),
    (
        "brake_msgs/msg/BrakeState",
        include_str!("../msg/BrakeState.msg"),
    ),
    (
        "brake_msgs/msg/ValveCommand",
        include_str!("../msg/ValveCommand.msg"),
    ),
    (
        "brake_msgs/msg/ControllerState",
        include_str!("../msg/ControllerState.msg"),
    ),
    (
        "brake_msgs/msg/SupportingForce",
        include_str!("../msg/SupportingForce.msg"),
    ),
    (
        "brake_msgs/msg/Friction",
        include_str!("../msg/Friction.msg"),
    ),
    (
        "brake_msgs/msg/Suspension",
        include_str!("../msg/Suspension.msg"),
    ),
];

/// Field names of a .msg text in order, skipping comments and constants.
pub fn msg_field_names(msg: &str) -> Vec<String> {
    msg.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .filter_map(|l| l.split_whitespace().nth(1).map(str::to_string))
        .collect()
}

/// What the node plumbing, the recorder and the bags need to know of a message type: its
/// ROS 2 name and the time it carries. Implemented once per type below, so a new type is
/// added in one place.
pub trait RosMessage: Serialize + serde::de::DeserializeOwned + Send + Sync + 'static {
    /// Interface package, e.g. `brake_msgs`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `SupportingForce`.
    const NAME: &'static str;

    /// The sample's time: `header.stamp`, or `clock` for `rosgraph_msgs/msg/Clock`.
    fn stamp(&self) -> Time;

    /// The full ROS 2 type name, `pkg/msg/Type`.
    fn type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
}

macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal, |$m:ident| $stamp:expr) => {
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            fn stamp(&self) -> Time {
                let $m = self;
                $stamp
            }
        }
    };
}

ros_message!(ForceDemand, "brake_msgs", "ForceDemand", |m| m.header.stamp);
ros_message!(BrakeState, "brake_msgs", "BrakeState", |m| m.header.stamp);
ros_message!(ValveCommand, "brake_msgs", "ValveCommand", |m| m
    .header
    .stamp);
ros_message!(ControllerState, "brake_msgs", "ControllerState", |m| m
    .header
    .stamp);
ros_message!(SupportingForce, "brake_msgs", "SupportingForce", |m| m
    .header
    .stamp);
ros_message!(Friction, "brake_msgs", "Friction", |m| m.header.stamp);
ros_message!(Suspension, "brake_msgs", "Suspension", |m| m.header.stamp);
ros_message!(
    standard::FluidPressure,
    "sensor_msgs",
    "FluidPressure",
    |m| m.header.stamp
);
ros_message!(standard::Clock, "rosgraph_msgs", "Clock", |m| m.clock);
ros_message!(
    standard::DiagnosticArray,
    "diagnostic_msgs",
    "DiagnosticArray",
    |m| m.header.stamp
);

/// Topic names of the topic contract, and which type each carries.
pub mod topics {
    use super::standard::{Clock, DiagnosticArray, FluidPressure};
    use super::*;

    /// A topic name (relative to the unit's namespace, or absolute) and its type's package
    /// and name.
    pub type TopicType = (&'static str, &'static str, &'static str);

    const fn of<M: RosMessage>(topic: &'static str) -> TopicType {
        (topic, M::PACKAGE, M::NAME)
    }

    /// The topics of one brake unit, relative to its namespace.
    pub const UNIT: [TopicType; 8] = [
        of::<BrakeState>("brake_state"),
        of::<SupportingForce>("supporting_force"),
        of::<FluidPressure>("pressure"),
        of::<ValveCommand>("valve_command"),
        of::<ControllerState>("controller_state"),
        of::<ForceDemand>("force_demand"),
        of::<Friction>("friction"),
        of::<Suspension>("suspension"),
    ];

    /// The topics outside the units.
    pub const GLOBAL: [TopicType; 2] =
        [of::<Clock>("/clock"), of::<DiagnosticArray>("/diagnostics")];
}
