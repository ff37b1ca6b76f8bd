//! pm-sim: the plant, integrators and scenarios. Not yet implemented (issue 5); this crate is an empty placeholder so the workspace layout exists.
