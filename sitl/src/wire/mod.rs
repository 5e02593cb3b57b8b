//! MAVLink for the mock autopilot: the framing ([`frame`]: our MAVLink 2
//! frames, system 1, component 1, our own sequence counter, and the checked
//! split of incoming datagrams; corrupt input is counted, never fatal), the
//! message builders both flavours share ([`common`]), and each flavour's own
//! builders together with what that flavour does differently ([`px4`],
//! [`ardupilot`]: each implements [`FlavourBehaviour`]).

pub mod ardupilot;
pub mod behaviour;
pub mod common;
pub mod frame;
pub mod px4;

use crate::flavour::Flavour;
use crate::scenario::Scenario;

pub use behaviour::{EkfView, FlavourBehaviour, Outbox};
pub use frame::{COMPONENT_ID, FrameWriter, Received, RxStats, SYSTEM_ID, parse_datagram};

/// The behaviour of `flavour` flying `sc`: the autopilot's one dispatch on the flavour.
pub fn behaviour_of(flavour: Flavour, sc: &Scenario) -> Box<dyn FlavourBehaviour> {
    match flavour {
        Flavour::Px4 => Box::new(px4::Px4::new(sc)),
        Flavour::ArduPilot => Box::new(ardupilot::ArduPilot::default()),
    }
}
