//! (module `control`: see the issue that builds it; filled in by its own change)
