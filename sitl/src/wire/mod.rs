//! MAVLink for the mock autopilot: the framing ([`frame`]: our MAVLink 2
//! frames, system 1, component 1, our own sequence counter, and the checked
//! split of incoming datagrams; corrupt input is counted, never fatal), the
//! message builders both flavours share ([`common`]) and each flavour's own
//! ([`px4`], [`ardupilot`]).

pub mod ardupilot;
pub mod common;
pub mod frame;
pub mod px4;

pub use frame::{COMPONENT_ID, FrameWriter, Received, RxStats, SYSTEM_ID, parse_datagram};
