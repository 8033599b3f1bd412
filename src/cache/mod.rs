//! Content-addressed cache (pipeline owner). SKELETON.
