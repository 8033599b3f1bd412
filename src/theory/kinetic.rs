//! SKELETON (theory owner).
