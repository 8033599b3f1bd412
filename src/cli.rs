//! Command line (pipeline owner). SKELETON.
