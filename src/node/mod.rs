//! (module `node`: see the issue that builds it; filled in by its own change)
