//! (the vdb writer)
