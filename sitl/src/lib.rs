//! Mock autopilot: simulates a vehicle (truth), its sensors, and speaks MAVLink
//! like PX4 or ArduPilot. It shares no code with the `mavnav` estimator, so a
//! bug cannot hide in both.
