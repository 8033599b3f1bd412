//! Manifest, plan, simulate, runner (pipeline owner). SKELETON.
