// Compiles nothing: the precompiled-header host targets need one source.
