//! (the exr writer)
