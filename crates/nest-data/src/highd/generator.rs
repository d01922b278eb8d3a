//! A highway traffic generator writing genuine highD-format recordings (in progress).
