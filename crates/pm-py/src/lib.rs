//! pm-py: Python bindings. Not yet implemented (issue 6); this crate is an empty placeholder so the workspace layout exists.
