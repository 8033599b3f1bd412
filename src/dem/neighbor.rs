//! Neighbour search: cell list + Verlet list with a skin, O(N). SKELETON.
