//! pm-daemon: the controller PC's real-time loop. Not yet implemented (issue 7); this crate is an empty placeholder so the workspace layout exists.
